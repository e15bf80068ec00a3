//! Spec §10's expected results, through the public API: the numbers a user reproducing the
//! paper should see, and the walls they will hit (tde = raw, the paper's damping sign).

use active_damping::control::{DampingSign, Tde, TrajectoryKind};
use active_damping::experiment::Experiment;
use active_damping::metrics::Status;

fn with_kbd(kbd: f64) -> Experiment {
    let mut e = Experiment::default();
    e.settings.gains.kbd = kbd;
    e
}

#[test]
fn pd_only_rings_at_2_85_rad_s_with_zeta_0_05() {
    let r = with_kbd(0.0).run(|_| {}).metrics;
    assert_eq!(r.status, Status::Settled);
    let w = r.base_damped_freq_rad_s.unwrap();
    assert!((w - 2.85).abs() < 0.03, "frequency {w}");
    let z = r.base_zeta_logdec.unwrap();
    assert!((z - 0.050).abs() < 0.003, "zeta {z}");
    let ts = r.settling_time_s.unwrap();
    assert!((ts - 22.5).abs() < 0.7, "settling {ts}");
    let peak_mm = r.peak_base_excursion_m * 1e3;
    assert!((peak_mm - 17.5).abs() < 0.5, "peak {peak_mm} mm");
}

#[test]
fn kbd_40_shortens_settling_by_at_least_35_percent() {
    let base = with_kbd(0.0).run(|_| {}).metrics.settling_time_s.unwrap();
    let damped = with_kbd(40.0).run(|_| {}).metrics;
    let ts = damped.settling_time_s.unwrap();
    let gain = 1.0 - ts / base;
    assert!(
        gain >= 0.35,
        "settling {ts} vs {base}: only {:.1} % shorter",
        100.0 * gain
    );
    assert!((ts - 13.7).abs() < 0.6, "settling {ts}");
    assert!((damped.peak_base_excursion_m * 1e3 - 16.0).abs() < 0.5);
}

#[test]
fn paper_literal_tde_diverges_and_is_reported() {
    let mut e = with_kbd(0.0);
    e.settings.controller.tde = Tde::Raw;
    let mut last = None;
    let r = e.run(|s| last = Some(*s)).metrics;
    assert_eq!(r.status, Status::Diverged);
    let t = r.diverged_at_s.unwrap();
    assert!(t > 0.0 && t < 1.5, "diverged at {t}");
    assert!(last.unwrap().diverged.is_some());
    // The report is clean JSON: no NaN anywhere.
    let json = serde_json::to_string(&r).unwrap();
    assert!(!json.contains("NaN") && !json.contains("inf"), "{json}");
}

#[test]
fn paper_damping_sign_is_worse_than_no_damping() {
    let none = with_kbd(0.0).run(|_| {}).metrics;
    let mut e = with_kbd(20.0);
    e.settings.controller.damping_sign = DampingSign::Paper;
    let paper = e.run(|_| {}).metrics;
    let z = paper.base_zeta_logdec.unwrap();
    assert!(z < none.base_zeta_logdec.unwrap(), "paper sign zeta {z}");
    assert!((z - 0.034).abs() < 0.004, "paper sign zeta {z}");
    assert!(paper.settling_time_s.unwrap_or(f64::INFINITY) > none.settling_time_s.unwrap());
}

#[test]
fn runs_are_bit_identical() {
    let mut e = Experiment {
        trajectory: TrajectoryKind::Circle,
        duration: 8.0,
        ..Default::default()
    };
    e.settings.gains.kbd = 55.0;
    let mut a = Vec::new();
    let mut b = Vec::new();
    let ra = e.run(|s| a.push(*s));
    let rb = e.run(|s| b.push(*s));
    assert_eq!(a.len(), 4001);
    assert!(a.iter().zip(&b).all(|(x, y)| x == y));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.y.to_bits(), y.y.to_bits());
        assert_eq!(x.tau[0].to_bits(), y.tau[0].to_bits());
    }
    assert_eq!(
        serde_json::to_string(&ra).unwrap(),
        serde_json::to_string(&rb).unwrap()
    );
}

#[test]
fn circle_tracks_the_path_and_reports_tip_deviation() {
    let e = Experiment {
        trajectory: TrajectoryKind::Circle,
        ..Default::default()
    };
    let r = e.run(|_| {}).metrics;
    assert_eq!(r.status, Status::Settled);
    let dev = r.max_tip_dev_from_circle_m.unwrap();
    // The base moves ~1 cm and is part of the world-frame tip, so the deviation is cm-sized,
    // but far below the 0.2 m radius.
    assert!(dev > 1e-4 && dev < 0.05, "tip deviation {dev}");
    assert!(r.rms_tip_dev_from_circle_m.unwrap() < dev);
}

#[test]
fn unquantised_runs_do_not_depend_on_quantisation_noise() {
    let mut e = with_kbd(40.0);
    e.settings.quantize = false;
    let r = e.run(|_| {}).metrics;
    let ts = r.settling_time_s.unwrap();
    assert!((ts - 13.7).abs() < 1.0, "unquantised settling {ts}");
}

/// ζ of the return cubic (1,1) → (0,0), run the way the live server runs it: from rest at
/// (1,1), through `ClosedLoop::start_motion`, 30 s.
fn return_cubic_zeta(kbd: f64) -> f64 {
    use active_damping::closed_loop::{ClosedLoop, DT};
    use active_damping::metrics::MetricsTracker;
    let s = with_kbd(kbd).settings;
    let mut cl = ClosedLoop::holding(s.loop_config(), [1.0, 1.0]);
    let m = cl.start_motion(TrajectoryKind::Cubic);
    assert_eq!(m.main.eval(0.0).q, [1.0, 1.0], "the return direction");
    let mut metrics = MetricsTracker::new(m.duration(), None, DT);
    let g = s.gains();
    for _ in 0..=(30.0 / DT) as usize {
        let row = cl.tick(&g);
        metrics.push(&row.metrics_input(0.0));
    }
    metrics.report(true).base_zeta_logdec.unwrap()
}

#[test]
fn the_return_cubic_gives_the_outbound_zeta() {
    // Without active damping the base mode does not depend on the arm's posture: the two
    // directions agree to 2 % (spec §8's lobe rule; the first version read 0.030 on the return).
    // With Kbd 40 the damping acts through H12 at the end posture, (1,1) outbound and (0,0)
    // on the return, so the two differ a little for a physical reason: 5 %.
    for (kbd, tol) in [(0.0, 0.02), (40.0, 0.05)] {
        let out = with_kbd(kbd).run(|_| {}).metrics.base_zeta_logdec.unwrap();
        let back = return_cubic_zeta(kbd);
        assert!(
            (back - out).abs() < tol * out,
            "Kbd {kbd}: return ζ {back:.4} vs outbound {out:.4}"
        );
    }
}
