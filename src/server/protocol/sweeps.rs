//! Sweep and tune jobs on the wire: the `POST /api/sweeps` body (the CLI's `sweep` / `tune`
//! vocabulary as JSON) parsed into a [`JobSpec`], and every answer and stream message about
//! jobs: [`SweepCreated`], [`SweepJobBody`] with its [`SweepResult`] rows, [`SweepList`], the
//! stream's [`SweepProgress`], and the recorded studies' [`StudyList`] and [`StudyDeleted`].

use serde::Serialize;
use serde_json::{Map, Value};

use crate::server::http::body::object;
use crate::server::http::error::FieldError;
use crate::server::live::wire::trajectory_names;
use crate::control::TrajectoryKind;
use crate::experiment::Experiment;
use crate::limits::Limit;
use crate::settings::{Settings, SettingsPatch};
use crate::study::grid::{Axis, MAX_STEPS, StudyError};
use crate::study::monte_carlo::{MonteCarlo, Spread};
use crate::study::plan::Plan;
use crate::study::stability::KbdLimit;
use crate::study::summary::Summary;
use crate::study::tune::{self, Objective, TuneResult, TuneSpec};

/// Most runs one server job may make (a grid's or Monte Carlo's runs, or the tuner's
/// evaluations at most): bounds the job's result memory.
pub const MAX_JOB_RUNS: usize = 10_000;
/// Most simulated seconds one server job may cost (runs × duration) [s].
pub const MAX_JOB_SIM_SECONDS: f64 = 500_000.0;
/// Run length of a server job's runs [s].
pub const JOB_DURATION: Limit = Limit {
    name: "duration",
    min: 0.002,
    max: 600.0,
    unit: "s",
    step: 1.0,
};
/// Largest seed (2⁵³ − 1: every whole number up to it is exact in JSON's doubles).
pub const MAX_SEED: u64 = (1 << 53) - 1;
/// Most axes of a grid job.
pub const MAX_AXES: usize = 3;
/// Refinement rounds a tune job may ask for.
pub const MAX_ROUNDS: u64 = 20;

/// Keys of the `POST /api/sweeps` body.
pub const SWEEP_REQUEST_KEYS: [&str; 9] = [
    "vary",
    "monte_carlo",
    "spread",
    "seed",
    "duration",
    "trajectory",
    "start_q",
    "settings",
    "tune",
];
/// Keys of its `tune` object.
pub const TUNE_KEYS: [&str; 5] = ["objective", "max_tau", "max_tip_dev", "margin", "rounds"];

/// What a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// A grid of one to three axes (a 1-D sweep is a one-axis grid).
    Grid,
    /// Monte Carlo samples around the base.
    MonteCarlo,
    /// The auto-tuner.
    Tune,
}

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting for the running job to finish.
    Queued,
    /// Running on the job pool.
    Running,
    /// Finished; `summary` (or `tune`) holds the answer.
    Done,
    /// Cancelled by `DELETE` (or the server stopping) before it finished.
    Cancelled,
    /// Stopped by an error (`error` says which).
    Failed,
}

impl JobStatus {
    /// True once the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Done | Self::Cancelled | Self::Failed)
    }
}

/// What the job runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Work {
    /// A grid or Monte Carlo study.
    Study(Plan),
    /// The tuner.
    Tune(TuneSpec),
}

/// The tuner's options, echoed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneEcho {
    /// What is minimised.
    pub objective: Objective,
    /// Largest allowed max |τ| [N m].
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m].
    pub max_tip_dev: Option<f64>,
    /// Kbd stays ≤ (1 − margin) × the stability limit.
    pub margin: f64,
    /// Refinement rounds after the coarse grid.
    pub rounds: usize,
}

/// The request as the server understood it: every default filled in, the full base settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRequestEcho {
    /// Grid, Monte Carlo or tune.
    pub kind: JobKind,
    /// Grid axes, or the tuner's ranges (`steps` = points per axis of its coarse grid).
    pub vary: Vec<Axis>,
    /// The Monte Carlo study, or the tuner's robust plants.
    pub monte_carlo: Option<MonteCarlo>,
    /// Run length [s].
    pub duration: f64,
    /// Reference motion.
    pub trajectory: TrajectoryKind,
    /// Rest posture the motion starts from [rad] (`null`: the trajectory's start).
    pub start_q: Option<[f64; 2]>,
    /// The base settings (the live settings when the job was posted, with the patch).
    pub settings: Settings,
    /// The tuner's options (tune jobs).
    pub tune: Option<TuneEcho>,
}

/// A parsed, validated job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// What every run starts from.
    pub base: Experiment,
    /// What runs.
    pub work: Work,
    /// The request, normalised.
    pub echo: SweepRequestEcho,
}

impl JobSpec {
    /// Grid, Monte Carlo or tune.
    pub fn kind(&self) -> JobKind {
        self.echo.kind
    }

    /// Runs the job makes (the tuner: at most).
    pub fn total(&self) -> usize {
        match &self.work {
            Work::Study(p) => p.runs(),
            Work::Tune(t) => tune::max_evaluations(t),
        }
    }
}

fn study_field(flag: &str) -> String {
    match flag {
        "--robust" => "monte_carlo".into(),
        "--margin" => "tune.margin".into(),
        f => f.trim_start_matches("--").replace('-', "_"),
    }
}

fn study_error(e: StudyError) -> FieldError {
    let field = study_field(&e.flag);
    let allowed = allowed_of(&field);
    FieldError::new(&field, e.message, allowed)
}

fn allowed_of(field: &str) -> String {
    match field {
        "vary" => format!(
            "1…{MAX_AXES} of {{\"param\": a numeric setting (kbd, kp1, filter_hz, …), \"from\", \"to\": in its range, \"steps\": 1…{MAX_STEPS}}}"
        ),
        "monte_carlo" => format!("a whole number of runs, 1…{MAX_JOB_RUNS}"),
        "spread" => {
            "an object {\"setting\": F} of relative spreads 0 ≤ F < 1, e.g. {\"base_stiffness\": 0.2, \"mhat\": 0.3}".into()
        }
        "seed" => format!("a whole number 0…{MAX_SEED}"),
        "tune.margin" => "0 ≤ margin < 1".into(),
        _ => String::new(),
    }
}

fn bad(field: &str, error: impl Into<String>) -> FieldError {
    FieldError::new(field, error, allowed_of(field))
}

/// A whole number in `lo..=hi`, also when written as 64.0.
fn whole(v: &Value, field: &str, lo: u64, hi: u64, allowed: &str) -> Result<u64, FieldError> {
    v.as_f64()
        .filter(|x| x.fract() == 0.0 && *x >= lo as f64 && *x <= hi as f64)
        .map(|x| x as u64)
        .ok_or_else(|| {
            FieldError::new(
                field,
                format!("{field} = {v} is not a whole number in range"),
                allowed,
            )
        })
}

fn no_unknown(obj: &Map<String, Value>, keys: &[&str], prefix: &str) -> Result<(), FieldError> {
    match obj.keys().find(|k| !keys.contains(&k.as_str())) {
        Some(k) => Err(FieldError::new(
            &format!("{prefix}{k}"),
            format!("unknown field {k:?}"),
            keys.join(", "),
        )),
        None => Ok(()),
    }
}

fn axes_of(v: &Value, tuning: bool) -> Result<Vec<Axis>, FieldError> {
    let arr = v
        .as_array()
        .filter(|a| (1..=MAX_AXES).contains(&a.len()))
        .ok_or_else(|| bad("vary", format!("expected an array of 1…{MAX_AXES} axes")))?;
    let default_steps = match arr.len() {
        1 => tune::DEFAULT_GRID_1D,
        _ => tune::DEFAULT_GRID,
    };
    arr.iter()
        .enumerate()
        .map(|(i, a)| {
            let f = format!("vary[{i}]");
            let m = a
                .as_object()
                .ok_or_else(|| FieldError::new(&f, "expected an object", allowed_of("vary")))?;
            no_unknown(m, &["param", "from", "to", "steps"], &format!("{f}."))?;
            let param = m
                .get("param")
                .and_then(Value::as_str)
                .ok_or_else(|| {
                    FieldError::new(
                        &format!("{f}.param"),
                        "expected a setting name",
                        allowed_of("vary"),
                    )
                })?
                .replace('-', "_");
            let num = |k: &str| {
                m.get(k).and_then(Value::as_f64).ok_or_else(|| {
                    FieldError::new(&format!("{f}.{k}"), "expected a number", allowed_of("vary"))
                })
            };
            let steps = match m.get("steps") {
                None if tuning => default_steps,
                None => {
                    return Err(FieldError::new(
                        &format!("{f}.steps"),
                        "steps is required",
                        allowed_of("vary"),
                    ));
                }
                Some(s) => whole(
                    s,
                    &format!("{f}.steps"),
                    1,
                    MAX_STEPS as u64,
                    &allowed_of("vary"),
                )? as u32,
            };
            Ok(Axis {
                param,
                from: num("from")?,
                to: num("to")?,
                steps,
            })
        })
        .collect()
}

fn spread_of(v: &Value) -> Result<Vec<Spread>, FieldError> {
    let m = v
        .as_object()
        .filter(|m| !m.is_empty())
        .ok_or_else(|| bad("spread", "expected a non-empty object"))?;
    m.iter()
        .map(|(k, f)| {
            let fraction = f
                .as_f64()
                .filter(|x| (0.0..1.0).contains(x))
                .ok_or_else(|| bad("spread", format!("spread.{k} = {f} is not in [0, 1)")))?;
            Ok(Spread {
                param: k.replace('-', "_"),
                fraction,
            })
        })
        .collect()
}

fn positive(obj: &Map<String, Value>, key: &str, field: &str) -> Result<Option<f64>, FieldError> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => v
            .as_f64()
            .filter(|x| x.is_finite() && *x > 0.0)
            .map(Some)
            .ok_or_else(|| {
                FieldError::new(
                    field,
                    format!("{field} = {v} is not a number > 0"),
                    "a finite number > 0, or null",
                )
            }),
    }
}

fn tune_of(v: &Value) -> Result<TuneEcho, FieldError> {
    let m = v
        .as_object()
        .ok_or_else(|| FieldError::new("tune", "expected an object", TUNE_KEYS.join(", ")))?;
    no_unknown(m, &TUNE_KEYS, "tune.")?;
    let objective = match m.get("objective") {
        None => Objective::SettlingTime,
        Some(o) => serde_json::from_value(o.clone()).map_err(|_| {
            FieldError::new(
                "tune.objective",
                format!("tune.objective = {o} is not one of the options"),
                "settling_time | rms_base | peak",
            )
        })?,
    };
    let margin = match m.get("margin") {
        None => 0.2,
        Some(x) => x
            .as_f64()
            .filter(|x| (0.0..1.0).contains(x))
            .ok_or_else(|| bad("tune.margin", format!("tune.margin = {x} is out of range")))?,
    };
    let rounds = match m.get("rounds") {
        None => 4,
        Some(r) => whole(
            r,
            "tune.rounds",
            0,
            MAX_ROUNDS,
            &format!("a whole number 0…{MAX_ROUNDS}"),
        )? as usize,
    };
    Ok(TuneEcho {
        objective,
        max_tau: positive(m, "max_tau", "tune.max_tau")?,
        max_tip_dev: positive(m, "max_tip_dev", "tune.max_tip_dev")?,
        margin,
        rounds,
    })
}

fn posture_of(v: &Value) -> Result<Option<[f64; 2]>, FieldError> {
    if v.is_null() {
        return Ok(None);
    }
    let badp = |msg: String| {
        FieldError::new(
            "start_q",
            msg,
            format!("[q1, q2], {}, or null", crate::limits::POSTURE_ALLOWED),
        )
    };
    let arr = v
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| badp("expected an array of two numbers".into()))?;
    let num = |x: &Value| x.as_f64().ok_or_else(|| badp("expected numbers".into()));
    crate::limits::check_posture([num(&arr[0])?, num(&arr[1])?])
        .map(Some)
        .map_err(badp)
}

/// `POST /api/sweeps` body → a validated job over `current` (the live settings).
///
/// `{"vary": [{"param", "from", "to", "steps"}, …]}` is a grid; `{"monte_carlo": N, "spread":
/// {"name": F, …}, "seed": S}` a Monte Carlo; either with `"tune": {…}` is a tune job (then
/// `vary` gives the searched ranges, `steps` optional, and `monte_carlo` the robust plants).
/// `duration` (default 20 s), `trajectory` (cubic), `start_q` (null) and a `settings` patch
/// complete the base experiment.
pub fn parse_sweep_request(body: &Value, current: &Settings) -> Result<JobSpec, FieldError> {
    let obj = object(body)?;
    no_unknown(obj, &SWEEP_REQUEST_KEYS, "")?;
    let settings = match obj.get("settings") {
        None => *current,
        Some(v) => current.patched(&SettingsPatch::from_json(v, None)?)?,
    };
    let duration = match obj.get("duration") {
        None => 20.0,
        Some(v) => v
            .as_f64()
            .filter(|x| JOB_DURATION.contains(*x))
            .ok_or_else(|| {
                FieldError::new(
                    "duration",
                    format!("duration = {v} is out of range"),
                    JOB_DURATION.allowed(),
                )
            })?,
    };
    let trajectory = match obj.get("trajectory") {
        None => TrajectoryKind::Cubic,
        Some(v) => serde_json::from_value(v.clone()).map_err(|_| {
            FieldError::new(
                "trajectory",
                format!("trajectory = {v} is not one of the options"),
                trajectory_names().join(" | "),
            )
        })?,
    };
    let start_q = match obj.get("start_q") {
        None => None,
        Some(v) => posture_of(v)?,
    };
    let base = Experiment {
        trajectory,
        duration,
        start_q,
        settings,
    };
    let tune = obj.get("tune").map(tune_of).transpose()?;
    let vary = obj
        .get("vary")
        .map(|v| axes_of(v, tune.is_some()))
        .transpose()?;
    let monte_carlo = match obj.get("monte_carlo") {
        None => {
            for k in ["spread", "seed"] {
                if obj.contains_key(k) {
                    return Err(bad(k, format!("{k} needs monte_carlo")));
                }
            }
            None
        }
        Some(n) => {
            let runs = whole(
                n,
                "monte_carlo",
                1,
                MAX_JOB_RUNS as u64,
                &allowed_of("monte_carlo"),
            )? as usize;
            let spread = spread_of(
                obj.get("spread")
                    .ok_or_else(|| bad("spread", "monte_carlo needs spread"))?,
            )?;
            let seed = match obj.get("seed") {
                None => 0,
                Some(s) => whole(s, "seed", 0, MAX_SEED, &allowed_of("seed"))?,
            };
            Some(MonteCarlo { runs, seed, spread })
        }
    };
    let (kind, work) = match (tune.as_ref(), vary.clone(), monte_carlo.clone()) {
        (Some(t), Some(axes), robust) => {
            let spec = TuneSpec {
                axes,
                objective: t.objective,
                max_tau: t.max_tau,
                max_tip_dev: t.max_tip_dev,
                margin: t.margin,
                robust,
                rounds: t.rounds,
            };
            spec.validate(&base).map_err(|e| {
                if e.flag == "--monte-carlo" {
                    study_error(StudyError::new("--robust", e.message))
                } else {
                    study_error(e)
                }
            })?;
            (JobKind::Tune, Work::Tune(spec))
        }
        (Some(_), None, _) => {
            return Err(bad("vary", "a tune job needs vary (the ranges searched)"));
        }
        (None, Some(_), Some(_)) => {
            return Err(bad(
                "vary",
                "give vary (a grid) or monte_carlo, not both (both only with tune)",
            ));
        }
        (None, Some(axes), None) => (
            JobKind::Grid,
            Work::Study(Plan::grid(base, axes).map_err(study_error)?),
        ),
        (None, None, Some(mc)) => (
            JobKind::MonteCarlo,
            Work::Study(Plan::monte_carlo(base, mc).map_err(study_error)?),
        ),
        (None, None, None) => {
            return Err(bad(
                "vary",
                "give vary (a grid), monte_carlo with spread, or tune",
            ));
        }
    };
    let echo = SweepRequestEcho {
        kind,
        vary: vary.unwrap_or_default(),
        monte_carlo,
        duration,
        trajectory,
        start_q,
        settings,
        tune,
    };
    let spec = JobSpec { base, work, echo };
    let total = spec.total();
    if total > MAX_JOB_RUNS {
        let field = if kind == JobKind::MonteCarlo {
            "monte_carlo"
        } else {
            "vary"
        };
        return Err(FieldError::new(
            field,
            format!(
                "the job would make {total} runs; a server job makes at most {MAX_JOB_RUNS} (use the CLI, or shards, for more)"
            ),
            format!("runs ≤ {MAX_JOB_RUNS}"),
        ));
    }
    if total as f64 * duration > MAX_JOB_SIM_SECONDS {
        return Err(FieldError::new(
            "duration",
            format!(
                "the job would simulate {:.0} s ({total} runs × {duration} s); a server job simulates at most {MAX_JOB_SIM_SECONDS:.0} s",
                total as f64 * duration
            ),
            format!("runs × duration ≤ {MAX_JOB_SIM_SECONDS:.0} s"),
        ));
    }
    Ok(spec)
}

/// `202` answer of `POST /api/sweeps`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepCreated {
    /// The job's id (`GET /api/sweeps/{id}`).
    pub id: u64,
    /// Grid, Monte Carlo or tune.
    pub kind: JobKind,
    /// `queued` or `running`.
    pub status: JobStatus,
    /// Runs the job makes (the tuner: at most).
    pub total: usize,
}

/// Runs done of the total.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Progress {
    /// Runs finished.
    pub done: usize,
    /// Runs in the job (the tuner: at most; it may finish early).
    pub total: usize,
}

/// One finished run of a grid or Monte Carlo job.
pub use crate::study::output::ResultRow as SweepResult;

/// `GET /api/sweeps/{id}`: one job with its results (from `results_from` on).
#[derive(Debug, Clone, Serialize)]
pub struct SweepJobBody {
    /// The id.
    pub id: u64,
    /// Grid, Monte Carlo or tune.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// When it was posted (RFC 3339, UTC).
    pub created_at: String,
    /// Wall time it has run (or ran) [s], `null` while queued.
    pub elapsed_s: Option<f64>,
    /// The request, normalised.
    pub request: SweepRequestEcho,
    /// The Kbd stability limit of the linear analysis for the base settings at the motion's
    /// end posture (what a Kbd axis is marked with), if one exists in the Kbd range; `null`
    /// until the job starts.
    pub kbd_limit: Option<KbdLimit>,
    /// Index in the job's result list of the first result in `results` (`?since=`).
    pub results_from: usize,
    /// Finished runs in the order they finished (grid and Monte Carlo jobs).
    pub results: Vec<SweepResult>,
    /// The study's summary line, once done (grid and Monte Carlo jobs).
    pub summary: Option<Summary>,
    /// The tuner's answer, once done (tune jobs).
    pub tune: Option<TuneResult>,
    /// Why it failed.
    pub error: Option<String>,
    /// Its id in the run notebook's studies, once recorded.
    pub notebook_id: Option<i64>,
}

/// One job in `GET /api/sweeps`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepListItem {
    /// The id.
    pub id: u64,
    /// Grid, Monte Carlo or tune.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// When it was posted (RFC 3339, UTC).
    pub created_at: String,
}

/// `GET /api/sweeps`: the jobs the server holds, newest first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepList {
    /// The jobs (finished ones are kept until newer ones push them out).
    pub jobs: Vec<SweepListItem>,
    /// Jobs that may wait behind the running one.
    pub max_queued: usize,
    /// Threads of the job pool (below the loop's priority).
    pub threads: usize,
}

/// The stream's `{"type": "sweep", …}`: a job's progress (at most a few per second per job,
/// and always once at each status change).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepProgress {
    /// The id.
    pub id: u64,
    /// Grid, Monte Carlo or tune.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// Results available (`GET /api/sweeps/{id}?since=` with the count you have).
    pub results: usize,
}

/// `GET /api/studies` answer.
#[derive(Debug, Serialize)]
pub struct StudyList {
    /// Newest first, without their runs.
    pub studies: Vec<crate::notebook::StoredStudy>,
    /// Studies in the notebook.
    pub total: u64,
}

/// `DELETE /api/studies/{id}` answer.
#[derive(Debug, Serialize)]
pub struct StudyDeleted {
    /// The id.
    pub id: i64,
    /// Always true.
    pub deleted: bool,
}
