//! The live-control area's wire: the command bodies (`motion`, `step`, `kick`) and answers,
//! `GET /api/health`, `GET /api/state` and `GET /api/metrics`.

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;
use utoipa::openapi::schema::{Object, ObjectBuilder, Type};

use crate::control::TrajectoryKind;
use crate::limits::{self, Limit};
use crate::live::{Fault, LiveSample, MetricsReport};
use crate::server::http::body::object;
use crate::server::http::error::FieldError;
use crate::server::http::settings_schema::ConfigSchema;

/// A number schema (`kind`: number or integer) in `l`'s range, described with it.
pub(crate) fn in_range(kind: Type, l: &Limit) -> Object {
    ObjectBuilder::new()
        .schema_type(kind)
        .minimum(Some(l.min))
        .maximum(Some(l.max))
        .description(Some(format!("allowed: {}", l.allowed())))
        .build()
}

fn step_ticks() -> Object {
    in_range(Type::Integer, &limits::STEP_TICKS)
}

fn impulse() -> Object {
    in_range(Type::Number, &limits::IMPULSE)
}

/// `POST /api/motion` body: the trajectory to run from the current hold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionBody {
    /// Which motion.
    pub trajectory: TrajectoryKind,
}

/// `POST /api/step` body: ticks to advance while paused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StepBody {
    /// Ticks to advance.
    #[schema(schema_with = step_ticks)]
    pub ticks: u32,
}

/// `POST /api/kick` body: impulse along y [N s].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct KickBody {
    /// The impulse [N s].
    #[schema(schema_with = impulse)]
    pub impulse_ns: f64,
}

/// `PATCH /api/config` answer: the configuration after the change, and whether the run was
/// reset for it.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ConfigChanged {
    /// The configuration view after the change.
    #[schema(value_type = ConfigSchema)]
    pub config: Value,
    /// Whether the run was reset for it (filter or plant change).
    pub reset: bool,
}

/// What `GET /api/health` says of the loop thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
pub enum HealthStatus {
    /// Running (200).
    #[serde(rename = "ok")]
    Ok,
    /// The loop thread has stopped (503).
    #[serde(rename = "loop thread stopped")]
    LoopThreadStopped,
}

/// `GET /api/health` answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Health {
    /// `ok`, or `loop thread stopped` (with status 503).
    pub status: HealthStatus,
    /// Server version.
    pub version: &'static str,
    /// Next sample's sequence number.
    pub seq: u64,
}

/// `POST /api/motion` answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionStarted {
    /// Which.
    pub motion: TrajectoryKind,
    /// Sequence number of the motion's first sample.
    pub start_seq: u64,
}

/// The answer of `reset` and `kick` (`impulse_ns`: the impulse applied, kick only).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Done {
    /// Always true.
    #[schema(schema_with = always_true)]
    pub ok: bool,
    /// The impulse applied [N s] (`kick` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = impulse)]
    pub impulse_ns: Option<f64>,
}

/// `POST /api/pause` and `/api/resume` answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Paused {
    /// Paused now.
    pub paused: bool,
}

/// `POST /api/step` answer: the ticks queued.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Stepped {
    /// Ticks queued.
    #[schema(schema_with = step_ticks)]
    pub ticks: u32,
}

/// `GET /api/state` body: the newest sample (absent before the first; pairs as arrays, the
/// twin's y_b, no jitter), the fault, paused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct State {
    /// The newest sample's seq, `null` before the first.
    pub seq: Option<u64>,
    /// Same as `seq` (kept for clients of the first API); absent before the first sample.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick: Option<u64>,
    /// The newest sample (its `seq` is above).
    #[serde(flatten)]
    pub latest: Option<LiveSample>,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
}

impl State {
    /// The state body.
    pub fn new(latest: Option<LiveSample>, fault: Option<Fault>, paused: bool) -> Self {
        Self {
            seq: latest.map(|s| s.seq),
            tick: latest.map(|s| s.seq),
            latest,
            fault,
            paused,
        }
    }
}

/// The schema of [`State`]: the sample's own fields (derived from [`LiveSample`]), none
/// required since they are absent before the first sample, and the state's.
impl utoipa::PartialSchema for State {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{Schema, SchemaType};
        use utoipa::openapi::{Ref, RefOr};
        let RefOr::T(Schema::Object(mut o)) = LiveSample::schema() else {
            unreachable!("LiveSample derives an object schema")
        };
        o.required.clear();
        o.description = Some(
            "`GET /api/state` answer: the newest sample's fields (absent before the first), its \
             seq, the latched fault and whether the loop is paused."
                .into(),
        );
        let seq = |d: &str| {
            ObjectBuilder::new()
                .schema_type(SchemaType::from_iter([Type::Integer, Type::Null]))
                .minimum(Some(0))
                .description(Some(d))
        };
        o.properties.insert(
            "seq".into(),
            seq("The newest sample's seq, `null` before the first.").into(),
        );
        o.properties.insert(
            "tick".into(),
            seq("Same as `seq` (kept for clients of the first API); absent before the first sample.")
                .into(),
        );
        o.properties.insert(
            "fault".into(),
            utoipa::openapi::schema::OneOfBuilder::new()
                .item(ObjectBuilder::new().schema_type(Type::Null))
                .item(Ref::from_schema_name("Fault"))
                .description(Some("The latched fault, if any."))
                .into(),
        );
        o.properties.insert(
            "paused".into(),
            ObjectBuilder::new().schema_type(Type::Boolean).into(),
        );
        o.required = vec!["seq".into(), "fault".into(), "paused".into()];
        RefOr::T(Schema::Object(o))
    }
}

impl ToSchema for State {}

/// `GET /api/metrics` body: the running report, `null` before the loop's first one.
pub type MetricsBody = Option<MetricsReport>;

fn always_true() -> Object {
    ObjectBuilder::new()
        .schema_type(Type::Boolean)
        .enum_values(Some([true]))
        .build()
}

/// Every trajectory kind, in the order the API lists them.
pub const TRAJECTORIES: [TrajectoryKind; 2] = [TrajectoryKind::Cubic, TrajectoryKind::Circle];

/// The API names of [`TRAJECTORIES`] (their serde names), e.g. for the OpenAPI enum.
pub fn trajectory_names() -> Vec<String> {
    // A new variant fails to compile here until it is added to TRAJECTORIES.
    let _exhaustive = |k: TrajectoryKind| match k {
        TrajectoryKind::Cubic | TrajectoryKind::Circle => (),
    };
    TRAJECTORIES
        .iter()
        .map(|k| match serde_json::to_value(k) {
            Ok(Value::String(s)) => s,
            other => unreachable!("TrajectoryKind serialises to a string, got {other:?}"),
        })
        .collect()
}

/// `POST /api/motion` body.
pub fn parse_motion(body: &Value) -> Result<TrajectoryKind, FieldError> {
    let obj = object(body)?;
    let allowed = trajectory_names().join(" | ");
    if let Some(k) = obj.keys().find(|k| *k != "trajectory") {
        return Err(FieldError::new(
            k,
            format!("unknown field {k:?}"),
            "trajectory",
        ));
    }
    let v = obj
        .get("trajectory")
        .ok_or_else(|| FieldError::new("trajectory", "trajectory is required", &allowed))?;
    serde_json::from_value(v.clone()).map_err(|_| {
        FieldError::new(
            "trajectory",
            format!("trajectory = {v} is not one of the options"),
            allowed,
        )
    })
}

/// A one-number body `{"<field>": x}` checked against `l`.
pub fn parse_single(body: &Value, l: Limit) -> Result<f64, FieldError> {
    let obj = object(body)?;
    if let Some(k) = obj.keys().find(|k| *k != l.name) {
        return Err(FieldError::new(k, format!("unknown field {k:?}"), l.name));
    }
    let v = obj
        .get(l.name)
        .ok_or_else(|| FieldError::new(l.name, format!("{} is required", l.name), l.allowed()))?;
    match v.as_f64() {
        Some(x) if l.contains(x) => Ok(x),
        Some(x) => Err(FieldError::new(
            l.name,
            format!("{} = {x} is out of range", l.name),
            l.allowed(),
        )),
        None => Err(FieldError::new(
            l.name,
            format!("{} must be a number", l.name),
            l.allowed(),
        )),
    }
}

#[cfg(test)]
mod tests {
    //! Golden JSON of the live-control answers (the state, limits and metrics goldens, which
    //! share fixtures with the stream's, are in `protocol::golden`).
    use serde_json::json;

    use super::*;

    fn to(v: impl Serialize) -> Value {
        serde_json::to_value(v).unwrap()
    }

    #[test]
    fn health_golden() {
        let h = |status| Health {
            status,
            version: "0.1.0",
            seq: 7,
        };
        assert_eq!(
            to(h(HealthStatus::Ok)),
            json!({"status": "ok", "version": "0.1.0", "seq": 7})
        );
        assert_eq!(
            to(h(HealthStatus::LoopThreadStopped)),
            json!({"status": "loop thread stopped", "version": "0.1.0", "seq": 7})
        );
    }

    #[test]
    fn command_answers_golden() {
        assert_eq!(
            to(MotionStarted {
                motion: TrajectoryKind::Circle,
                start_seq: 42
            }),
            json!({"motion": "circle", "start_seq": 42})
        );
        assert_eq!(
            to(Done {
                ok: true,
                impulse_ns: None
            }),
            json!({"ok": true})
        );
        assert_eq!(
            to(Done {
                ok: true,
                impulse_ns: Some(0.2)
            }),
            json!({"ok": true, "impulse_ns": 0.2})
        );
        assert_eq!(to(Paused { paused: true }), json!({"paused": true}));
        assert_eq!(to(Stepped { ticks: 5 }), json!({"ticks": 5}));
        assert_eq!(
            to(ConfigChanged {
                config: json!({"filter_order": 2}),
                reset: true
            }),
            json!({"config": {"filter_order": 2}, "reset": true})
        );
    }

    #[test]
    fn command_bodies_golden() {
        assert_eq!(
            to(MotionBody {
                trajectory: TrajectoryKind::Cubic
            }),
            json!({"trajectory": "cubic"})
        );
        assert_eq!(to(StepBody { ticks: 3 }), json!({"ticks": 3}));
        assert_eq!(
            to(KickBody { impulse_ns: -1.5 }),
            json!({"impulse_ns": -1.5})
        );
    }
}
