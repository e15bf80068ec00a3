//! The auto-tuner: the gains that minimise an objective (settling time, RMS base motion or peak
//! base excursion) subject to torque / tip-deviation limits, a stable verdict and a margin below
//! the Kbd stability limit, optionally robustly (p95 over Monte Carlo plants).
//!
//! Search: grid-and-refine, not a simplex. The settling time jumps wherever a lobe of the base
//! oscillation crosses the 5 % band, so it is piecewise constant with cliffs: Nelder–Mead's
//! and gradient methods' assumptions fail there, and they run one evaluation at a time. A grid
//! evaluates a whole round at once on the lane-batched, parallel engine, sees the cliffs, and
//! is deterministic. Round 0 is a coarse grid over the ranges (33 points for one axis, 9 per
//! axis otherwise); each next round is a grid of up to 9 points per axis around the best
//! feasible point, spanning ± one step of the previous round. Robust points run their Monte
//! Carlo plants in stages (`tune/robust.rs`).

mod robust;

use serde::Serialize;

use super::edge::{Binding, EdgeSource, MotionEdge};
use super::grid::{Axis, StudyError};
use super::monte_carlo::MonteCarlo;
use super::motion::MotionSet;
use super::stability::{KbdLimit, LimitSource, Stability};
use super::{Outcome, Point, run_motions};
use crate::experiment::{Experiment, Report};
use crate::metrics::Status;
use robust::{Candidate, Rules, robust};

/// What to minimise.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    serde::Deserialize,
    clap::ValueEnum,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// 5 % settling time [s] (a run must settle).
    #[value(name = "settling_time")]
    SettlingTime,
    /// RMS base displacement after the motion [m].
    #[value(name = "rms_base")]
    RmsBase,
    /// Peak base excursion [m].
    Peak,
}

/// The tuner's inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneSpec {
    /// Ranges searched (`steps` = points per axis of each round, at least 3).
    pub axes: Vec<Axis>,
    /// What to minimise.
    pub objective: Objective,
    /// Largest allowed max |τ| [N m].
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m] (circle runs).
    pub max_tip_dev: Option<f64>,
    /// Keep Kbd ≤ (1 − margin) × the stability limit, 0 ≤ margin < 1.
    pub margin: f64,
    /// Optimise the p95 over these Monte Carlo plants (runs, seed, spreads) instead of the
    /// nominal plant.
    pub robust: Option<MonteCarlo>,
    /// Refinement rounds after the coarse grid.
    pub rounds: usize,
    /// The motions every candidate runs (feasible only if every one is stable and settles;
    /// the objective aggregated over them).
    pub motions: MotionSet,
}

/// The stability limit the tuner respected.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitUsed {
    /// The limit, if one was found in the search range of the limit sweep.
    pub limit: Option<KbdLimit>,
    /// The margin asked for.
    pub margin: f64,
    /// The highest Kbd allowed, (1 − margin) × limit [1/s] (and below the simulated limit).
    pub kbd_max: Option<f64>,
    /// The binding limit: the lowest over the motions of the linear limit at each motion's
    /// end posture and the limit each motion's simulation shows.
    pub binding: Option<Binding>,
    /// Each motion's limits.
    pub edges: Vec<MotionEdge>,
}

/// The tuner's answer (the last stdout line of `tune`).
#[derive(Debug, Clone, Serialize)]
pub struct TuneResult {
    /// Always true, so the line is easy to pick out.
    pub tuned: bool,
    /// What was minimised.
    pub objective: Objective,
    /// Whether robust (p95 over Monte Carlo plants).
    pub robust_runs: Option<usize>,
    /// The best values of the searched settings, `None` if no point was feasible.
    pub best: Option<std::collections::BTreeMap<String, f64>>,
    /// The objective there (the p95 when robust).
    pub objective_value: Option<f64>,
    /// The nominal run's metrics and full settings at the best point.
    #[serde(flatten)]
    pub report: Option<Report>,
    /// The Kbd limit and margin.
    pub limit: LimitUsed,
    /// Simulation runs for the search (Monte Carlo samples counted one by one).
    pub evaluations: usize,
    /// Simulation runs of the limit sweep(s).
    pub limit_evaluations: usize,
    /// The answer in words.
    pub explanation: String,
}

/// Points of the coarse grid when the axis gives none: one axis (dense enough to see the
/// settling time's cliffs, ≈ 3 % of the range apart) …
pub const DEFAULT_GRID_1D: u32 = 33;
/// … and per axis of a grid of two or more axes.
pub const DEFAULT_GRID: u32 = 9;
/// Points per axis of each refinement round.
pub const REFINE_POINTS: u32 = 9;
/// The margin below the Kbd stability limit when none is asked for (Kbd ≤ 0.8 × the limit).
pub const DEFAULT_MARGIN: f64 = 0.2;
/// Refinement rounds after the coarse grid when none are asked for.
pub const DEFAULT_ROUNDS: u32 = 4;
/// Most refinement rounds one may ask for.
pub const MAX_ROUNDS: u32 = 20;

/// Points of the coarse grid of each axis when the axis gives none, for a search over `axes`
/// axes: [`DEFAULT_GRID_1D`] for one, [`DEFAULT_GRID`] each for more.
pub fn default_points(axes: usize) -> u32 {
    match axes {
        1 => DEFAULT_GRID_1D,
        _ => DEFAULT_GRID,
    }
}

/// The tuner's options besides the ranges and the robust plants, as a study's request
/// echoes them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TuneOptions {
    /// What is minimised (default `settling_time`).
    pub objective: Objective,
    /// Largest allowed max |τ| [N m] (default: none).
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m] (default: none).
    pub max_tip_dev: Option<f64>,
    /// Kbd stays ≤ (1 − margin) × the stability limit (default [`DEFAULT_MARGIN`]).
    pub margin: f64,
    /// Refinement rounds after the coarse grid (default [`DEFAULT_ROUNDS`]).
    pub rounds: usize,
}

impl Default for TuneOptions {
    fn default() -> Self {
        Self {
            objective: Objective::SettlingTime,
            max_tau: None,
            max_tip_dev: None,
            margin: DEFAULT_MARGIN,
            rounds: DEFAULT_ROUNDS as usize,
        }
    }
}

impl TuneOptions {
    /// The tuner's spec over `axes` (robustly over `robust` if given) on `motions`; not yet
    /// validated.
    pub fn spec(
        &self,
        axes: Vec<Axis>,
        robust: Option<MonteCarlo>,
        motions: MotionSet,
    ) -> TuneSpec {
        TuneSpec {
            axes,
            objective: self.objective,
            max_tau: self.max_tau,
            max_tip_dev: self.max_tip_dev,
            margin: self.margin,
            robust,
            rounds: self.rounds,
            motions,
        }
    }
}

impl TuneSpec {
    /// Checks the spec against `base`.
    pub fn validate(&self, base: &Experiment) -> Result<(), StudyError> {
        super::grid::validate(&self.axes, &base.settings)?;
        if self.axes.iter().any(|a| a.steps < 3) {
            return Err(StudyError::new(
                "vary",
                "each axis needs at least 3 points per round",
            ));
        }
        if !(0.0..1.0).contains(&self.margin) {
            return Err(StudyError::new("tune.margin", "allowed: 0 ≤ F < 1"));
        }
        if let Some(mc) = &self.robust {
            mc.targets(&base.settings)?;
        }
        super::motion::validate(&self.motions.motions, "motions")?;
        Ok(())
    }
}

fn objective_of(o: Objective, r: &Report) -> Option<f64> {
    let m = &r.metrics;
    match o {
        Objective::SettlingTime => m.settling_time_s.filter(|_| m.status == Status::Settled),
        Objective::RmsBase => m.rms_base_after_motion_m,
        Objective::Peak => Some(m.peak_base_excursion_m),
    }
}

fn within_one(spec: &TuneSpec, stability: Stability, r: &Report) -> bool {
    let m = &r.metrics;
    stability != Stability::Diverged
        && !stability.is_unstable()
        && spec.max_tau.is_none_or(|t| m.max_abs_tau_nm <= t)
        && spec
            .max_tip_dev
            .is_none_or(|t| m.max_tip_dev_from_circle_m.is_none_or(|d| d <= t))
}

/// Within the constraints; on a motion set, every motion also settles with no sustained
/// oscillation.
fn within(spec: &TuneSpec, o: &Outcome) -> bool {
    if o.motions.is_empty() {
        return within_one(spec, o.stability, &o.report);
    }
    o.motions.iter().all(|m| {
        let met = &m.report.metrics;
        within_one(spec, m.stability, &m.report)
            && met.status == Status::Settled
            && met.sustained_oscillation.is_none()
    })
}

/// The objective of `o`: aggregated over its motions on a motion set.
fn objective_of_outcome(spec: &TuneSpec, o: &Outcome) -> Option<f64> {
    if o.motions.is_empty() {
        return objective_of(spec.objective, &o.report);
    }
    let v: Vec<Option<f64>> = o
        .motions
        .iter()
        .map(|m| objective_of(spec.objective, &m.report))
        .collect();
    spec.motions.aggregate.of(&v)
}

impl Rules for TuneSpec {
    fn motions(&self) -> &MotionSet {
        &self.motions
    }

    fn within(&self, o: &Outcome) -> bool {
        within(self, o)
    }

    fn objective(&self, o: &Outcome) -> Option<f64> {
        objective_of_outcome(self, o)
    }
}

/// Runs the tuner from `base`; `progress(round, best so far, its objective, runs so far)`
/// reports each round.
pub fn tune(
    base: &Experiment,
    spec: &TuneSpec,
    progress: impl FnMut(usize, Option<&[(String, f64)]>, Option<f64>, usize),
) -> TuneResult {
    tune_cancellable(base, spec, progress, &|| false).expect("never cancelled")
}

/// Simulation runs the tuner makes at most: every round a full grid, each point once plus
/// its Monte Carlo plants when robust (rounds after the first have at most
/// [`REFINE_POINTS`] per axis).
pub fn max_evaluations(spec: &TuneSpec) -> usize {
    let per_point = (1 + spec.robust.as_ref().map_or(0, |m| m.runs)) * spec.motions.motions.len();
    let first = super::grid::runs(&spec.axes);
    let refine: usize = spec
        .axes
        .iter()
        .map(|a| a.steps.min(REFINE_POINTS) as usize)
        .product();
    (first + spec.rounds * refine) * per_point
}

/// [`tune`], stopping with `None` as soon as `cancelled()` is true (checked between
/// lock-step batches).
pub fn tune_cancellable(
    base: &Experiment,
    spec: &TuneSpec,
    progress: impl FnMut(usize, Option<&[(String, f64)]>, Option<f64>, usize),
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<TuneResult> {
    search(base, spec, progress, cancelled, true)
}

/// The search; `staged`: robust points stop once provably not better (see
/// [`robust::robust`]), else every point runs on all its plants (the same answer, which
/// `robust`'s tests check).
fn search(
    base: &Experiment,
    spec: &TuneSpec,
    mut progress: impl FnMut(usize, Option<&[(String, f64)]>, Option<f64>, usize),
    cancelled: &(dyn Fn() -> bool + Sync),
    staged: bool,
) -> Option<TuneResult> {
    let varies_kbd = spec.axes.iter().any(|a| a.param == "kbd");
    let edges = if varies_kbd {
        Some(super::edge::edges(base, &spec.motions, cancelled)?)
    } else {
        None
    };
    let limit_evaluations = edges.as_ref().map_or(0, |e| e.evaluations);
    let binding = edges.as_ref().and_then(|e| e.binding);
    let limit = binding.map(|b| KbdLimit {
        kbd: b.kbd,
        source: match b.source {
            EdgeSource::Linear => LimitSource::LinearAnalysis,
            EdgeSource::Simulated => LimitSource::TraceSweep,
        },
        posture: edges
            .as_ref()
            .and_then(|e| e.motions.iter().find(|m| m.motion == b.motion))
            .map(|m| m.end_posture),
    });
    let kbd_max = binding.map(|b| ((1.0 - spec.margin) * b.kbd).min(b.last_good));
    let mut axes: Vec<Axis> = spec.axes.clone();
    if let Some(cap) = kbd_max {
        for a in axes.iter_mut().filter(|a| a.param == "kbd") {
            a.to = a.to.min(cap);
            a.from = a.from.min(a.to);
        }
    }
    let mut evaluations = 0;
    let mut best: Option<Candidate> = None;
    let mut seen = Seen::new();
    for round in 0..=spec.rounds {
        let known = best
            .as_ref()
            .and_then(|b| Some((b.objective?, b.plants.as_deref()?)));
        let run = Search {
            base,
            spec,
            staged,
            cancelled,
        };
        let cands = evaluate(
            &run,
            &axes,
            &mut evaluations,
            &mut seen,
            known.filter(|_| staged),
        )?;
        for c in cands {
            let better = match (&best, c.objective) {
                (_, None) => false,
                (None, Some(_)) => true,
                (Some(b), Some(v)) => v < b.objective.unwrap_or(f64::INFINITY),
            };
            if better {
                best = Some(c);
            }
        }
        progress(
            round,
            best.as_ref().map(|b| b.values.as_slice()),
            best.as_ref().and_then(|b| b.objective),
            evaluations,
        );
        let Some(b) = &best else { break };
        // Next round: the same number of points around the best, ± one step of this round.
        let lo_hi: Vec<(f64, f64)> = spec
            .axes
            .iter()
            .map(|a| {
                let (mut from, mut to) = (a.from, a.to);
                if a.param == "kbd"
                    && let Some(cap) = kbd_max
                {
                    to = to.min(cap);
                    from = from.min(to);
                }
                (from, to)
            })
            .collect();
        for (k, a) in axes.iter_mut().enumerate() {
            let step = (a.to - a.from) / (a.steps - 1) as f64;
            let centre = b.values[k].1;
            a.from = (centre - step).max(lo_hi[k].0);
            a.to = (centre + step).min(lo_hi[k].1);
            a.steps = a.steps.min(REFINE_POINTS);
        }
    }
    let explanation = explain(spec, best.as_ref(), binding, edges.as_ref(), kbd_max);
    Some(TuneResult {
        tuned: true,
        objective: spec.objective,
        robust_runs: spec.robust.as_ref().map(|m| m.runs),
        best: best.as_ref().map(|b| b.values.iter().cloned().collect()),
        objective_value: best.as_ref().and_then(|b| b.objective),
        report: best.as_ref().map(|b| b.nominal.report),
        limit: LimitUsed {
            limit,
            margin: spec.margin,
            kbd_max,
            binding,
            edges: edges.map(|e| e.motions).unwrap_or_default(),
        },
        evaluations,
        limit_evaluations,
        explanation,
    })
}

/// What one search runs on, and how.
#[derive(Clone, Copy)]
struct Search<'a> {
    base: &'a Experiment,
    spec: &'a TuneSpec,
    /// Robust points stop once provably not better (see [`robust::robust`]).
    staged: bool,
    cancelled: &'a (dyn Fn() -> bool + Sync),
}

/// The candidates evaluated so far, by the bits of their values: a refinement round's grid
/// shares its centre and its ends with the round before, and those are not run again.
type Seen = std::collections::HashMap<Vec<u64>, Candidate>;

fn key(values: &[(String, f64)]) -> Vec<u64> {
    values.iter().map(|(_, v)| v.to_bits()).collect()
}

/// Evaluates every grid point of `axes` not seen before: the nominal run, and the Monte Carlo
/// plants if robust; returns the candidates of the whole grid in its order. `best` is the best
/// objective found before and its plants' objectives: robust points provably not better are
/// not run to the end.
fn evaluate(
    run: &Search,
    axes: &[Axis],
    evaluations: &mut usize,
    seen: &mut Seen,
    best: Option<(f64, &[f64])>,
) -> Option<Vec<Candidate>> {
    let Search {
        base,
        spec,
        staged,
        cancelled,
    } = *run;
    let grid: Vec<Point> = (0..super::grid::runs(axes))
        .map(|i| super::grid::point(base, axes, i))
        .collect();
    let fresh: Vec<Point> = grid
        .iter()
        .filter(|p| !seen.contains_key(&key(&p.vary)))
        .cloned()
        .collect();
    let new = match spec.robust.as_ref() {
        None => {
            let outcomes = run_motions(&fresh, &spec.motions, |_| {}, cancelled)?;
            *evaluations += fresh.len() * spec.motions.motions.len();
            fresh
                .iter()
                .zip(outcomes)
                .map(|(p, o)| Candidate {
                    values: p.vary.clone(),
                    objective: within(spec, &o)
                        .then(|| objective_of_outcome(spec, &o))
                        .flatten(),
                    nominal: o,
                    plants: None,
                })
                .collect()
        }
        Some(mc) => robust(spec, mc, fresh, evaluations, best, staged, cancelled)?,
    };
    for c in new {
        seen.insert(key(&c.values), c);
    }
    Some(grid.iter().map(|p| seen[&key(&p.vary)].clone()).collect())
}

/// A setting's name as the dashboard writes it: `kbd` → `Kbd`, `kp1` → `Kp1`, `mhat2` → `M̂2`.
fn display_name(name: &str) -> String {
    match name.strip_prefix("mhat") {
        Some(j) => format!("M̂{j}"),
        None if name.starts_with('k') => {
            let mut c = name.chars();
            c.next()
                .map_or_else(String::new, |f| f.to_uppercase().chain(c).collect())
        }
        None => name.to_string(),
    }
}

/// `x` to four significant digits, without trailing zeros (92.79, 0.02800 → 0.028).
fn significant(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let decimals = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn explain(
    spec: &TuneSpec,
    best: Option<&Candidate>,
    binding: Option<Binding>,
    edges: Option<&super::edge::Edges>,
    kbd_max: Option<f64>,
) -> String {
    let Some(b) = best.filter(|b| b.objective.is_some()) else {
        return "no point in the range met the constraints".into();
    };
    let v = b.objective.unwrap_or_default();
    let gains = b
        .values
        .iter()
        .map(|(k, x)| format!("{} {}", display_name(k), significant(*x)))
        .collect::<Vec<_>>()
        .join(", ");
    let multi = spec.motions.is_multi();
    let (worst, mean) = match spec.motions.aggregate {
        super::motion::Aggregate::Worst => ("worst ", ""),
        super::motion::Aggregate::Mean => ("", "mean "),
    };
    let what = match (spec.objective, multi) {
        (Objective::SettlingTime, false) => format!("settles in {v:.2} s"),
        (Objective::SettlingTime, true) => format!("{worst}{mean}settling {v:.2} s"),
        (Objective::RmsBase, _) => format!("{worst}{mean}RMS base motion {:.3} mm", v * 1e3),
        (Objective::Peak, _) => format!("{worst}{mean}peak base excursion {:.3} mm", v * 1e3),
    };
    let what = if multi && !b.nominal.motions.is_empty() {
        let w = super::worst(&b.nominal.motions);
        format!("{what} ({})", b.nominal.motions[w].motion.describe())
    } else {
        what
    };
    let what = if spec.robust.is_some() {
        format!("{what} (p95 over the Monte Carlo plants)")
    } else {
        what
    };
    let kbd = b.values.iter().find(|(k, _)| k == "kbd").map(|x| x.1);
    let margin = match (kbd, binding) {
        (Some(k), Some(l)) => {
            let source = match l.source {
                EdgeSource::Linear => {
                    format!("the linear limit at the end of the {}", l.motion.describe())
                }
                EdgeSource::Simulated => {
                    let sim = edges.and_then(|e| e.simulated_of(&l.motion));
                    let kind = match sim.map(|s| s.stability) {
                        Some(Stability::Growing) => "a growing oscillation",
                        Some(Stability::Diverged) => "a divergence",
                        _ => "a limit cycle",
                    };
                    let quant = if sim.is_some_and(|s| s.quantisation) {
                        format!(
                            " of about one base-encoder count ({:.2} mm): the gain is amplifying sensor quantisation",
                            crate::control::BASE_QUANTUM * 1e3
                        )
                    } else {
                        String::new()
                    };
                    format!("{kind} of the {} in simulation{quant}", l.motion.describe())
                }
            };
            format!(
                "; {:.0} % below the limit {} — {source}{}",
                100.0 * (1.0 - k / l.kbd),
                significant(l.kbd),
                kbd_max.map_or(String::new(), |m| format!(
                    " (allowed ≤ {})",
                    significant(m)
                ))
            )
        }
        _ => String::new(),
    };
    format!("{gains}: {what}{margin}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_explanation_names_settings_as_the_dashboard_does() {
        assert_eq!(display_name("kbd"), "Kbd");
        assert_eq!(display_name("kp1"), "Kp1");
        assert_eq!(display_name("mhat2"), "M̂2");
        assert_eq!(display_name("filter_hz"), "filter_hz");
        assert_eq!(significant(92.7933276527458), "92.79");
        assert_eq!(significant(118.0), "118");
        assert_eq!(significant(0.028), "0.028");
        assert_eq!(significant(1234.56), "1235");
    }
}
