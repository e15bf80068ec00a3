//! `compare`: damping strategies side by side on one plant. Each candidate is a settings patch
//! (JSON, like `--set` or a PATCH body) over the base settings, run on the motion set, on the
//! nominal plant and over Monte Carlo plants; a row per candidate with its worst-motion metrics,
//! the p95 over the plants and the fraction unstable, sorted, the best marked, each row with the
//! commands that reproduce it. A candidate whose setting this build does not have is reported
//! "not available in this build", never run with the setting dropped.

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::grid::StudyError;
use super::monte_carlo::{MonteCarlo, Spread};
use super::motion::{Aggregate, MotionSet};
use super::summary::percentiles;
use super::{Outcome, Point, run_motions};
use crate::control::Law;
use crate::experiment::{Experiment, simulate_command};
use crate::metrics::Status;
use crate::settings::{Settings, SettingsPatch};

/// The Kbd the tuner finds on the nominal plant over the dashboard's motions with the default
/// 20 % margin [1/s]: `active-damping tune --vary kbd=0:200` → Kbd 61.58, worst settling
/// 15.33 s (circle), 20 % below the simulated edge 77 of the return cubic (docs/studies.md).
/// The default candidates below write it out; a test keeps them equal.
pub const TUNED_KBD: f64 = 61.58;

/// The default candidates as data: (name, what it is, settings patch as JSON).
pub const DEFAULT_CANDIDATES: [(&str, &str, &str); 5] = [
    (
        "lew_moon_tuned",
        "Lew–Moon at its tuned Kbd",
        r#"{"kbd": 61.58}"#,
    ),
    (
        "lew_moon_scheduled",
        "Lew–Moon, Kbd(q_d) = 0.8 × the linear limit at q_d (the Kbd setting, its cap, out of the way)",
        r#"{"law": "scheduled", "kbd": 1000.0}"#,
    ),
    ("lqg", "LQG (default weights)", r#"{"law": "lqg"}"#),
    (
        "zv_pd",
        "ZV shaper + PD only (damping off)",
        r#"{"shaper": "zv", "damping": false}"#,
    ),
    (
        "zvd_lew_moon",
        "ZVD shaper + Lew–Moon at the tuned Kbd",
        r#"{"shaper": "zvd", "kbd": 61.58}"#,
    ),
];

/// The plant spread of a comparison (k_b ±20 %, M̂ ±30 %, friction ±50 %).
pub const DEFAULT_SPREADS: [(&str, f64); 3] = [
    ("base_stiffness", 0.2),
    ("mhat", 0.3),
    ("friction_scale", 0.5),
];

/// Monte Carlo plants per candidate by default.
pub const DEFAULT_RUNS: usize = 16;
/// Run length of a server compare job when none is asked for [s]: the CLI's `--duration`
/// default, so the dashboard's table is the README's (a test in `cli` keeps them equal).
pub const DEFAULT_DURATION: f64 = 30.0;
/// Most candidates one comparison may hold on the server.
pub const MAX_CANDIDATES: usize = 8;
/// Most Monte Carlo plants per candidate on the server (the job's run budget also applies).
pub const MAX_COMPARE_RUNS: usize = 1000;

/// One candidate: a name, a description and a settings patch.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Candidate {
    /// Short name (the table's first column).
    pub name: String,
    /// What it is.
    pub label: String,
    /// The settings patch over the base settings.
    #[schema(value_type = Object)]
    pub patch: Value,
}

/// The default candidates ([`DEFAULT_CANDIDATES`]).
pub fn default_candidates() -> Vec<Candidate> {
    DEFAULT_CANDIDATES
        .iter()
        .map(|(name, label, patch)| Candidate {
            name: (*name).into(),
            label: (*label).into(),
            patch: serde_json::from_str(patch).expect("the default patches are JSON"),
        })
        .collect()
}

/// Parses `NAME=JSON` (a candidate given on the command line).
pub fn parse_candidate(s: &str) -> Result<Candidate, StudyError> {
    let bad = |m: &str| StudyError::new("candidate", format!("{s:?}: {m}; expected NAME={{JSON}}"));
    let (name, json) = s.split_once('=').ok_or_else(|| bad("no '='"))?;
    let patch: Value = serde_json::from_str(json).map_err(|e| bad(&e.to_string()))?;
    if !patch.is_object() {
        return Err(bad("the patch must be a JSON object"));
    }
    Ok(Candidate {
        name: name.trim().into(),
        label: name.trim().into(),
        patch,
    })
}

/// A comparison: candidates, motions, plants.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareSpec {
    /// The candidates, in the order given.
    pub candidates: Vec<Candidate>,
    /// The motions each runs.
    pub motions: MotionSet,
    /// The Monte Carlo plants (runs, seed, spreads); 0 runs = nominal only.
    pub plants: MonteCarlo,
}

impl Default for CompareSpec {
    fn default() -> Self {
        Self {
            candidates: default_candidates(),
            motions: MotionSet::default(),
            plants: MonteCarlo {
                runs: DEFAULT_RUNS,
                seed: super::monte_carlo::DEFAULT_SEED,
                spread: DEFAULT_SPREADS
                    .iter()
                    .map(|(p, f)| Spread {
                        param: (*p).into(),
                        fraction: *f,
                    })
                    .collect(),
            },
        }
    }
}

/// A candidate's metrics on the nominal plant, worst over the motions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct NominalMetrics {
    /// Worst 5 % settling time [s] (`None`: some motion did not settle).
    pub settling_time_s: Option<f64>,
    /// Worst absolute-band settling time [s] (`None`: some motion did not settle in it).
    pub settling_time_abs_s: Option<f64>,
    /// Largest peak |y_b| [m].
    pub peak_base_excursion_m: f64,
    /// Largest max |τ| [N m].
    #[serde(rename = "max_abs_tau_Nm")]
    pub max_abs_tau_nm: f64,
    /// Largest max |q_d − q| over both joints [rad].
    pub max_track_err_rad: f64,
    /// Largest residual vibration energy ∫ y² dt after the motion [m² s].
    pub residual_energy_m2s: Option<f64>,
    /// Every motion stable (and none diverged).
    pub stable: bool,
}

/// The p95 over the Monte Carlo plants of each plant's worst motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct SpreadMetrics {
    /// Plants run.
    pub plants: usize,
    /// p95 of the worst 5 % settling time [s] (`None`: more than 5 % did not settle).
    pub p95_settling_time_s: Option<f64>,
    /// p95 of the worst absolute-band settling time [s].
    pub p95_settling_time_abs_s: Option<f64>,
    /// p95 of the largest peak |y_b| [m].
    pub p95_peak_base_excursion_m: Option<f64>,
    /// Fraction of plants with an unstable or diverged motion.
    pub fraction_unstable: f64,
}

/// One row of the comparison.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CompareRow {
    /// The candidate.
    pub candidate: Candidate,
    /// `None` when the candidate ran; else why not (e.g. "not available in this build: …").
    pub unavailable: Option<String>,
    /// Nominal metrics (when it ran).
    pub nominal: Option<NominalMetrics>,
    /// Monte Carlo metrics (when it ran and plants were asked for).
    pub spread: Option<SpreadMetrics>,
    /// The control law it ran (`None` when it did not run); `lqr_ideal` is marked "not
    /// realisable" wherever the row is shown.
    #[schema(schema_with = law_schema)]
    pub law: Option<Law>,
    /// Kbd is past a known (linear) stability edge of a motion (the fixed law only).
    pub past_edge: bool,
    /// The best row: the first, in the sorted order, that ran, is stable on every plant and
    /// not past an edge.
    pub best: bool,
    /// The `simulate` command of each nominal motion run.
    pub commands: Vec<String>,
    /// The `sweep --monte-carlo` command that runs the same plants on the same motions (each of
    /// its run lines carries every motion's metrics, from which this row's spread metrics are
    /// taken: worst over the motions, then p95 over the plants); `None` for nominal only.
    pub sweep_command: Option<String>,
}

/// What [`compare`] answers.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CompareResult {
    /// Rows sorted: ran before not, stable before unstable, then by the worst absolute-band
    /// settling time, then the p95 of it.
    pub rows: Vec<CompareRow>,
    /// The motions.
    #[schema(value_type = MotionSetSchema)]
    pub motions: MotionSet,
    /// Runs made.
    pub evaluations: usize,
}

/// The schema of a [`MotionSet`] as it serialises (the motions by name).
#[derive(ToSchema)]
#[schema(as = MotionSet)]
#[allow(dead_code)] // a schema only: the wire type is `MotionSet`
struct MotionSetSchema {
    /// The motions, e.g. ["cubic@0,0", "cubic@1,1", "circle@0,0"] (TRAJECTORY@Q1,Q2).
    motions: Vec<String>,
    /// Worst (default) or mean.
    aggregate: super::motion::Aggregate,
}

/// The `law` a row ran: one of the `law` setting's choices, or null (it did not run).
fn law_schema() -> utoipa::openapi::schema::ObjectBuilder {
    use utoipa::openapi::schema::{ObjectBuilder, SchemaType, Type};
    let choices = crate::settings::field_named("law").and_then(|f| match f.domain {
        crate::settings::Domain::Choice(c) => Some(c.to_vec()),
        _ => None,
    });
    let mut values: Vec<Value> = choices
        .unwrap_or_default()
        .into_iter()
        .map(Value::from)
        .collect();
    values.push(Value::Null);
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::String, Type::Null]))
        .enum_values(Some(values))
        .description(Some(
            "The control law it ran (null: it did not run); lqr_ideal is not realisable",
        ))
}

/// Simulation runs [`compare`] makes for `spec` over `base`: every candidate that can run,
/// on the nominal plant and each Monte Carlo plant, on every motion.
pub fn evaluations(base: &Settings, spec: &CompareSpec) -> usize {
    let runnable = spec
        .candidates
        .iter()
        .filter(|c| candidate_settings(base, c).is_ok())
        .count();
    runnable * (1 + spec.plants.runs) * spec.motions.motions.len()
}

/// The settings of `c` over `base`, or why the candidate cannot run in this build.
pub fn candidate_settings(base: &Settings, c: &Candidate) -> Result<Settings, String> {
    let patch = SettingsPatch::from_json(&c.patch, None).map_err(|e| {
        if e.message.starts_with("unknown field") {
            format!(
                "not available in this build: it needs the setting {:?}, which this build does not have",
                e.field
            )
        } else {
            format!("invalid candidate: {e}")
        }
    })?;
    base.patched(&patch).map_err(|e| {
        if e.field.is_empty() {
            format!("invalid candidate: {e}")
        } else {
            // A choice this build does not know (e.g. a law added later) is also "not here".
            format!("not available in this build or invalid: {e}")
        }
    })
}

/// Runs the comparison from `base` (its duration; its trajectory is replaced by each motion).
pub fn compare(base: &Experiment, spec: &CompareSpec) -> Result<CompareResult, StudyError> {
    compare_cancellable(base, spec, |_| {}, &|| false).map(|r| r.expect("never cancelled"))
}

/// [`compare`], telling `progress` of each lock-step batch's runs as they finish (from the
/// pool's threads) and stopping, `Ok(None)`, within one batch once `cancelled()` is true.
/// Same runs, same order, same answer as [`compare`].
pub fn compare_cancellable(
    base: &Experiment,
    spec: &CompareSpec,
    progress: impl Fn(usize) + Sync,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<Option<CompareResult>, StudyError> {
    let targets = if spec.plants.runs > 0 {
        spec.plants.targets(&base.settings)?
    } else {
        Vec::new()
    };
    let per = 1 + spec.plants.runs;
    let mut prepared = Vec::new();
    let mut points = Vec::new();
    for c in &spec.candidates {
        match candidate_settings(&base.settings, c) {
            Err(why) => prepared.push((c, None, Some(why))),
            Ok(s) => {
                let e = Experiment {
                    settings: s,
                    ..*base
                };
                let first = points.len();
                points.push(Point::new(first, Vec::new(), e));
                for i in 0..spec.plants.runs {
                    let mut p = spec.plants.point(&e, &targets, i);
                    p.index = first + 1 + i;
                    points.push(p);
                }
                prepared.push((c, Some(e), None));
            }
        }
    }
    let Some(outcomes) = run_motions(&points, &spec.motions, progress, cancelled) else {
        return Ok(None);
    };
    let evaluations = outcomes.len() * spec.motions.motions.len();
    let mut next = 0;
    let mut rows: Vec<CompareRow> = prepared
        .into_iter()
        .map(|(c, e, why)| match e {
            None => CompareRow {
                candidate: c.clone(),
                unavailable: why,
                nominal: None,
                spread: None,
                law: None,
                past_edge: false,
                best: false,
                commands: Vec::new(),
                sweep_command: None,
            },
            Some(e) => {
                let runs = &outcomes[next..next + per];
                next += per;
                row(c, &e, spec, runs)
            }
        })
        .collect();
    rows.sort_by(|a, b| sort_key(a).partial_cmp(&sort_key(b)).expect("no NaN keys"));
    if let Some(best) = rows.iter_mut().find(|r| {
        r.unavailable.is_none()
            && !r.past_edge
            && r.nominal.is_some_and(|n| n.stable)
            && r.spread.is_none_or(|s| s.fraction_unstable == 0.0)
    }) {
        best.best = true;
    }
    Ok(Some(CompareResult {
        rows,
        motions: spec.motions.clone(),
        evaluations,
    }))
}

fn sort_key(r: &CompareRow) -> (u8, f64, f64) {
    let Some(n) = r.nominal else {
        return (3, 0.0, 0.0);
    };
    let unstable = !n.stable || r.spread.is_some_and(|s| s.fraction_unstable > 0.0);
    let rank = if r.past_edge || unstable { 1 } else { 0 };
    let inf = f64::INFINITY;
    (
        rank,
        n.settling_time_abs_s.unwrap_or(inf),
        r.spread
            .and_then(|s| s.p95_settling_time_abs_s)
            .unwrap_or(inf),
    )
}

/// The per-motion runs of an outcome (a one-motion set keeps its run at the top).
fn motion_runs(o: &Outcome) -> Vec<(crate::metrics::Metrics, bool)> {
    let unstable = |s: super::stability::Stability| s.is_unstable();
    if o.motions.is_empty() {
        vec![(o.report.metrics, unstable(o.stability))]
    } else {
        o.motions
            .iter()
            .map(|m| (m.report.metrics, unstable(m.stability)))
            .collect()
    }
}

fn settled(m: &crate::metrics::Metrics, t: Option<f64>) -> Option<f64> {
    t.filter(|_| m.status == Status::Settled)
}

fn nominal_of(o: &Outcome) -> NominalMetrics {
    let runs = motion_runs(o);
    let max = |f: &dyn Fn(&crate::metrics::Metrics) -> f64| {
        runs.iter().map(|(m, _)| f(m)).fold(0.0, f64::max)
    };
    let all = |f: &dyn Fn(&crate::metrics::Metrics) -> Option<f64>| {
        Aggregate::Worst.of(&runs.iter().map(|(m, _)| f(m)).collect::<Vec<_>>())
    };
    NominalMetrics {
        settling_time_s: all(&|m| settled(m, m.settling_time_s)),
        settling_time_abs_s: all(&|m| settled(m, m.settling_time_abs_s)),
        peak_base_excursion_m: max(&|m| m.peak_base_excursion_m),
        max_abs_tau_nm: max(&|m| m.max_abs_tau_nm),
        max_track_err_rad: max(&|m| m.max_track_err_rad[0].max(m.max_track_err_rad[1])),
        residual_energy_m2s: all(&|m| m.residual_energy_m2s),
        stable: runs.iter().all(|(m, u)| !u && m.status != Status::Diverged),
    }
}

/// `active-damping sweep --monte-carlo …` over the plants and motions of `spec` with the
/// settings of `e`, every setting as its flag.
fn sweep_command(e: &Experiment, spec: &CompareSpec) -> String {
    let spread = spec
        .plants
        .spread
        .iter()
        .map(|s| format!("{}={}", s.param, s.fraction))
        .collect::<Vec<_>>()
        .join(",");
    let motions = spec
        .motions
        .motions
        .iter()
        .map(|m| m.name())
        .collect::<Vec<_>>()
        .join(",");
    let mut cmd = format!(
        "active-damping sweep --monte-carlo {} --seed {} --spread {spread} --motions {motions} --duration {}",
        spec.plants.runs, spec.plants.seed, e.duration
    );
    let v = e.settings.to_json();
    for f in &crate::settings::FIELDS {
        cmd.push_str(&format!(
            " --{} {}",
            f.name.replace('_', "-"),
            crate::experiment::cli_value(&v[f.name])
        ));
    }
    cmd
}

fn row(c: &Candidate, e: &Experiment, spec: &CompareSpec, runs: &[Outcome]) -> CompareRow {
    let set = &spec.motions;
    let nominal = nominal_of(&runs[0]);
    let plants: Vec<NominalMetrics> = runs[1..].iter().map(nominal_of).collect();
    let spread = (!plants.is_empty()).then(|| {
        let p95 = |f: &dyn Fn(&NominalMetrics) -> Option<f64>| {
            percentiles(&plants.iter().map(f).collect::<Vec<_>>()).p95
        };
        SpreadMetrics {
            plants: plants.len(),
            p95_settling_time_s: p95(&|n| n.settling_time_s),
            p95_settling_time_abs_s: p95(&|n| n.settling_time_abs_s),
            p95_peak_base_excursion_m: p95(&|n| Some(n.peak_base_excursion_m)),
            fraction_unstable: plants.iter().filter(|n| !n.stable).count() as f64
                / plants.len() as f64,
        }
    });
    let g = e.settings.gains();
    // The Kbd edge is the fixed law's: the scheduled law keeps (1 − margin) below the linear
    // limit at every posture by construction (its Kbd setting is only a cap), and the LQG laws
    // do not use Kbd.
    let past_edge = e.settings.controller.law == Law::LewMoon
        && g.damping
        && g.kbd > 0.0
        && super::edge::linear_edges(e, set).past(g.kbd).is_some();
    let commands = set
        .motions
        .iter()
        .map(|m| simulate_command(m.trajectory, e.duration, m.start_q, &e.settings))
        .collect();
    CompareRow {
        candidate: c.clone(),
        unavailable: None,
        nominal: Some(nominal),
        spread,
        law: Some(e.settings.controller.law),
        past_edge,
        best: false,
        commands,
        sweep_command: (spec.plants.runs > 0).then(|| sweep_command(e, spec)),
    }
}

/// The comparison as a text table (one line per row, the best marked `*`).
pub fn table(r: &CompareResult) -> String {
    let opt = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v:.2}"));
    let mut out = format!(
        "{:<2}{:<20} {:>8} {:>8} {:>8} {:>7} {:>7} {:>9} {:>9} {:>6}  {}\n",
        "",
        "candidate",
        "ts5%[s]",
        "ts1mm[s]",
        "peak[mm]",
        "τmax",
        "err[mr]",
        "p95ts5%",
        "p95ts1mm",
        "unst.",
        "note"
    );
    for row in &r.rows {
        let mark = if row.best { "* " } else { "  " };
        match (row.nominal, &row.unavailable) {
            (Some(n), _) => {
                let s = row.spread;
                out.push_str(&format!(
                    "{mark}{:<20} {:>8} {:>8} {:>8.2} {:>7.2} {:>7.1} {:>9} {:>9} {:>6}  {}\n",
                    row.candidate.name,
                    opt(n.settling_time_s),
                    opt(n.settling_time_abs_s),
                    n.peak_base_excursion_m * 1e3,
                    n.max_abs_tau_nm,
                    n.max_track_err_rad * 1e3,
                    opt(s.and_then(|s| s.p95_settling_time_s)),
                    opt(s.and_then(|s| s.p95_settling_time_abs_s)),
                    s.map_or("—".into(), |s| format!(
                        "{:.0}%",
                        100.0 * s.fraction_unstable
                    )),
                    [
                        (!n.stable).then_some("unstable"),
                        row.past_edge.then_some("past a Kbd edge"),
                        (row.law == Some(Law::LqrIdeal))
                            .then_some("true state: a bound, not realisable"),
                    ]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join(", ")
                ));
            }
            (None, why) => out.push_str(&format!(
                "{mark}{:<20} {}\n",
                row.candidate.name,
                why.as_deref().unwrap_or("")
            )),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn default_candidates_are_the_five_and_parse() {
        let c = default_candidates();
        assert_eq!(c.len(), 5);
        assert!(c.iter().all(|c| c.patch.is_object()));
        // The fixed law at the tuned Kbd; the schedule with its cap (the Kbd setting) out of
        // the way, so it is its own table that limits it.
        for c in c.iter().filter(|c| c.name.contains("lew_moon")) {
            let kbd = if c.name.contains("scheduled") {
                1000.0
            } else {
                TUNED_KBD
            };
            assert_eq!(c.patch["kbd"], json!(kbd), "{}", c.name);
        }
    }

    #[test]
    fn an_unknown_setting_is_not_available_never_dropped() {
        let c = Candidate {
            name: "x".into(),
            label: "x".into(),
            patch: json!({"no_such_setting": 1}),
        };
        let e = candidate_settings(&Settings::default(), &c).unwrap_err();
        assert!(e.starts_with("not available in this build"), "{e}");
        assert!(e.contains("no_such_setting"), "{e}");
        let bad = Candidate {
            patch: json!({"kbd": -3}),
            ..c.clone()
        };
        assert!(candidate_settings(&Settings::default(), &bad).is_err());
        let ok = Candidate {
            patch: json!({"shaper": "zv", "damping": false}),
            ..c
        };
        let s = candidate_settings(&Settings::default(), &ok).unwrap();
        assert!(!s.gains.damping);
    }

    #[test]
    fn parses_command_line_candidates() {
        let c = parse_candidate(r#"pd={"damping": false}"#).unwrap();
        assert_eq!(c.name, "pd");
        assert_eq!(c.patch, json!({"damping": false}));
        assert!(parse_candidate("pd").is_err());
        assert!(parse_candidate("pd=[1]").is_err());
        assert!(parse_candidate("pd={").is_err());
    }
}
