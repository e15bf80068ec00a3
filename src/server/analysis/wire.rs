//! The stability analysis on the wire: `GET/POST /api/analysis` answer an
//! [`crate::analysis::Report`] (the analysis flattened, plus the settings it is for); the
//! stream pushes the same as `{"type": "analysis", …}`; the what-if request body is parsed here.

use serde::Serialize;
use serde_json::Value;

use crate::analysis::{self, Locus, LocusGrid, MAX_LOCUS_POINTS, Request};
use crate::limits::{self, KBD};
use crate::server::http::body::object;
use crate::server::http::error::FieldError;
use crate::settings::{Settings, SettingsPatch};

/// The answer of `/api/analysis` and the stream's `analysis` message body.
pub type AnalysisBody = analysis::Report;

/// Keys of the `POST /api/analysis` body.
pub const ANALYSIS_REQUEST_KEYS: [&str; 4] = ["settings", "posture", "locus", "along_paths"];

/// `POST /api/analysis` body: `{"settings": {patch}, "posture": [q1, q2], "locus": "auto" |
/// {"from", "to", "n"} | null, "along_paths": bool}`, every key optional. `current` and
/// `hold` are what is applied now; the patch applies to a copy of `current`.
pub fn parse_analysis_request(
    body: &Value,
    current: &Settings,
    hold: [f64; 2],
) -> Result<(Settings, Request), FieldError> {
    let empty = serde_json::Map::new();
    let obj = if body.is_null() {
        &empty
    } else {
        object(body)?
    };
    if let Some(k) = obj
        .keys()
        .find(|k| !ANALYSIS_REQUEST_KEYS.contains(&k.as_str()))
    {
        return Err(FieldError::new(
            k,
            format!("unknown field {k:?}"),
            ANALYSIS_REQUEST_KEYS.join(", "),
        ));
    }
    let settings = match obj.get("settings") {
        None => *current,
        Some(v) => current.patched(&SettingsPatch::from_json(v, None)?)?,
    };
    let posture = match obj.get("posture") {
        None => hold,
        Some(v) => {
            let bad = |msg: String| FieldError::new("posture", msg, limits::POSTURE_ALLOWED);
            let arr = v
                .as_array()
                .filter(|a| a.len() == 2)
                .ok_or_else(|| bad("expected an array of two numbers".into()))?;
            let num = |x: &Value| x.as_f64().ok_or_else(|| bad("expected numbers".into()));
            limits::check_posture([num(&arr[0])?, num(&arr[1])?]).map_err(bad)?
        }
    };
    let locus_allowed = format!(
        "\"auto\", null, or {{\"from\", \"to\" in [{}, {}] 1/s, \"n\" in 1…{MAX_LOCUS_POINTS}}}",
        KBD.min, KBD.max
    );
    let locus = match obj.get("locus") {
        None | Some(Value::Null) => None,
        Some(Value::String(s)) if s == "auto" => Some(Locus::Auto),
        Some(Value::Object(m)) => {
            let bad = |msg: &str| FieldError::new("locus", msg, &locus_allowed);
            if m.keys().any(|k| !["from", "to", "n"].contains(&k.as_str())) {
                return Err(bad("unknown key in locus"));
            }
            let kbd = |k: &str| {
                m.get(k)
                    .and_then(Value::as_f64)
                    .filter(|x| (KBD.min..=KBD.max).contains(x))
                    .ok_or_else(|| bad(&format!("locus.{k} must be a number in the Kbd range")))
            };
            // A whole number, also when written as 264.0.
            let n = m
                .get("n")
                .and_then(Value::as_f64)
                .filter(|n| n.fract() == 0.0 && (1.0..=MAX_LOCUS_POINTS as f64).contains(n))
                .ok_or_else(|| bad("locus.n must be a whole number in range"))?;
            Some(Locus::Grid(LocusGrid {
                from: kbd("from")?,
                to: kbd("to")?,
                n: n as usize,
            }))
        }
        Some(_) => return Err(FieldError::new("locus", "not a locus", locus_allowed)),
    };
    let along_paths = match obj.get("along_paths") {
        None => true,
        Some(Value::Bool(b)) => *b,
        Some(_) => {
            return Err(FieldError::new(
                "along_paths",
                "expected a boolean",
                "true | false",
            ));
        }
    };
    Ok((
        settings,
        Request {
            posture,
            locus,
            along_paths,
        },
    ))
}

/// The schema of the `POST /api/analysis` body (built, not derived: the body is read key by
/// key above so each error keeps its wording; the settings patch comes from the settings table).
pub(crate) struct AnalysisRequestSchema;

impl utoipa::PartialSchema for AnalysisRequestSchema {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{AdditionalProperties, ArrayBuilder, ObjectBuilder, Type};
        let closed = || {
            ObjectBuilder::new()
                .schema_type(Type::Object)
                .additional_properties(Some(AdditionalProperties::FreeForm(false)))
        };
        let number = |kind: Type, l: &crate::limits::Limit| {
            ObjectBuilder::new()
                .schema_type(kind)
                .minimum(Some(l.min))
                .maximum(Some(l.max))
        };
        let string_of = |options: [&str; 1]| {
            ObjectBuilder::new()
                .schema_type(Type::String)
                .enum_values(Some(options))
        };
        let object_builder = crate::server::http::settings_schema::object_builder;
        let b = closed()
            .property(
                "settings",
                object_builder(None, false, "A settings patch on the current settings.")
                    .min_properties(None),
            )
            .property(
                "posture",
                ArrayBuilder::new()
                    .items(
                        ObjectBuilder::new()
                            .schema_type(Type::Number)
                            .minimum(Some(limits::JOINT_ANGLE.min))
                            .maximum(Some(limits::JOINT_ANGLE.max)),
                    )
                    .min_items(Some(2))
                    .max_items(Some(2))
                    .description(Some("Hold posture q [rad] (default: the current hold)")),
            )
            .property(
                "locus",
                utoipa::openapi::schema::OneOfBuilder::new()
                    .item(string_of(["auto"]))
                    .item(
                        closed()
                            .property("from", number(Type::Number, &limits::KBD))
                            .property("to", number(Type::Number, &limits::KBD))
                            .property(
                                "n",
                                ObjectBuilder::new()
                                    .schema_type(Type::Integer)
                                    .minimum(Some(1))
                                    .maximum(Some(crate::analysis::MAX_LOCUS_POINTS as f64)),
                            )
                            .required("from")
                            .required("to")
                            .required("n"),
                    )
                    .item(ObjectBuilder::new().schema_type(Type::Null)),
            )
            .property(
                "along_paths",
                ObjectBuilder::new().schema_type(Type::Boolean),
            );
        utoipa::openapi::RefOr::T(
            b.description(Some(
                "`POST /api/analysis` body: a what-if, applied to nothing. Every key optional.",
            ))
            .into(),
        )
    }
}

impl utoipa::ToSchema for AnalysisRequestSchema {
    fn name() -> std::borrow::Cow<'static, str> {
        std::borrow::Cow::Borrowed("AnalysisRequest")
    }
}

/// The `edges` stream message: the simulated and linear edges of the dashboard's motions for
/// the settings in force (Kbd aside), or `computing` while a scan runs; also the body of
/// `GET /api/edges`.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct EdgesMsg {
    /// A scan for the current settings is running; `edges` is then the previous settings'
    /// (or `null`).
    pub computing: bool,
    /// Each motion's linear limit at its end posture and simulated limit, and the lowest.
    pub edges: Option<crate::study::edge::Edges>,
}
