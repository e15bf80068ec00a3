//! The `POST /api/sweeps` body: [`SweepRequest`] (the CLI's `sweep` / `tune` / `compare`
//! vocabulary as JSON), its shape check and its check into a validated [`JobSpec`]
//! ([`parse_sweep_request`]), with every error naming the field and what is allowed. The
//! answers are in [`super::wire`].

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer};
use serde_json::Value;
use utoipa::ToSchema;
use utoipa::openapi::schema::{AdditionalProperties, ArrayBuilder, ObjectBuilder, Type};
use utoipa::openapi::{RefOr, Schema};

use crate::control::TrajectoryKind;
use crate::experiment::Experiment;
use crate::server::http::error::FieldError;
use crate::server::live::wire::trajectory_names;
use crate::settings::{Settings, SettingsPatch};
use crate::study::compare::{self, Candidate, CompareSpec, MAX_CANDIDATES, MAX_COMPARE_RUNS};
use crate::study::grid::{Axis, MAX_STEPS, StudyError};
use crate::study::job::{
    DEFAULT_JOB_DURATION, DEFAULT_SEED, JOB_DURATION, JobKind, JobSpec, MAX_AXES, MAX_JOB_RUNS,
    MAX_SEED,
};
use crate::study::monte_carlo::{MonteCarlo, Spread};
use crate::study::motion::{Aggregate, MotionSet};
use crate::study::tune::{self, MAX_ROUNDS, Objective, TuneOptions};

/// A field that may be left out but, when given, is not null.
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// One axis of `vary`: a grid axis, or a range the tuner searches.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AxisBody {
    /// A numeric setting, or one joint of a pair (kp1, mhat2, …).
    #[schema(schema_with = numeric_setting)]
    pub param: String,
    /// First value, in the setting's range and unit.
    pub from: f64,
    /// Last value, in the setting's range and unit.
    pub to: f64,
    /// Values on the axis (required for a grid; a tune's coarse-grid points, default 33 for
    /// one axis, 9 each for more).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = u32, minimum = 1, maximum = 10000)]
    pub steps: Option<f64>,
}

/// The `tune` object: makes the job a tune.
#[derive(Debug, Clone, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TuneBody {
    /// What is minimised (default settling_time).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Objective)]
    pub objective: Option<Value>,
    /// Largest allowed max |τ| [N m].
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m].
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub max_tip_dev: Option<f64>,
    /// Keep Kbd ≤ (1 − margin) × the stability limit.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = f64, minimum = 0, exclusive_maximum = 1, default = json!(tune::DEFAULT_MARGIN))]
    pub margin: Option<f64>,
    /// Refinement rounds after the coarse grid.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = u32, minimum = 0, maximum = 20, default = json!(tune::DEFAULT_ROUNDS))]
    pub rounds: Option<f64>,
}

/// Longest candidate name [characters].
pub const MAX_CANDIDATE_NAME: usize = 40;
/// Longest candidate label [characters].
pub const MAX_CANDIDATE_LABEL: usize = 200;

/// One candidate of a compare job: a name and a settings patch over the job's base settings.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CandidateBody {
    /// Short name (the table's first column), unique in the job.
    #[schema(min_length = 1, max_length = 40)]
    pub name: String,
    /// What it is (default: the name).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = String, max_length = 200)]
    pub label: Option<String>,
    /// A settings patch over the job's base settings, checked like a `PATCH /api/settings`
    /// body (every key a setting, every value in its range).
    #[schema(schema_with = candidate_patch_schema)]
    pub patch: Value,
}

/// `POST /api/sweeps` body: a grid (`vary`), a Monte Carlo (`monte_carlo` + `spread`) or,
/// with `tune`, the auto-tuner over the `vary` ranges (`monte_carlo` + `spread` then give its
/// robust plants), or with `"kind": "compare"` a comparison of `candidates` (default: the
/// five of `active-damping compare`) over `runs` Monte Carlo plants of `spread` — over the
/// current settings with the `settings` patch. A job of more than 10000 runs, or more than
/// 500000 simulated seconds (runs × duration), is answered 422.
#[derive(Debug, Clone, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// What the job is: `compare` makes it a comparison; grid, monte_carlo and tune follow
    /// from the other fields (given, it must match them).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = JobKind)]
    pub kind: Option<Value>,
    /// Compare jobs: the candidates (default: the CLI's five).
    #[serde(default, deserialize_with = "present")]
    #[schema(inline, nullable = false, min_items = 1, max_items = 8)]
    pub candidates: Option<Vec<CandidateBody>>,
    /// Compare jobs: Monte Carlo plants per candidate (0: the nominal plant only).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = u64, minimum = 0, maximum = 1000, default = json!(compare::DEFAULT_RUNS))]
    pub runs: Option<f64>,
    /// Grid axes (the last changes fastest), or the tuner's ranges.
    #[serde(default, deserialize_with = "present")]
    #[schema(inline, nullable = false, min_items = 1, max_items = 3)]
    pub vary: Option<Vec<AxisBody>>,
    /// Monte Carlo samples (needs spread).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = u64, minimum = 1, maximum = 10000)]
    pub monte_carlo: Option<f64>,
    /// {setting: F}, e.g. {"base_stiffness": 0.2, "mhat": 0.3}: each drawn uniformly from
    /// nominal × [1 − F, 1 + F] (compare jobs: default k_b ±20 %, M̂ ±30 %, friction ±50 %).
    #[serde(default, deserialize_with = "present")]
    #[schema(schema_with = spread_schema)]
    pub spread: Option<BTreeMap<String, Value>>,
    /// Seed of the Monte Carlo samples.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = u64, minimum = 0, maximum = 9007199254740991.0, default = json!(DEFAULT_SEED))]
    pub seed: Option<f64>,
    /// Run length [s].
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = f64, minimum = 0.002, maximum = 600, default = json!(DEFAULT_JOB_DURATION))]
    pub duration: Option<f64>,
    /// Reference motion.
    #[serde(default, deserialize_with = "present")]
    #[schema(schema_with = trajectory_schema)]
    pub trajectory: Option<Value>,
    /// Rest posture [rad] the motion starts from, each within ±π; null: the trajectory's start.
    #[serde(default)]
    #[schema(schema_with = posture_schema)]
    pub start_q: Option<Value>,
    /// The motions every point runs, e.g. ["cubic@0,0", "cubic@1,1", "circle@0,0"]
    /// (TRAJECTORY[@Q1,Q2]; `cubic@1,1` is the return cubic). Default: that cycle, the
    /// dashboard's — unless `trajectory` or `start_q` is given, which names the one motion.
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Vec<String>, min_items = 1, max_items = 8, example = json!(["cubic@0,0", "cubic@1,1", "circle@0,0"]))]
    pub motions: Option<Value>,
    /// How a point's motions make one objective (default worst).
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Aggregate)]
    pub aggregate: Option<Value>,
    /// A settings patch on the current settings (the base of every run).
    #[serde(default, deserialize_with = "present")]
    #[schema(schema_with = settings_patch_schema)]
    pub settings: Option<Value>,
    /// Makes the job a tune.
    #[serde(default, deserialize_with = "present")]
    #[schema(inline, nullable = false)]
    pub tune: Option<TuneBody>,
}

fn numeric_setting() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(crate::settings::numeric_names()))
        .description(Some(
            "A numeric setting, or one joint of a pair (kp1, mhat2, …)",
        ))
}

/// The settings a spread may name (a pair spreads both joints).
fn spreadable() -> Vec<&'static str> {
    crate::settings::FIELDS
        .iter()
        .filter(|f| {
            matches!(
                f.domain,
                crate::settings::Domain::Number(_) | crate::settings::Domain::Pair(_)
            )
        })
        .map(|f| f.name)
        .collect()
}

fn spread_schema() -> ObjectBuilder {
    let fraction = ObjectBuilder::new()
        .schema_type(Type::Number)
        .minimum(Some(0.0))
        .exclusive_maximum(Some(1.0))
        .description(Some(
            "Relative half-width F: uniform in nominal × [1 − F, 1 + F]",
        ));
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .min_properties(Some(1))
        .property_names(Some(
            ObjectBuilder::new()
                .schema_type(Type::String)
                .enum_values(Some(spreadable())),
        ))
        .additional_properties(Some(AdditionalProperties::RefOr(RefOr::T(Schema::from(
            fraction,
        )))))
        .description(Some(
            "{setting: F}, e.g. {\"base_stiffness\": 0.2, \"mhat\": 0.3}",
        ))
}

fn trajectory_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(trajectory_names()))
        .default(Some(
            serde_json::to_value(TrajectoryKind::Cubic).unwrap_or_default(),
        ))
        .description(Some("Reference motion"))
}

fn posture_schema() -> RefOr<Schema> {
    let b = ArrayBuilder::new()
        .schema_type(utoipa::openapi::schema::SchemaType::from_iter([
            Type::Array,
            Type::Null,
        ]))
        .items(
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .minimum(Some(crate::limits::JOINT_ANGLE.min))
                .maximum(Some(crate::limits::JOINT_ANGLE.max)),
        )
        .min_items(Some(2))
        .max_items(Some(2))
        .description(Some(
            "Rest posture [rad] the motion starts from, each within ±π; null: the trajectory's start",
        ));
    RefOr::T(Schema::from(b))
}

fn candidate_patch_schema() -> ObjectBuilder {
    crate::server::http::settings_schema::object_builder(
        None,
        false,
        "A settings patch over the job's base settings, checked like a PATCH /api/settings body.",
    )
    .min_properties(None)
}

fn settings_patch_schema() -> ObjectBuilder {
    crate::server::http::settings_schema::object_builder(
        None,
        false,
        "A settings patch on the current settings (the base of every run).",
    )
    .min_properties(None)
}

/// What is allowed of the request's top-level `field`, in words.
fn allowed_of(field: &str) -> String {
    let top = field.split(['.', '[']).next().unwrap_or_default();
    match top {
        "kind" => JobKind::ALL.map(JobKind::name).join(" | "),
        "candidates" if field.ends_with(".name") => format!(
            "a unique name of 1…{MAX_CANDIDATE_NAME} characters"
        ),
        "candidates" if field.ends_with(".label") => {
            format!("a text of at most {MAX_CANDIDATE_LABEL} characters")
        }
        "candidates" if field.ends_with(".patch") => {
            "an object of settings (GET /api/config lists them)".into()
        }
        "candidates" => format!(
            "1…{MAX_CANDIDATES} of {{\"name\": a unique name, \"label\"?: text, \"patch\": {{setting: value}}}}"
        ),
        "runs" => format!("a whole number of plants per candidate, 0…{MAX_COMPARE_RUNS}"),
        "vary" => format!(
            "1…{MAX_AXES} of {{\"param\": a numeric setting (kbd, kp1, filter_hz, …), \"from\", \"to\": in its range, \"steps\": 1…{MAX_STEPS}}}"
        ),
        "monte_carlo" => format!("a whole number of runs, 1…{MAX_JOB_RUNS}"),
        "spread" => {
            "an object {\"setting\": F} of relative spreads 0 ≤ F < 1, e.g. {\"base_stiffness\": 0.2, \"mhat\": 0.3}".into()
        }
        "seed" => format!("a whole number 0…{MAX_SEED}"),
        "duration" => JOB_DURATION.allowed(),
        "trajectory" => trajectory_names().join(" | "),
        "start_q" => format!("[q1, q2], {}, or null", crate::limits::POSTURE_ALLOWED),
        "motions" => format!(
            "1…{} of \"TRAJECTORY[@Q1,Q2]\" (cubic | circle), e.g. [\"cubic@0,0\", \"cubic@1,1\", \"circle@0,0\"]",
            crate::study::motion::MAX_MOTIONS
        ),
        "aggregate" => "worst | mean".into(),
        "settings" => "an object of settings (GET /api/config lists them)".into(),
        "tune" => match field {
            "tune.objective" => "settling_time | rms_base | peak".into(),
            "tune.max_tau" | "tune.max_tip_dev" => "a finite number > 0, or null".into(),
            "tune.margin" => "0 ≤ margin < 1".into(),
            "tune.rounds" => format!("a whole number 0…{MAX_ROUNDS}"),
            _ => TUNE_KEYS.join(", "),
        },
        _ => SWEEP_REQUEST_KEYS.join(", "),
    }
}

/// Keys of the `POST /api/sweeps` body.
const SWEEP_REQUEST_KEYS: [&str; 14] = [
    "kind",
    "candidates",
    "runs",
    "vary",
    "monte_carlo",
    "spread",
    "seed",
    "duration",
    "trajectory",
    "start_q",
    "motions",
    "aggregate",
    "settings",
    "tune",
];
/// Keys of its `tune` object.
const TUNE_KEYS: [&str; 5] = ["objective", "max_tau", "max_tip_dev", "margin", "rounds"];

fn bad(field: &str, error: impl Into<String>) -> FieldError {
    FieldError::new(field, error, allowed_of(field))
}

/// A study's error as the API answers it: the field as the study names it.
fn study_error(e: StudyError) -> FieldError {
    let allowed = e.allowed.clone().unwrap_or_else(|| allowed_of(&e.field));
    FieldError::new(&e.field, e.message, allowed)
}

/// A whole number in `lo..=hi`, also when written as 64.0.
fn whole(x: f64, field: &str, lo: u64, hi: u64) -> Result<u64, FieldError> {
    if x.fract() == 0.0 && x >= lo as f64 && x <= hi as f64 {
        Ok(x as u64)
    } else {
        Err(bad(
            field,
            format!("{field} = {x} is not a whole number in range"),
        ))
    }
}

fn positive(x: Option<f64>, field: &str) -> Result<Option<f64>, FieldError> {
    match x {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            Err(bad(field, format!("{field} = {v} is not a number > 0")))
        }
        _ => Ok(x),
    }
}

/// A serde error at `path` (`vary[0].from`, `colour`, …) as a 422 naming the field.
fn shape_error(path: &str, e: &serde_json::Error) -> FieldError {
    let msg = e.to_string();
    let field = if path.is_empty() || path == "." {
        ""
    } else {
        path
    };
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        let key = rest.split('`').next().unwrap_or_default();
        let keys = if field.starts_with("tune.") {
            TUNE_KEYS.join(", ")
        } else if field.starts_with("candidates[") {
            "name, label, patch".into()
        } else if field.contains('.') {
            "param, from, to, steps".into()
        } else {
            SWEEP_REQUEST_KEYS.join(", ")
        };
        return FieldError::new(field, format!("unknown field {key:?}"), keys);
    }
    if field.is_empty() {
        return FieldError::general("the body must be a JSON object");
    }
    // `missing field` errors name the object; name the field.
    let field = match msg.strip_prefix("missing field `") {
        Some(rest) => format!("{field}.{}", rest.split('`').next().unwrap_or_default()),
        None => field.to_string(),
    };
    let msg = msg.split(" at line ").next().unwrap_or(&msg).to_string();
    FieldError::new(&field, msg, allowed_of(&field))
}

impl SweepRequest {
    /// The body as a request (its shape: known keys, the right JSON types), or a 422 naming
    /// the first field that is wrong.
    pub fn from_json(body: &Value) -> Result<Self, FieldError> {
        if !body.is_object() {
            return Err(FieldError::general("the body must be a JSON object"));
        }
        serde_path_to_error::deserialize(body).map_err(|e| {
            let path = e.path().to_string();
            shape_error(&path, e.inner())
        })
    }

    fn trajectory(&self) -> Result<TrajectoryKind, FieldError> {
        match &self.trajectory {
            None => Ok(TrajectoryKind::Cubic),
            Some(v) => serde_json::from_value(v.clone()).map_err(|_| {
                bad(
                    "trajectory",
                    format!("trajectory = {v} is not one of the options"),
                )
            }),
        }
    }

    fn start_q(&self) -> Result<Option<[f64; 2]>, FieldError> {
        let v = match &self.start_q {
            None | Some(Value::Null) => return Ok(None),
            Some(v) => v,
        };
        let arr = v
            .as_array()
            .filter(|a| a.len() == 2)
            .ok_or_else(|| bad("start_q", "expected an array of two numbers"))?;
        let num = |x: &Value| x.as_f64().ok_or_else(|| bad("start_q", "expected numbers"));
        crate::limits::check_posture([num(&arr[0])?, num(&arr[1])?])
            .map(Some)
            .map_err(|m| bad("start_q", m))
    }

    fn tune(&self) -> Result<Option<TuneOptions>, FieldError> {
        let Some(t) = &self.tune else {
            return Ok(None);
        };
        let d = TuneOptions::default();
        let objective = match &t.objective {
            None => d.objective,
            Some(o) => serde_json::from_value(o.clone()).map_err(|_| {
                bad(
                    "tune.objective",
                    format!("tune.objective = {o} is not one of the options"),
                )
            })?,
        };
        let margin = match t.margin {
            None => d.margin,
            Some(x) if (0.0..1.0).contains(&x) => x,
            Some(x) => {
                return Err(bad(
                    "tune.margin",
                    format!("tune.margin = {x} is out of range"),
                ));
            }
        };
        let rounds = match t.rounds {
            None => d.rounds,
            Some(r) => whole(r, "tune.rounds", 0, MAX_ROUNDS as u64)? as usize,
        };
        Ok(Some(TuneOptions {
            objective,
            max_tau: positive(t.max_tau, "tune.max_tau")?,
            max_tip_dev: positive(t.max_tip_dev, "tune.max_tip_dev")?,
            margin,
            rounds,
        }))
    }

    fn axes(&self, tuning: bool) -> Result<Option<Vec<Axis>>, FieldError> {
        let Some(vary) = &self.vary else {
            return Ok(None);
        };
        if !(1..=MAX_AXES).contains(&vary.len()) {
            return Err(bad(
                "vary",
                format!("expected an array of 1…{MAX_AXES} axes"),
            ));
        }
        let default_steps = tune::default_points(vary.len());
        vary.iter()
            .enumerate()
            .map(|(i, a)| {
                let f = format!("vary[{i}].steps");
                let steps = match a.steps {
                    None if tuning => default_steps,
                    None => return Err(bad(&f, "steps is required")),
                    Some(s) => whole(s, &f, 1, MAX_STEPS as u64)? as u32,
                };
                Ok(Axis {
                    param: a.param.replace('-', "_"),
                    from: a.from,
                    to: a.to,
                    steps,
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }

    fn monte_carlo(&self) -> Result<Option<MonteCarlo>, FieldError> {
        let Some(n) = self.monte_carlo else {
            for (k, given) in [
                ("spread", self.spread.is_some()),
                ("seed", self.seed.is_some()),
            ] {
                if given {
                    return Err(bad(k, format!("{k} needs monte_carlo")));
                }
            }
            return Ok(None);
        };
        let runs = whole(n, "monte_carlo", 1, MAX_JOB_RUNS as u64)? as usize;
        let spread = self
            .spread
            .as_ref()
            .ok_or_else(|| bad("spread", "monte_carlo needs spread"))?;
        Ok(Some(MonteCarlo {
            runs,
            seed: self.seed()?,
            spread: spread_of(spread)?,
        }))
    }

    fn seed(&self) -> Result<u64, FieldError> {
        match self.seed {
            None => Ok(DEFAULT_SEED),
            Some(s) => whole(s, "seed", 0, MAX_SEED),
        }
    }

    /// The kind asked for, if given.
    fn kind(&self) -> Result<Option<JobKind>, FieldError> {
        let Some(v) = &self.kind else {
            return Ok(None);
        };
        v.as_str()
            .and_then(JobKind::named)
            .map(Some)
            .ok_or_else(|| bad("kind", format!("kind = {v} is not one of the options")))
    }

    /// A compare job's candidates: the given ones (names unique, patches checked like a
    /// `PATCH /api/settings` body over `base`), else the defaults.
    fn candidates(&self, base: &Settings) -> Result<Vec<Candidate>, FieldError> {
        let Some(given) = &self.candidates else {
            return Ok(compare::default_candidates());
        };
        if !(1..=MAX_CANDIDATES).contains(&given.len()) {
            return Err(bad(
                "candidates",
                format!("expected an array of 1…{MAX_CANDIDATES} candidates"),
            ));
        }
        let mut out: Vec<Candidate> = Vec::with_capacity(given.len());
        for (i, c) in given.iter().enumerate() {
            let at = |k: &str| format!("candidates[{i}].{k}");
            let name = c.name.trim();
            if name.is_empty() || name.chars().count() > MAX_CANDIDATE_NAME {
                return Err(bad(
                    &at("name"),
                    format!("name {:?} is empty or too long", c.name),
                ));
            }
            if out.iter().any(|o| o.name == name) {
                return Err(bad(&at("name"), format!("name {name:?} is given twice")));
            }
            let label = c.label.as_deref().map_or(name, str::trim);
            if label.chars().count() > MAX_CANDIDATE_LABEL {
                return Err(bad(&at("label"), "label is too long"));
            }
            let in_patch = |e: crate::settings::SettingsError| {
                let mut f = FieldError::from(e);
                f.field = Some(match f.field.take() {
                    Some(k) => format!("{}.{k}", at("patch")),
                    None => at("patch"),
                });
                f
            };
            if !c.patch.is_object() {
                return Err(bad(&at("patch"), "the patch must be a JSON object"));
            }
            let patch = SettingsPatch::from_json(&c.patch, None).map_err(in_patch)?;
            base.patched(&patch).map_err(in_patch)?;
            out.push(Candidate {
                name: name.into(),
                label: label.into(),
                patch: c.patch.clone(),
            });
        }
        Ok(out)
    }

    /// A compare job over `base` (`kind` is `compare`).
    fn compare_job(&self, base: Experiment) -> Result<JobSpec, FieldError> {
        for (k, given) in [
            ("vary", self.vary.is_some()),
            ("monte_carlo", self.monte_carlo.is_some()),
            ("tune", self.tune.is_some()),
        ] {
            if given {
                return Err(bad(
                    k,
                    format!("{k} is not part of a compare job (its plants are runs and spread)"),
                ));
            }
        }
        let runs = match self.runs {
            None => compare::DEFAULT_RUNS,
            Some(n) => whole(n, "runs", 0, MAX_COMPARE_RUNS as u64)? as usize,
        };
        let spread = match &self.spread {
            None => CompareSpec::default().plants.spread,
            Some(s) => spread_of(s)?,
        };
        let spec = CompareSpec {
            candidates: self.candidates(&base.settings)?,
            motions: self.motions(&base)?,
            plants: MonteCarlo {
                runs,
                seed: self.seed()?,
                spread,
            },
        };
        JobSpec::compare(base, spec).map_err(study_error)
    }
}

/// A `spread` object as spreads (each 0 ≤ F < 1).
fn spread_of(spread: &BTreeMap<String, Value>) -> Result<Vec<Spread>, FieldError> {
    if spread.is_empty() {
        return Err(bad("spread", "expected a non-empty object"));
    }
    let spread = spread
        .iter()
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
        .collect::<Result<Vec<_>, FieldError>>()?;
    Ok(spread)
}

impl SweepRequest {
    /// The validated job over `current` (the live settings): every range, the study's rules
    /// and the server job's budget, or a 422 naming the field.
    pub fn job(&self, current: &Settings) -> Result<JobSpec, FieldError> {
        let settings = match &self.settings {
            None => *current,
            Some(v) => current.patched(&SettingsPatch::from_json(v, None)?)?,
        };
        let kind = self.kind()?;
        let duration = match self.duration {
            None if kind == Some(JobKind::Compare) => compare::DEFAULT_DURATION,
            None => DEFAULT_JOB_DURATION,
            Some(x) if JOB_DURATION.contains(x) => x,
            Some(x) => return Err(bad("duration", format!("duration = {x} is out of range"))),
        };
        let base = Experiment {
            trajectory: self.trajectory()?,
            duration,
            start_q: self.start_q()?,
            settings,
        };
        if kind == Some(JobKind::Compare) {
            return self.compare_job(base);
        }
        for (k, given) in [
            ("candidates", self.candidates.is_some()),
            ("runs", self.runs.is_some()),
        ] {
            if given {
                return Err(bad(k, format!("{k} needs \"kind\": \"compare\"")));
            }
        }
        let tune = self.tune()?;
        let vary = self.axes(tune.is_some())?;
        let monte_carlo = self.monte_carlo()?;
        let motions = self.motions(&base)?;
        let job = JobSpec::new(base, vary, monte_carlo, tune, motions).map_err(study_error)?;
        match kind {
            Some(k) if k != job.kind() => Err(bad(
                "kind",
                format!(
                    "kind = {:?}, but the body describes a {} job",
                    k.name(),
                    job.kind().name()
                ),
            )),
            _ => Ok(job),
        }
    }

    /// `motions` and `aggregate`: the set given, else the one motion `trajectory`/`start_q`
    /// name, else the dashboard's cycle.
    fn motions(&self, base: &Experiment) -> Result<MotionSet, FieldError> {
        use crate::study::motion::{Aggregate, Motion};
        let aggregate = match &self.aggregate {
            None => Aggregate::Worst,
            Some(v) => serde_json::from_value(v.clone())
                .map_err(|_| bad("aggregate", format!("{v} is not an aggregate")))?,
        };
        let motions = match &self.motions {
            Some(Value::Array(items)) => items
                .iter()
                .map(|x| {
                    let text = x
                        .as_str()
                        .ok_or_else(|| bad("motions", format!("{x} is not a string")))?;
                    match Motion::parse_list(text, "motions")
                        .map_err(study_error)?
                        .as_slice()
                    {
                        [m] => Ok(*m),
                        _ => Err(bad("motions", format!("{text:?}: one motion per item"))),
                    }
                })
                .collect::<Result<Vec<_>, FieldError>>()?,
            Some(other) => return Err(bad("motions", format!("{other} is not an array"))),
            None if self.trajectory.is_some() || self.start_q.is_some() => {
                vec![Motion::of(base)]
            }
            None => MotionSet::default().motions,
        };
        if self.motions.is_some() && (self.trajectory.is_some() || self.start_q.is_some()) {
            return Err(bad(
                "motions",
                "give motions, or trajectory/start_q (one motion), not both",
            ));
        }
        Ok(MotionSet { motions, aggregate })
    }
}

/// `POST /api/sweeps` body → a validated job over `current` (the live settings).
pub fn parse_sweep_request(body: &Value, current: &Settings) -> Result<JobSpec, FieldError> {
    SweepRequest::from_json(body)?.job(current)
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn bad_bodies_name_the_field() {
        let d = Settings::default();
        let axis = json!({"param": "kbd", "from": 0, "to": 100, "steps": 4});
        for (body, field) in [
            (json!({"vary": [axis], "colour": 1}), "colour"),
            (
                json!({"vary": [{"param": "kbd", "from": 0, "to": 1, "steps": 2, "x": 1}]}),
                "vary[0].x",
            ),
            (
                json!({"vary": [{"param": "kbd", "to": 1, "steps": 2}]}),
                "vary[0].from",
            ),
            (
                json!({"vary": [{"param": "kbd", "from": "a", "to": 1, "steps": 2}]}),
                "vary[0].from",
            ),
            (json!({"vary": [axis], "tune": {"speed": 1}}), "tune.speed"),
            (json!({"vary": [axis], "duration": null}), "duration"),
            (
                json!({"vary": [axis], "tune": {"rounds": 2.5}}),
                "tune.rounds",
            ),
            (
                json!({"vary": [axis], "tune": {"max_tau": -1}}),
                "tune.max_tau",
            ),
            (
                json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 4}], "tune": {"margin": 1}}),
                "tune.margin",
            ),
            (
                json!({"monte_carlo": 4.5, "spread": {"mhat": 0.1}}),
                "monte_carlo",
            ),
            (json!({"monte_carlo": 4, "spread": {}}), "spread"),
            (json!({"monte_carlo": 4, "spread": {"mhat": "x"}}), "spread"),
            (
                json!({"monte_carlo": 4, "spread": {"mhat": 0.1}, "seed": -1}),
                "seed",
            ),
            (json!({"vary": [axis, axis, axis, axis]}), "vary"),
        ] {
            let e = parse_sweep_request(&body, &d).unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{body}: {e:?}");
            assert!(
                e.allowed.as_deref().is_some_and(|a| !a.is_empty()),
                "{body}: {e:?}"
            );
        }
        let e = parse_sweep_request(&json!([1]), &d).unwrap_err();
        assert_eq!(e.field, None);
        // Whole numbers may be written as doubles.
        let spec = parse_sweep_request(
            &json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 3.0}]}),
            &d,
        )
        .unwrap();
        // 3 points, each on every motion of the default set.
        let motions = crate::study::motion::DASHBOARD_CYCLE.len();
        assert_eq!(spec.total(), 3 * motions);
    }
}
