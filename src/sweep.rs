//! Parameter sweeps: many headless experiments in parallel (rayon), in sweep order, with the
//! summary of spec-style questions — which value settles fastest, where stability ends.

use rayon::prelude::*;
use serde::Serialize;

use crate::experiment::{Experiment, Report};
use crate::metrics::Status;

/// One swept value and its report.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SweepPoint {
    /// The parameter value.
    pub value: f64,
    /// The run's report.
    #[serde(flatten)]
    pub report: Report,
}

/// What a sweep found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepSummary {
    /// Always true, so the summary line is easy to pick out.
    pub summary: bool,
    /// Number of values run.
    pub values: usize,
    /// Value with the shortest settling time, if any run settled.
    pub best_value: Option<f64>,
    /// Its settling time [s].
    pub best_settling_time_s: Option<f64>,
    /// First value (in sweep order) that diverged or failed to settle.
    pub stability_limit: Option<f64>,
}

/// Runs `base` with each of `values` applied by `apply`, in parallel; `progress` is called
/// once per finished run (from worker threads). Results come back in sweep order.
pub fn run<F>(
    base: &Experiment,
    values: &[f64],
    apply: F,
    progress: impl Fn() + Sync,
) -> Vec<SweepPoint>
where
    F: Fn(&Experiment, f64) -> Experiment + Sync,
{
    values
        .par_iter()
        .map(|&v| {
            let report = apply(base, v).run(|_| {});
            progress();
            SweepPoint { value: v, report }
        })
        .collect()
}

/// One JSON line of `sweep`'s output: a point or the summary, with the swept setting's name.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Line<'a, T: Serialize> {
    /// The swept setting (`kbd`, `kp1`, `filter_hz`, …).
    pub param: &'a str,
    /// The point or the summary.
    #[serde(flatten)]
    pub body: &'a T,
}

impl<'a> Line<'a, SweepPoint> {
    /// The line of one point.
    pub fn point(param: &'a str, body: &'a SweepPoint) -> Self {
        Self { param, body }
    }
}

impl<'a> Line<'a, SweepSummary> {
    /// The summary line.
    pub fn summary(param: &'a str, body: &'a SweepSummary) -> Self {
        Self { param, body }
    }
}

/// Best value and stability limit of a finished sweep.
pub fn summarize(points: &[SweepPoint]) -> SweepSummary {
    let best = points
        .iter()
        .filter(|p| p.report.metrics.status == Status::Settled)
        .filter_map(|p| p.report.metrics.settling_time_s.map(|t| (p.value, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let limit = points
        .iter()
        .find(|p| {
            matches!(
                p.report.metrics.status,
                Status::Diverged | Status::NotSettled
            )
        })
        .map(|p| p.value);
    SweepSummary {
        summary: true,
        values: points.len(),
        best_value: best.map(|b| b.0),
        best_settling_time_s: best.map(|b| b.1),
        stability_limit: limit,
    }
}
