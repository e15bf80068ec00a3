//! Agreement of the linear stability analysis with the simulation it linearises: the
//! predicted base ζ and damped frequency against the log decrement of a kicked, unquantised
//! simulation; the predicted Kbd limit against where that simulation stops decaying; and the
//! paper-literal walls (tde = raw unstable, paper sign removing damping).

use active_damping::analysis::{self, Request};
use active_damping::closed_loop::{ClosedLoop, DT};
use active_damping::settings::Settings;

fn with(pairs: &[(&str, f64)]) -> Settings {
    let mut s = Settings::default();
    for (k, v) in pairs {
        s = s.with_number(k, *v).unwrap();
    }
    s
}

fn patched(s: &Settings, json: serde_json::Value) -> Settings {
    s.patched(&active_damping::settings::SettingsPatch::from_json(&json, None).unwrap())
        .unwrap()
}

/// y_b of the unquantised loop held at `q`, kicked by `dv` [m/s], over `seconds`.
fn kicked(s: &Settings, q: [f64; 2], dv: f64, seconds: f64) -> Vec<f64> {
    let mut config = s.loop_config();
    config.quantize = false;
    let mut cl = ClosedLoop::holding(config, q);
    cl.kick(dv);
    let gains = s.gains();
    (0..(seconds / DT) as usize)
        .map(|_| cl.tick(&gains).y)
        .collect()
}

/// Positive peaks (t [s], y [m]) of a trace, by a three-point rule with parabolic refinement.
fn peaks(y: &[f64]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for k in 1..y.len() - 1 {
        if y[k] > 0.0 && y[k] > y[k - 1] && y[k] >= y[k + 1] {
            let (a, b, c) = (y[k - 1], y[k], y[k + 1]);
            let d = 0.5 * (a - c) / (a - 2.0 * b + c);
            out.push(((k as f64 + d) * DT, b - 0.25 * (a - c) * d));
        }
    }
    out
}

/// Log-decrement ζ and damped frequency [rad/s] over the peaks after `skip` seconds.
fn log_decrement(y: &[f64], skip: f64) -> (f64, f64) {
    let p: Vec<_> = peaks(y).into_iter().filter(|(t, _)| *t > skip).collect();
    assert!(p.len() >= 4, "too few peaks: {p:?}");
    let n = (p.len() - 1) as f64;
    let (first, last) = (p[0], p[p.len() - 1]);
    let delta = (first.1 / last.1).ln() / n;
    let zeta = delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt();
    let wd = 2.0 * std::f64::consts::PI * n / (last.0 - first.0);
    (zeta, wd)
}

fn predicted(s: &Settings, q: [f64; 2]) -> analysis::Analysis {
    analysis::analyze(
        s,
        &Request {
            posture: q,
            locus: None,
            along_paths: false,
        },
    )
}

#[test]
fn base_zeta_and_frequency_agree_with_a_kicked_simulation() {
    for (kbd, q) in [
        (0.0, [1.0, 1.0]),
        (40.0, [1.0, 1.0]),
        (0.0, [0.0, 0.0]),
        (40.0, [0.0, 0.0]),
        (40.0, [0.5, 0.5]),
    ] {
        let s = with(&[("kbd", kbd)]);
        let a = predicted(&s, q);
        let base = a.base_mode.expect("a base mode");
        let (zeta_p, wd_p) = (base.zeta.unwrap(), base.damped_freq_rad_s.unwrap());
        let y = kicked(&s, q, 0.05, 20.0);
        let (zeta_s, wd_s) = log_decrement(&y, 2.0);
        eprintln!(
            "Kbd {kbd} at {q:?}: ζ predicted {zeta_p:.4} simulated {zeta_s:.4}; \
             ω_d predicted {wd_p:.4} simulated {wd_s:.4} rad/s"
        );
        assert!(
            (zeta_p - zeta_s).abs() / zeta_s < 0.03,
            "ζ {zeta_p} vs {zeta_s} at Kbd {kbd}, {q:?}"
        );
        assert!(
            (wd_p - wd_s).abs() / wd_s < 0.03,
            "ω_d {wd_p} vs {wd_s} at Kbd {kbd}, {q:?}"
        );
    }
}

/// Whether the base oscillation grows: the largest |y| of the last 5 s against that of 5–10 s.
fn grows(s: &Settings, q: [f64; 2]) -> bool {
    let y = kicked(s, q, 0.02, 40.0);
    let window = |from: f64, to: f64| {
        y[(from / DT) as usize..(to / DT) as usize]
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs()))
    };
    window(35.0, 40.0) > window(5.0, 10.0)
}

#[test]
fn kbd_limit_agrees_with_where_the_simulation_stops_decaying() {
    for (q, extra) in [
        ([1.0, 1.0], vec![]),
        ([0.0, 0.0], vec![]),
        ([1.0, 1.0], vec![("mhat1", 0.028 * 1.3)]),
    ] {
        let s = with(&extra);
        let limit = predicted(&s, q).kbd_limit.expect("a limit");
        let below = with(&[extra.clone(), vec![("kbd", limit * 0.98)]].concat());
        let above = with(&[extra.clone(), vec![("kbd", limit * 1.02)]].concat());
        eprintln!("limit at {q:?} {extra:?}: {limit:.2}");
        assert!(!grows(&below, q), "decays at 0.98 × {limit} at {q:?}");
        assert!(grows(&above, q), "grows at 1.02 × {limit} at {q:?}");
    }
}

#[test]
fn raw_tde_is_predicted_unstable_at_kbd_zero() {
    let s = patched(
        &Settings::default(),
        serde_json::json!({"tde": "raw", "kbd": 0}),
    );
    let a = predicted(&s, [1.0, 1.0]);
    assert!(!a.stable, "spectral radius {}", a.spectral_radius);
    assert_eq!(a.kbd_limit, Some(0.0));
    // And the simulation agrees: the paper's cubic diverges. (Held at rest and kicked, it need
    // not: Coulomb friction's steep slope at q̇ ≈ 0, which the linear model leaves out, holds
    // the tiny joint motion a base kick causes; a motion breaks that stiction.)
    let run = active_damping::experiment::Experiment {
        trajectory: active_damping::control::TrajectoryKind::Cubic,
        duration: 5.0,
        settings: s,
        start_q: None,
    }
    .run(|_| {});
    assert!(run.metrics.diverged_at_s.is_some(), "{:?}", run.metrics);
}

#[test]
fn paper_sign_removes_damping_as_kbd_rises() {
    let base = patched(
        &Settings::default(),
        serde_json::json!({"damping_sign": "paper"}),
    );
    let zetas: Vec<f64> = [0.0, 2.0, 4.0, 8.0]
        .iter()
        .map(|k| {
            let s = base.with_number("kbd", *k).unwrap();
            predicted(&s, [1.0, 1.0]).base_mode.unwrap().zeta.unwrap()
        })
        .collect();
    assert!(zetas.windows(2).all(|w| w[1] < w[0]), "{zetas:?}");
    // The limit is where the base mode crosses ζ = 0.
    let limit = predicted(&base, [1.0, 1.0]).kbd_limit.unwrap();
    let at = |k: f64| {
        let s = base.with_number("kbd", k).unwrap();
        predicted(&s, [1.0, 1.0]).base_mode.unwrap().zeta.unwrap()
    };
    assert!(
        at(limit) <= 0.0 && at((limit - 0.05).max(0.0)) > 0.0,
        "{limit}"
    );
}

#[test]
fn the_limit_moves_with_mhat_posture_and_filter() {
    let nominal = predicted(&Settings::default(), [1.0, 1.0])
        .kbd_limit
        .unwrap();
    let mhat = predicted(&with(&[("mhat1", 0.028 * 0.7)]), [1.0, 1.0])
        .kbd_limit
        .unwrap();
    let filter = predicted(&with(&[("filter_hz", 8.0)]), [1.0, 1.0])
        .kbd_limit
        .unwrap();
    let origin = predicted(&Settings::default(), [0.0, 0.0])
        .kbd_limit
        .unwrap();
    eprintln!("limits: nominal {nominal}, mhat1 −30 % {mhat}, 8 Hz {filter}, at (0,0) {origin}");
    assert!((mhat - nominal).abs() > 5.0);
    assert!((filter - nominal).abs() > 5.0);
    assert!(origin < nominal);
    let along = analysis::analyze(&Settings::default(), &Request::default())
        .kbd_limit_along
        .unwrap();
    assert!(along.cubic.unwrap() <= origin.min(nominal) + 1e-9);
}
