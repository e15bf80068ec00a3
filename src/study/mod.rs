//! Studies: many headless experiments at once — grids, Monte Carlo over plant uncertainty,
//! shards of either, their merge, and the auto-tuner — run four to a lane-batched plant
//! ([`crate::lockstep`]) and in parallel (rayon), each judged for stability from its trace.
//!
//! | module | owns |
//! |---|---|
//! | [`compare`] | candidates (settings patches) side by side: nominal, Monte Carlo, sorted |
//! | [`grid`] | `--vary NAME=FROM:TO:N` axes and their cartesian product |
//! | [`monte_carlo`] | `--spread NAME=F,…` and the seeded samples |
//! | [`stability`] | the trace-based verdict and the Kbd limit plug-in |
//! | [`summary`] | a study's summary line (best, limit, percentiles, fractions) |
//! | [`output`] | the JSON lines a study prints |
//! | [`plan`] | a validated grid or Monte Carlo and its streaming driver |
//! | [`shard`] | `--shard I/N` slices |
//! | [`merge`] | shard outputs back into the unsharded output |
//! | [`tune`] | the auto-tuner |
//! | [`motion`] | motion sets: the motions each point runs, and their aggregate |
//! | [`edge`] | the binding Kbd edge over a motion set: linear and simulated |
//! | [`engine`] | the engine fingerprint that keeps shards of different builds apart |
//! | [`job`] | a server job: its kind, validated work, normalised request and budget |

pub mod compare;
pub mod edge;
pub mod engine;
pub mod grid;
pub mod job;
pub mod merge;
pub mod monte_carlo;
pub mod motion;
pub mod output;
pub mod plan;
pub mod shard;
pub mod stability;
pub mod summary;
pub mod tune;

use rayon::prelude::*;

use crate::closed_loop::DT;
use crate::experiment::{Experiment, Report};
use crate::sim::LANES;
use motion::{Aggregate, Motion, MotionSet};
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
    /// Each motion's run, when the point ran on a motion set of more than one motion (the
    /// fields above are then the aggregate: the worst motion's run, its settling time the
    /// aggregate's); else empty.
    pub motions: Vec<MotionOutcome>,
    /// The known Kbd limit this point is past, if any (set by the study that knows them).
    pub past_edge: Option<edge::EdgeSource>,
}

/// One motion's run of a point.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionOutcome {
    /// The motion.
    pub motion: Motion,
    /// Its metrics and settings echo.
    pub report: Report,
    /// Its verdict.
    pub stability: Stability,
}

/// How bad a motion's run is, for "the worst motion": diverged, then unstable, then not
/// settled, then undetermined, then the longer settling time (ties: the first motion).
fn badness(m: &MotionOutcome) -> (u8, f64) {
    use crate::metrics::Status;
    let met = &m.report.metrics;
    let rank = match m.stability {
        Stability::Diverged => 5,
        s if s.is_unstable() => 4,
        _ if met.sustained_oscillation.is_some() => 3,
        _ if met.status != Status::Settled => 2,
        Stability::Undetermined => 1,
        _ => 0,
    };
    (rank, met.settling_time_s.unwrap_or(f64::INFINITY))
}

/// The index of the worst of `runs` (see [`badness`]).
pub fn worst(runs: &[MotionOutcome]) -> usize {
    let mut w = 0;
    for (i, r) in runs.iter().enumerate() {
        let (a, b) = (badness(r), badness(&runs[w]));
        if a.0 > b.0 || (a.0 == b.0 && a.1 > b.1) {
            w = i;
        }
    }
    w
}

/// Runs every point of `points` on every motion of `set` (all of them in lockstep batches, in
/// parallel) and aggregates each point's runs: the worst motion's run at the top, its settling
/// time replaced by the mean over the motions for [`Aggregate::Mean`] when all settled. A
/// one-motion set runs the points as they are, with that motion. Results in `points` order;
/// `progress(n)` counts runs (points × motions).
pub fn run_motions(
    points: &[Point],
    set: &MotionSet,
    progress: impl Fn(usize) + Sync,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<Vec<Outcome>> {
    let k = set.motions.len();
    // Motion-major order: a lane batch holds one motion of several points, whose lanes move alike
    // (the plant's fast paths need every lane in the same regime) and end together.
    let expanded: Vec<Point> = set
        .motions
        .iter()
        .flat_map(|m| {
            points.iter().map(move |p| Point {
                index: p.index,
                vary: p.vary.clone(),
                experiment: m.apply(&p.experiment),
            })
        })
        .collect();
    let runs = run_cancellable(&expanded, progress, cancelled)?;
    if k == 1 {
        return Some(runs);
    }
    let n = points.len();
    Some(
        (0..n)
            .map(|i| {
                let per: Vec<MotionOutcome> = (0..k)
                    .map(|j| &runs[j * n + i])
                    .zip(&set.motions)
                    .map(|(o, m)| MotionOutcome {
                        motion: *m,
                        report: o.report,
                        stability: o.stability,
                    })
                    .collect();
                let w = worst(&per);
                let mut report = per[w].report;
                if set.aggregate == Aggregate::Mean {
                    let t: Vec<Option<f64>> = per
                        .iter()
                        .map(|m| {
                            let met = &m.report.metrics;
                            met.settling_time_s
                                .filter(|_| met.status == crate::metrics::Status::Settled)
                        })
                        .collect();
                    if let Some(mean) = Aggregate::Mean.of(&t) {
                        report.metrics.settling_time_s = Some(mean);
                    }
                }
                Outcome {
                    index: runs[i].index,
                    vary: runs[i].vary.clone(),
                    report,
                    stability: per[w].stability,
                    motions: per,
                    past_edge: None,
                }
            })
            .collect(),
    )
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

/// End of the motion of `e` [s] (the closed loop starts its trajectory from rest at tick 0;
/// from a `start_q` hold, a transfer move first where the trajectory starts elsewhere; an
/// input shaper lengthens either).
fn motion_end(e: &Experiment) -> f64 {
    e.closed_loop().1.duration()
}

/// Up to [`LANES`] points in one lockstep batch; a chunk of at most half as many (the tail of a
/// study, a staged tuner's small rounds) runs in a batch half as wide. A lane's bits never
/// depend on the batch width, so neither do the results.
fn run_batch(chunk: &[Point]) -> Vec<Outcome> {
    if chunk.len() <= LANES / 2 {
        run_batch_of::<{ LANES / 2 }>(chunk)
    } else {
        run_batch_of::<LANES>(chunk)
    }
}

/// Up to `L` points in one lockstep batch (a short chunk is padded with copies of its first
/// point, whose results are dropped).
fn run_batch_of<const L: usize>(chunk: &[Point]) -> Vec<Outcome> {
    let exps: [Experiment; L] =
        std::array::from_fn(|l| chunk.get(l).unwrap_or(&chunk[0]).experiment);
    let mut env: [Envelope; L] = std::array::from_fn(|l| Envelope::new(motion_end(&exps[l]), DT));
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
                motions: Vec::new(),
                past_edge: None,
            }
        })
        .collect()
}
