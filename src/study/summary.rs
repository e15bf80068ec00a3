//! A study's summary line: what it was ([`StudyInfo`]), the best run, the stability limit
//! (trace-judged, apart from "did not settle"), counts and, for Monte Carlo, p50/p95/worst of
//! each metric. Computed from [`Row`]s sorted by index only, so the unsharded run and a merge
//! of its shards give the same line.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::grid::Axis;
use super::monte_carlo::MonteCarlo;
use super::output::Row;
use super::shard::Shard;
use super::stability::{LimitSource, first_unstable};
use crate::metrics::Status;

/// Kinds of study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A grid of one or more `--vary` axes (a 1-D sweep is a one-axis grid).
    Grid,
    /// Monte Carlo samples around the base settings.
    MonteCarlo,
}

/// What a study is: enough to check that shards belong together and to summarise them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyInfo {
    /// Grid or Monte Carlo.
    pub kind: Kind,
    /// Runs in the whole (unsharded) study.
    pub runs: usize,
    /// The grid axes (grid only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vary: Vec<Axis>,
    /// The Monte Carlo settings (Monte Carlo only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monte_carlo: Option<MonteCarlo>,
    /// The fingerprint of the engine that ran it ([`super::engine::fingerprint`]), so that
    /// shards of different builds are not merged; empty in outputs written before it existed.
    #[serde(default)]
    pub engine: String,
}

/// p50, p95 and worst (largest) of a metric, nearest-rank; `None` where that rank is a run
/// that diverged (or, for the settling time, did not settle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Largest.
    pub worst: Option<f64>,
}

/// The best (shortest-settling) run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Best {
    /// Its index.
    pub index: usize,
    /// Its varied values.
    pub vary: BTreeMap<String, f64>,
    /// Its settling time [s].
    pub settling_time_s: f64,
}

/// The stability limit along the first axis of a grid, the other axes fixed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LineLimit {
    /// The other axes' values.
    pub at: BTreeMap<String, f64>,
    /// First unstable value of the first axis, if any.
    pub limit: Option<f64>,
}

/// The summary line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Always true, so the line is easy to pick out.
    pub summary: bool,
    /// The study.
    pub study: StudyInfo,
    /// The slice these lines are (sharded runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// Runs summarised here.
    pub values: usize,
    /// The shortest-settling run, if any settled, never one past a known Kbd limit.
    pub best: Option<Best>,
    /// Its value (one-axis sweeps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_value: Option<f64>,
    /// Its settling time [s].
    pub best_settling_time_s: Option<f64>,
    /// One-axis sweeps: the first value whose loop is unstable (diverged, or a base oscillation
    /// that grows or is sustained), judged from the trace.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stability_limit: Option<f64>,
    /// One-axis sweeps: the first value that did not settle within the duration (stable or not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_not_settled: Option<f64>,
    /// Grids of two or more axes: the limit along the first axis for each point of the others.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stability_limits: Vec<LineLimit>,
    /// How the limits were judged.
    pub stability_limit_source: LimitSource,
    /// Runs the divergence rule stopped.
    pub diverged: usize,
    /// Runs judged unstable (diverged, growing or sustained).
    pub unstable: usize,
    /// Runs outside the band at the end (diverged ones included).
    pub not_settled: usize,
    /// Runs too short after the motion to judge.
    pub undetermined: usize,
    /// Runs past a known Kbd limit (`past_edge` on their lines): never the best.
    #[serde(skip_serializing_if = "is_zero")]
    pub past_edge: usize,
    /// Monte Carlo: fractions of the runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fraction_diverged: Option<f64>,
    /// Monte Carlo: fraction judged unstable.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fraction_unstable: Option<f64>,
    /// Monte Carlo: fraction not settled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fraction_not_settled: Option<f64>,
    /// Monte Carlo: p50/p95/worst of each metric.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub metrics: BTreeMap<&'static str, Percentiles>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The position in `n ≥ 1` sorted values of their nearest-rank `p`-percentile, from 0.
pub fn rank(p: f64, n: usize) -> usize {
    ((p * n as f64).ceil() as usize).clamp(1, n) - 1
}

/// Nearest-rank percentiles of `values` (`None` = a diverged / unsettled run, ranked last).
pub fn percentiles(values: &[Option<f64>]) -> Percentiles {
    let mut v: Vec<f64> = values.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect();
    v.sort_by(f64::total_cmp);
    let at = |p: f64| -> Option<f64> {
        if v.is_empty() {
            return None;
        }
        Some(v[rank(p, v.len())]).filter(|x| x.is_finite())
    };
    Percentiles {
        p50: at(0.5),
        p95: at(0.95),
        worst: at(1.0),
    }
}

/// The summary of `rows` (any order; they are sorted by index here) of `study`.
pub fn summarize(study: &StudyInfo, shard: Option<Shard>, rows: &[Row]) -> Summary {
    let mut rows: Vec<&Row> = rows.iter().collect();
    rows.sort_by_key(|r| r.index);
    let settled = |r: &Row| r.status == Status::Settled;
    let best = rows
        .iter()
        .filter(|r| settled(r) && r.past_edge.is_none())
        .filter_map(|r| r.settling_time_s.map(|t| (*r, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.index.cmp(&b.0.index)));
    let one_axis =
        (study.kind == Kind::Grid && study.vary.len() == 1).then(|| &study.vary[0].param);
    let value = |r: &Row| one_axis.and_then(|p| r.value(p));
    let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    let n = rows.len();
    let mut s = Summary {
        summary: true,
        study: study.clone(),
        shard,
        values: n,
        best: best.map(|(r, t)| Best {
            index: r.index,
            vary: r.vary.iter().cloned().collect(),
            settling_time_s: t,
        }),
        best_value: best.and_then(|(r, _)| value(r)),
        best_settling_time_s: best.map(|b| b.1),
        stability_limit: one_axis.and_then(|_| {
            first_unstable(
                rows.iter()
                    .filter_map(|r| value(r).map(|v| (v, r.stability))),
            )
        }),
        first_not_settled: one_axis
            .and_then(|_| rows.iter().find(|r| !settled(r)).and_then(|r| value(r))),
        stability_limits: Vec::new(),
        stability_limit_source: LimitSource::TraceSweep,
        diverged: count(&|r| r.status == Status::Diverged),
        unstable: count(&|r| r.stability.is_unstable()),
        not_settled: count(&|r| !settled(r)),
        undetermined: count(&|r| r.stability == super::stability::Stability::Undetermined),
        past_edge: count(&|r| r.past_edge.is_some()),
        fraction_diverged: None,
        fraction_unstable: None,
        fraction_not_settled: None,
        metrics: BTreeMap::new(),
    };
    if study.kind == Kind::Grid && study.vary.len() > 1 {
        s.stability_limits = line_limits(&study.vary, &rows);
    }
    if study.kind == Kind::MonteCarlo {
        let frac = |c: usize| Some(if n == 0 { 0.0 } else { c as f64 / n as f64 });
        s.fraction_diverged = frac(s.diverged);
        s.fraction_unstable = frac(s.unstable);
        s.fraction_not_settled = frac(s.not_settled);
        let ok = |r: &Row, x: f64| (r.status != Status::Diverged).then_some(x);
        let metric = |f: &dyn Fn(&Row) -> Option<f64>| {
            percentiles(&rows.iter().map(|r| f(r)).collect::<Vec<_>>())
        };
        s.metrics.insert(
            "settling_time_s",
            metric(&|r| r.settling_time_s.filter(|_| settled(r))),
        );
        s.metrics.insert(
            "peak_base_excursion_m",
            metric(&|r| ok(r, r.peak_base_excursion_m)),
        );
        s.metrics.insert(
            "rms_base_after_motion_m",
            metric(&|r| r.rms_base_after_motion_m.and_then(|x| ok(r, x))),
        );
        s.metrics
            .insert("max_abs_tau_Nm", metric(&|r| ok(r, r.max_abs_tau_nm)));
        s.metrics
            .insert("max_track_err_rad", metric(&|r| ok(r, r.max_track_err_rad)));
        if rows.iter().any(|r| r.max_tip_dev_from_circle_m.is_some()) {
            s.metrics.insert(
                "max_tip_dev_from_circle_m",
                metric(&|r| r.max_tip_dev_from_circle_m.and_then(|x| ok(r, x))),
            );
        }
    }
    s
}

/// The first unstable value along axis 0 for every combination of the other axes, in grid order.
fn line_limits(axes: &[Axis], rows: &[&Row]) -> Vec<LineLimit> {
    let stride: usize = axes[1..].iter().map(|a| a.steps as usize).product();
    let first = &axes[0].param;
    let mut lines: BTreeMap<usize, Vec<&Row>> = BTreeMap::new();
    for r in rows {
        lines.entry(r.index % stride).or_default().push(r);
    }
    lines
        .into_values()
        .map(|line| LineLimit {
            at: line[0]
                .vary
                .iter()
                .filter(|(k, _)| k != first)
                .cloned()
                .collect(),
            limit: first_unstable(
                line.iter()
                    .filter_map(|r| r.value(first).map(|v| (v, r.stability))),
            ),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<Option<f64>> = (1..=20).map(|i| Some(i as f64)).collect();
        let p = percentiles(&v);
        assert_eq!(
            (p.p50, p.p95, p.worst),
            (Some(10.0), Some(19.0), Some(20.0))
        );
        let mut v = v;
        v[3] = None;
        let p = percentiles(&v);
        assert_eq!((p.p95, p.worst), (Some(20.0), None));
        assert_eq!(percentiles(&[]).p50, None);
    }
}
