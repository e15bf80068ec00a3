//! Headless experiments `L` at a time: `L` independent closed loops whose plants are integrated
//! as the lanes of one [`PlantBatch`] (the sweeps' fast path). Each lane's rows and report are
//! bit-identical to [`Experiment::run`] of the same experiment; only the plant arithmetic is
//! shared. Pure and deterministic, like the scalar run.

#![allow(clippy::needless_range_loop)] // lanes are indexed across several arrays at once

use crate::closed_loop::{DT, Sample};
use crate::experiment::{Experiment, Report, Run};
use crate::sim::{PlantBatch, PlantState, StateBatch};

/// Runs `exps` in lockstep, calling `on_sample(lane, row)` for every recorded row of every
/// lane, and returns the reports in lane order. Lanes may differ in anything (settings,
/// trajectory, duration); a lane that finishes early stops being integrated.
pub fn run<const L: usize>(
    exps: &[Experiment; L],
    mut on_sample: impl FnMut(usize, &Sample),
) -> [Report; L] {
    let mut runs: [Run; L] = std::array::from_fn(|l| Run::new(&exps[l]));
    let plant = PlantBatch::new(&std::array::from_fn(|l| {
        exps[l].settings.loop_config().plant
    }));
    let mut batch = StateBatch::<L>::default();
    loop {
        let mut tau = [[0.0; L]; 2];
        let mut active = [false; L];
        for (l, run) in runs.iter_mut().enumerate() {
            if run.is_done() {
                continue;
            }
            let (row, torque) = run.control();
            on_sample(l, &row);
            if let Some(t) = torque {
                active[l] = true;
                (tau[0][l], tau[1][l]) = (t[0], t[1]);
                let s = run.state();
                for i in 0..3 {
                    batch.x[i][l] = s.x[i];
                    batch.v[i][l] = s.v[i];
                }
            } else {
                // A finished lane rests at the origin (no slow paths on stale values).
                for i in 0..3 {
                    batch.x[i][l] = 0.0;
                    batch.v[i][l] = 0.0;
                }
            }
        }
        if !active.contains(&true) {
            break;
        }
        plant.step(&mut batch, &tau, DT);
        for (l, run) in runs.iter_mut().enumerate() {
            if active[l] {
                run.advance(PlantState {
                    x: [batch.x[0][l], batch.x[1][l], batch.x[2][l]].into(),
                    v: [batch.v[0][l], batch.v[1][l], batch.v[2][l]].into(),
                });
            }
        }
    }
    std::array::from_fn(|l| runs[l].report())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::TrajectoryKind;
    use crate::settings::Settings;

    fn exp(kbd: f64, base_stiffness: f64, trajectory: TrajectoryKind, duration: f64) -> Experiment {
        let mut settings = Settings {
            base_stiffness,
            ..Settings::default()
        };
        settings.gains.kbd = kbd;
        Experiment {
            trajectory,
            duration,
            settings,
            start_q: None,
        }
    }

    #[test]
    fn every_lane_matches_its_scalar_run_row_for_row() {
        // Different gains, plants, motions and lengths; one lane diverges (Kbd far past the
        // limit), so a lane stops early while the others go on.
        let exps = [
            exp(0.0, 38.67, TrajectoryKind::Cubic, 3.0),
            exp(40.0, 45.0, TrajectoryKind::Circle, 4.0),
            exp(400.0, 38.67, TrajectoryKind::Cubic, 4.0),
            exp(100.0, 30.0, TrajectoryKind::Cubic, 2.5),
        ];
        let mut rows: [Vec<Sample>; 4] = Default::default();
        let reports = run(&exps, |l, s| rows[l].push(*s));
        let mut worst: f64 = 0.0;
        for l in 0..4 {
            let mut scalar = Vec::new();
            let report = exps[l].run(|s| scalar.push(*s));
            assert_eq!(reports[l], report, "lane {l}");
            assert_eq!(rows[l].len(), scalar.len(), "lane {l}");
            for (a, b) in rows[l].iter().zip(&scalar) {
                let va = crate::experiment::spec_columns(a);
                let vb = crate::experiment::spec_columns(b);
                for (x, y) in va.iter().zip(&vb) {
                    worst = worst.max((x - y).abs());
                }
                assert_eq!(a.diverged, b.diverged);
            }
        }
        // The contract is 1e-9; the implementation is in fact bit-identical.
        assert!(worst <= 1e-9, "worst difference {worst:e}");
        assert_eq!(worst, 0.0);
        assert_eq!(
            reports[2].metrics.status,
            crate::metrics::Status::Diverged,
            "the far-past-the-limit lane should have diverged"
        );
    }
}
