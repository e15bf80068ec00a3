//! Request side of the wire: the 4xx error body (`FieldError`) and the parsing of the small
//! command bodies (`motion`, `step`, `kick`); settings bodies are parsed by `settings`.

use serde::Serialize;
use serde_json::{Map, Value};
use utoipa::ToSchema;

use crate::control::TrajectoryKind;
use crate::limits::Limit;
use crate::settings::SettingsError;

/// A rejected request: 4xx with a JSON body naming the field and its allowed range.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FieldError {
    /// What is wrong.
    pub error: String,
    /// The offending field, if the error concerns one.
    pub field: Option<String>,
    /// The allowed values.
    pub allowed: Option<String>,
}

impl FieldError {
    /// An error about `field` with its allowed values.
    pub fn new(field: &str, error: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: Some(field.to_string()),
            allowed: Some(allowed.into()),
        }
    }

    /// An error that concerns no single field.
    pub fn general(error: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: None,
            allowed: None,
        }
    }
}

impl From<SettingsError> for FieldError {
    fn from(e: SettingsError) -> Self {
        Self {
            error: e.message,
            field: (!e.field.is_empty()).then_some(e.field),
            allowed: (!e.allowed.is_empty()).then_some(e.allowed),
        }
    }
}

/// The body as a JSON object.
pub fn object(body: &Value) -> Result<&Map<String, Value>, FieldError> {
    body.as_object()
        .ok_or_else(|| FieldError::general("the body must be a JSON object"))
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
