//! The `law` setting: LQG against the tuned Lew & Moon law on the nominal cubic (with the
//! not-realisable `lqr_ideal` bound), the analysis' predicted base ζ against a kicked
//! simulation for `lqg` and `scheduled`, and scheduled against fixed Kbd at the same margin
//! over the dashboard's motions. Run with `--nocapture` to see the figures.

use active_damping::analysis::{self, Request, schedule};
use active_damping::closed_loop::{ClosedLoop, DT};
use active_damping::control::TrajectoryKind;
use active_damping::experiment::{Experiment, Report};
use active_damping::settings::{Settings, SettingsPatch};

fn patched(json: serde_json::Value) -> Settings {
    Settings::default()
        .patched(&SettingsPatch::from_json(&json, None).unwrap())
        .unwrap()
}

fn run(s: &Settings, kind: TrajectoryKind, start_q: Option<[f64; 2]>) -> Report {
    Experiment {
        trajectory: kind,
        duration: 30.0,
        start_q,
        settings: *s,
    }
    .run(|_| {})
}

/// The tuned Lew & Moon law of the dashboard (Kbd ≈ 61.6).
const TUNED_KBD: f64 = 61.6;

#[test]
fn lqg_against_tuned_lew_moon_on_the_cubic() {
    let lm = run(
        &patched(serde_json::json!({"kbd": TUNED_KBD})),
        TrajectoryKind::Cubic,
        None,
    );
    let lqg = run(
        &patched(serde_json::json!({"law": "lqg"})),
        TrajectoryKind::Cubic,
        None,
    );
    let ideal = run(
        &patched(serde_json::json!({"law": "lqr_ideal"})),
        TrajectoryKind::Cubic,
        None,
    );
    // The bound (not realisable) at heavier base weights, where it stays stable.
    let bound = run(
        &patched(serde_json::json!({"law": "lqr_ideal", "lqg_base": 1e9, "lqg_base_rate": 1e8})),
        TrajectoryKind::Cubic,
        None,
    );
    for (name, r) in [
        ("lew_moon 61.6", &lm),
        ("lqg", &lqg),
        ("lqr_ideal (not realisable), default weights", &ideal),
        (
            "lqr_ideal (not realisable), lqg_base 1e9, lqg_base_rate 1e8",
            &bound,
        ),
    ] {
        let m = &r.metrics;
        eprintln!(
            "{name}: settling {:?} s, peak {:.2} mm, max |tau| {:.3} N m, rms track {:?}",
            m.settling_time_s,
            m.peak_base_excursion_m * 1e3,
            m.max_abs_tau_nm,
            m.rms_track_err_rad
        );
    }
    let lm_settle = lm.metrics.settling_time_s.expect("Lew & Moon settles");
    let lqg_settle = lqg.metrics.settling_time_s.expect("LQG settles");
    assert!(
        lqg_settle < lm_settle,
        "LQG {lqg_settle} s vs Lew & Moon {lm_settle} s"
    );
    assert!(
        lqg.metrics.max_abs_tau_nm <= 3.0,
        "{}",
        lqg.metrics.max_abs_tau_nm
    );
    // The bound settles sooner than the realisable LQG.
    let bound_settle = bound.metrics.settling_time_s.expect("the bound settles");
    assert!(bound_settle < lqg_settle, "{bound_settle} vs {lqg_settle}");
}

/// `lqr_ideal` (not realisable) at the default weights: it used to diverge on the outbound
/// cubic (the (1, 1) gains at (0, 0), where joint 2's coupling to the base has the other
/// sign); scheduled by q_d over the hold postures it settles. Outbound it settles ~2 % later
/// than `lqg` (the gain switch halfway kicks the base), back from (1, 1) sooner.
#[test]
fn lqr_ideal_settles_at_the_default_weights() {
    let ideal = patched(serde_json::json!({"law": "lqr_ideal"}));
    let lqg = patched(serde_json::json!({"law": "lqg"}));
    let out = run(&ideal, TrajectoryKind::Cubic, None);
    let settle = out
        .metrics
        .settling_time_s
        .expect("lqr_ideal settles outbound");
    let lqg_out = run(&lqg, TrajectoryKind::Cubic, None)
        .metrics
        .settling_time_s
        .unwrap();
    let back = run(&ideal, TrajectoryKind::Cubic, Some([1.0, 1.0]));
    let back_settle = back
        .metrics
        .settling_time_s
        .expect("lqr_ideal settles back");
    let lqg_back = run(&lqg, TrajectoryKind::Cubic, Some([1.0, 1.0]))
        .metrics
        .settling_time_s
        .unwrap();
    eprintln!(
        "lqr_ideal (not realisable): out {settle:.2} s (lqg {lqg_out:.2} s), max |tau| {:.3} N m; \
         back {back_settle:.2} s (lqg {lqg_back:.2} s)",
        out.metrics.max_abs_tau_nm
    );
    assert!(
        out.metrics.max_abs_tau_nm <= 3.0,
        "{}",
        out.metrics.max_abs_tau_nm
    );
    assert!(settle < 1.05 * lqg_out, "out: {settle} vs lqg {lqg_out}");
    assert!(
        back_settle < lqg_back,
        "back: {back_settle} vs lqg {lqg_back}"
    );
}

/// y_b of the unquantised loop held at `q`, kicked by `dv` [m/s], over `seconds`.
fn kicked(s: &Settings, q: [f64; 2], dv: f64, seconds: f64) -> Vec<f64> {
    let mut config = schedule::loop_config(s);
    config.quantize = false;
    let mut cl = ClosedLoop::holding(config, q);
    cl.kick(dv);
    let gains = s.gains();
    (0..(seconds / DT) as usize)
        .map(|_| cl.tick(&gains).y)
        .collect()
}

/// ζ and ω_d [rad/s] of the best-fitting damped sinusoid A e^{−ζω t} cos(ω_d t + φ) through
/// the trace's extrema after `skip` s: log decrement over successive half periods (works
/// for heavy damping, where only a few extrema stand above the noise).
fn fitted(y: &[f64], skip: f64) -> (f64, f64) {
    let mut ext = Vec::new();
    for k in 1..y.len() - 1 {
        let is_max = y[k] > y[k - 1] && y[k] >= y[k + 1];
        let is_min = y[k] < y[k - 1] && y[k] <= y[k + 1];
        if (is_max || is_min) && k as f64 * DT > skip {
            let (a, b, c) = (y[k - 1], y[k], y[k + 1]);
            let d = 0.5 * (a - c) / (a - 2.0 * b + c);
            ext.push(((k as f64 + d) * DT, (b - 0.25 * (a - c) * d).abs()));
        }
    }
    // Keep the extrema well above the numerical floor.
    let top = ext.first().map_or(0.0, |e| e.1);
    let ext: Vec<_> = ext.into_iter().filter(|e| e.1 > 1e-4 * top).collect();
    assert!(ext.len() >= 3, "too few extrema: {ext:?}");
    let n = (ext.len() - 1) as f64;
    let (first, last) = (ext[0], ext[ext.len() - 1]);
    // Half a period per extremum.
    let delta = 2.0 * (first.1 / last.1).ln() / n;
    let zeta = delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt();
    let wd = std::f64::consts::PI * n / (last.0 - first.0);
    (zeta, wd)
}

#[test]
fn predicted_base_zeta_matches_the_simulation_for_lqg_and_scheduled() {
    let q = [1.0, 1.0];
    for s in [
        patched(serde_json::json!({"law": "lqg"})),
        patched(serde_json::json!({"law": "scheduled", "kbd": 1000})),
    ] {
        let a = analysis::analyze(
            &s,
            &Request {
                posture: q,
                locus: None,
                along_paths: false,
            },
        );
        let base = a.base_mode.expect("a base mode");
        let (zeta_p, wd_p) = (base.zeta.unwrap(), base.damped_freq_rad_s.unwrap());
        let y = kicked(&s, q, 0.05, 20.0);
        let (zeta_s, wd_s) = fitted(&y, 1.0);
        eprintln!(
            "{:?} at {q:?}: ζ predicted {zeta_p:.4} simulated {zeta_s:.4}; ω_d predicted \
             {wd_p:.4} simulated {wd_s:.4} rad/s",
            s.controller.law
        );
        assert!(
            (zeta_p - zeta_s).abs() / zeta_s < 0.03,
            "{:?}: ζ {zeta_p} vs {zeta_s}",
            s.controller.law
        );
    }
}

/// The dashboard's motions: the cubic out from (0,0), back from (1,1), and the circle.
fn dashboard_worst(s: &Settings) -> (f64, Vec<Option<f64>>) {
    let all: Vec<Option<f64>> = [
        (TrajectoryKind::Cubic, Some([0.0, 0.0])),
        (TrajectoryKind::Cubic, Some([1.0, 1.0])),
        (TrajectoryKind::Circle, Some([0.0, 0.0])),
    ]
    .into_iter()
    .map(|(k, q)| run(s, k, q).metrics.settling_time_s)
    .collect();
    let worst = all
        .iter()
        .map(|t| t.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max);
    (worst, all)
}

#[test]
fn scheduled_beats_fixed_kbd_at_the_same_margin() {
    let margin = Settings::default().controller.schedule_margin;
    let scheduled = patched(serde_json::json!({"law": "scheduled", "kbd": 1000}));
    // Fixed Kbd at the same margin: (1 − margin) × the lowest limit over the table's nodes on
    // the dashboard's paths (the cubic's and the circle's minima).
    let along = analysis::analyze(&Settings::default(), &Request::default())
        .kbd_limit_along
        .unwrap();
    let lowest = along.cubic.unwrap().min(along.circle.unwrap());
    let fixed = patched(serde_json::json!({"kbd": (1.0 - margin) * lowest}));
    let (ws, s_all) = dashboard_worst(&scheduled);
    let (wf, f_all) = dashboard_worst(&fixed);
    eprintln!(
        "lowest limit on the paths {lowest:.1}; fixed Kbd {:.1}: worst {wf:.2} s {f_all:?}; \
         scheduled: worst {ws:.2} s {s_all:?}",
        (1.0 - margin) * lowest
    );
    assert!(ws < wf, "scheduled {ws} s vs fixed {wf} s");
}
