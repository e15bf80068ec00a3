//! Studies: many headless experiments at once — grids, Monte Carlo over plant uncertainty,
//! shards of either, their merge, and the auto-tuner — run four to a lane-batched plant
//! ([`crate::lockstep`]) and in parallel (rayon), each judged for stability from its trace.
//!
//! | module | owns |
//! |---|---|
//! | [`grid`] | `--vary NAME=FROM:TO:N` axes and their cartesian product |
//! | [`monte_carlo`] | `--spread NAME=F,…` and the seeded samples |
//! | [`stability`] | the trace-based verdict and the Kbd limit plug-in |
//! | [`summary`] | a study's summary line (best, limit, percentiles, fractions) |
//! | [`output`] | the JSON lines a study prints |
//! | [`plan`] | a validated grid or Monte Carlo and its streaming driver |
//! | [`shard`] | `--shard I/N` slices |
//! | [`merge`] | shard outputs back into the unsharded output |
//! | [`tune`] | the auto-tuner |
//! | [`job`] | a server job: its kind, validated work, normalised request and budget |

pub mod grid;
pub mod job;
pub mod merge;
pub mod monte_carlo;
pub mod output;
pub mod plan;
pub mod shard;
pub mod stability;
pub mod summary;
pub mod tune;

use rayon::prelude::*;

use crate::closed_loop::DT;
use crate::control::Trajectory;
use crate::experiment::{Experiment, Report};
use crate::sim::LANES;
use stability::{Envelope, Stability};

/// One run of a study: its index in the whole study, the values that make it differ from the
/// base, and the experiment itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Position in the whole (unsharded) study, from 0.
    pub index: usize,
    /// The varied or sampled settings and their values, in the study's order.
    pub vary: Vec<(String, f64)>,
    /// The experiment.
    pub experiment: Experiment,
}

impl Point {
    /// A point.
    pub fn new(index: usize, vary: Vec<(String, f64)>, experiment: Experiment) -> Self {
        Self {
            index,
            vary,
            experiment,
        }
    }
}

/// One finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Position in the whole study.
    pub index: usize,
    /// The varied or sampled values.
    pub vary: Vec<(String, f64)>,
    /// Metrics and settings echo.
    pub report: Report,
    /// The trace-based stability verdict.
    pub stability: Stability,
}

/// Runs `points` in lockstep batches of [`LANES`], the batches in parallel; `progress(n)` is
/// called from worker threads as each batch of `n` runs finishes. Results in `points` order.
pub fn run(points: &[Point], progress: impl Fn(usize) + Sync) -> Vec<Outcome> {
    run_cancellable(points, progress, &|| false).expect("never cancelled")
}

/// [`run`], but a batch not yet started when `cancelled()` turns true is skipped and the
/// whole call answers `None` (a server job's cancel takes effect within one batch).
pub fn run_cancellable(
    points: &[Point],
    progress: impl Fn(usize) + Sync,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<Vec<Outcome>> {
    let batches: Vec<Option<Vec<Outcome>>> = points
        .par_chunks(LANES)
        .map(|chunk| {
            if cancelled() {
                return None;
            }
            let out = run_batch(chunk);
            progress(chunk.len());
            Some(out)
        })
        .collect();
    batches
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .map(|b| b.into_iter().flatten().collect())
}

/// End of the motion of `e` [s] (the closed loop starts its trajectory from rest at tick 0).
fn motion_end(e: &Experiment) -> f64 {
    let p = e.settings.loop_config().plant;
    Trajectory::of_kind(e.trajectory, [p.l1, p.l2]).duration()
}

/// Up to [`LANES`] points in one lockstep batch (a short chunk is padded with copies of its
/// first point, whose results are dropped).
fn run_batch(chunk: &[Point]) -> Vec<Outcome> {
    let exps: [Experiment; LANES] =
        std::array::from_fn(|l| chunk.get(l).unwrap_or(&chunk[0]).experiment);
    let mut env: [Envelope; LANES] =
        std::array::from_fn(|l| Envelope::new(motion_end(&exps[l]), DT));
    let reports = crate::lockstep::run(&exps, |l, s| env[l].push(s.t, s.y));
    chunk
        .iter()
        .enumerate()
        .map(|(l, p)| {
            let m = &reports[l].metrics;
            Outcome {
                index: p.index,
                vary: p.vary.clone(),
                report: reports[l],
                stability: env[l].verdict(m.status, m.band_m),
            }
        })
        .collect()
}
