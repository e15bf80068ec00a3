//! Input shapers, the absolute settling metric and `compare`, through the public API: a shaper
//! lowers PD-only's peak on the outbound cubic, lengthens the motion by its own duration, and
//! `compare` reports every default candidate (those whose setting this build lacks as such).

use active_damping::closed_loop::{ClosedLoop, LoopConfig};
use active_damping::control::{Shaper, ShaperKind, TrajectoryKind};
use active_damping::experiment::Experiment;
use active_damping::settings::{Settings, SettingsPatch};
use active_damping::study::compare::{self, CompareSpec};
use active_damping::study::motion::{Motion, MotionSet};
use serde_json::json;

fn pd_only(shaper: &str) -> Experiment {
    let patch =
        SettingsPatch::from_json(&json!({"damping": false, "shaper": shaper}), None).unwrap();
    Experiment {
        settings: Settings::default().patched(&patch).unwrap(),
        ..Default::default()
    }
}

#[test]
fn a_shaper_halves_pd_onlys_peak_on_the_outbound_cubic() {
    let off = pd_only("off").run(|_| {}).metrics;
    for kind in ["zv", "zvd", "ei"] {
        let m = pd_only(kind).run(|_| {}).metrics;
        let ratio = off.peak_base_excursion_m / m.peak_base_excursion_m;
        eprintln!(
            "PD only, cubic (0,0)→(1,1): shaper {kind}: peak {:.2} mm (off {:.2} mm, {ratio:.2}×), \
             ts5% {:?} s, ts1mm {:?} s (off {:?} s), residual {:?} m²s (off {:?})",
            m.peak_base_excursion_m * 1e3,
            off.peak_base_excursion_m * 1e3,
            m.settling_time_s,
            m.settling_time_abs_s,
            off.settling_time_abs_s,
            m.residual_energy_m2s,
            off.residual_energy_m2s,
        );
        if kind != "ei" {
            assert!(ratio >= 2.0, "{kind}: only {ratio:.2}×");
        }
        assert!(m.residual_energy_m2s.unwrap() < off.residual_energy_m2s.unwrap());
    }
}

#[test]
fn the_motion_and_its_metrics_end_lengthen_by_the_shaper() {
    let shaper = Shaper::design(ShaperKind::Zvd, 2.85, 0.05);
    let config = LoopConfig {
        shaper,
        ..LoopConfig::default()
    };
    let cl = ClosedLoop::new(config, TrajectoryKind::Cubic);
    let period = 2.0 * std::f64::consts::PI / 2.85;
    assert!((cl.motion().duration() - (1.0 + period)).abs() < 1e-12);
    // Explicit ω_d and ζ design the same shaper through the settings.
    let patch = SettingsPatch::from_json(
        &json!({"shaper": "zvd", "shaper_wd": 2.85, "shaper_zeta": 0.05}),
        None,
    )
    .unwrap();
    let s = Settings::default().patched(&patch).unwrap();
    assert_eq!(s.loop_config().shaper, shaper);
    // The reference reaches (1, 1) only at the shaped motion's end, and holds it.
    let mut cl = ClosedLoop::new(s.loop_config(), TrajectoryKind::Cubic);
    let g = s.gains();
    let mut last = [0.0; 2];
    for _ in 0..((1.0 + period) / 0.002) as usize - 5 {
        last = cl.tick(&g).q_d;
    }
    assert!(last[0] < 1.0 - 1e-9, "{last:?}");
    for _ in 0..20 {
        last = cl.tick(&g).q_d;
    }
    assert!((last[0] - 1.0).abs() < 1e-9, "{last:?}");
}

#[test]
fn compare_reports_every_default_candidate() {
    let spec = CompareSpec {
        motions: MotionSet {
            motions: vec![Motion {
                trajectory: TrajectoryKind::Cubic,
                start_q: Some([0.0, 0.0]),
            }],
            ..MotionSet::default()
        },
        plants: active_damping::study::monte_carlo::MonteCarlo {
            runs: 2,
            ..CompareSpec::default().plants
        },
        ..CompareSpec::default()
    };
    let base = Experiment {
        duration: 20.0,
        ..Default::default()
    };
    let r = compare::compare(&base, &spec).unwrap();
    eprint!("{}", compare::table(&r));
    assert_eq!(r.rows.len(), 5);
    let names: Vec<&str> = r.rows.iter().map(|r| r.candidate.name.as_str()).collect();
    for (name, ..) in compare::DEFAULT_CANDIDATES {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    let has_law = Settings::default().to_json().get("law").is_some();
    for row in &r.rows {
        let needs_law = row.candidate.patch.get("law").is_some();
        if needs_law && !has_law {
            let why = row.unavailable.as_deref().unwrap();
            assert!(why.starts_with("not available in this build"), "{why}");
            assert!(row.nominal.is_none() && !row.best);
        } else {
            assert!(row.unavailable.is_none(), "{:?}", row.unavailable);
            let n = row.nominal.unwrap();
            assert!(n.peak_base_excursion_m > 0.0 && n.max_abs_tau_nm > 0.0);
            assert_eq!(row.spread.unwrap().plants, 2);
            assert_eq!(row.commands.len(), 1);
            assert!(row.commands[0].contains("--shaper"));
            let sweep = row.sweep_command.as_deref().unwrap();
            assert!(sweep.contains("--monte-carlo 2 ") && sweep.contains("--motions cubic@0,0"));
        }
    }
    assert_eq!(r.rows.iter().filter(|r| r.best).count(), 1);
    let best = r.rows.iter().position(|r| r.best).unwrap();
    assert!(r.rows[..best].iter().all(|r| r.unavailable.is_none()));
    assert!(r.rows[best].nominal.unwrap().stable);
}
