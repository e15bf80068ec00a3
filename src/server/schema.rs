//! OpenAPI schemas of the settings and their two API views, generated from
//! `settings::FIELDS`: every field with its type, range, unit and choices, so a client
//! generated from `/api/openapi.json` knows exactly what the server accepts. Also the command
//! bodies (ranges from `limits`, the trajectory enum from `TrajectoryKind`), the history
//! query, and [`Statuses`]: the error answers the middleware can give to every operation.

use std::borrow::Cow;

use utoipa::openapi::path::{Operation, Parameter, ParameterBuilder, ParameterIn, PathItem};
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::openapi::{ContentBuilder, Ref, RefOr, Required, Response, ResponseBuilder};
use utoipa::{IntoParams, Modify, PartialSchema, ToSchema};

use crate::limits::{self, Limit};
use crate::server::error::BODY_LIMIT;
use crate::server::hub::HISTORY_SECONDS;
use crate::server::protocol::trajectory_names;
use crate::settings::{Domain, FIELDS, Field, Group, Settings};

fn number(kind: Type, l: &crate::limits::Limit) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(kind)
        .minimum(Some(l.min))
        .maximum(Some(l.max))
}

/// The schema of one field's value.
fn field_schema(f: &Field, default: &serde_json::Value) -> Schema {
    let unit = f
        .domain
        .limit()
        .map_or(String::new(), |l| format!(" [{}]", l.unit));
    let description = Some(format!(
        "{}{unit}; allowed: {}; default: {default}",
        f.help,
        f.domain.allowed()
    ));
    let default = Some(default.clone());
    match f.domain {
        Domain::Number(l) => number(Type::Number, &l)
            .description(description)
            .default(default)
            .into(),
        Domain::Integer(l) => number(Type::Integer, &l)
            .description(description)
            .default(default)
            .into(),
        Domain::OptionalNumber(l) => ObjectBuilder::new()
            .schema_type(SchemaType::from_iter([Type::Number, Type::Null]))
            .minimum(Some(l.min))
            .maximum(Some(l.max))
            .description(description)
            .default(default)
            .into(),
        Domain::Pair(l) => ArrayBuilder::new()
            .items(number(Type::Number, &l))
            .min_items(Some(2))
            .max_items(Some(2))
            .description(description)
            .default(default)
            .into(),
        Domain::Bool => ObjectBuilder::new()
            .schema_type(Type::Boolean)
            .description(description)
            .default(default)
            .into(),
        Domain::Choice(options) => ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(options.iter().copied()))
            .description(description)
            .default(default)
            .into(),
    }
}

/// An object of the fields in `group` (all for `None`); `required` lists every one of them.
fn object(group: Option<Group>, required: bool, description: &str) -> RefOr<Schema> {
    RefOr::T(object_builder(group, required, description).into())
}

fn object_builder(group: Option<Group>, required: bool, description: &str) -> ObjectBuilder {
    let defaults = Settings::default().to_json();
    let mut b = ObjectBuilder::new()
        .schema_type(Type::Object)
        .description(Some(description))
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ));
    for f in FIELDS.iter().filter(|f| group.is_none_or(|g| f.group == g)) {
        b = b.property(f.name, field_schema(f, &defaults[f.name]));
        if required {
            b = b.required(f.name);
        }
    }
    if !required {
        b = b.min_properties(Some(1));
    }
    b
}

macro_rules! view {
    ($ty:ident, $name:literal, $group:expr, $required:expr, $doc:literal) => {
        #[doc = $doc]
        pub struct $ty;

        impl PartialSchema for $ty {
            fn schema() -> RefOr<Schema> {
                object($group, $required, $doc)
            }
        }

        impl ToSchema for $ty {
            fn name() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
        }
    };
}

view!(
    GainsSchema,
    "Gains",
    Some(Group::Gains),
    true,
    "The gains view of the settings (GET/PUT /api/gains)."
);
view!(
    GainsPatchSchema,
    "GainsPatch",
    Some(Group::Gains),
    false,
    "Some gains (PATCH /api/gains)."
);
view!(
    ConfigSchema,
    "Config",
    Some(Group::Config),
    true,
    "The configuration view of the settings: controller options and plant what-ifs (GET /api/config)."
);
view!(
    ConfigPatchSchema,
    "ConfigPatch",
    Some(Group::Config),
    false,
    "Some configuration fields (PATCH /api/config)."
);

/// The answer of PUT/PATCH /api/gains: the gains as accepted and the sample number the change
/// was handed to the loop at.
pub struct GainsAcceptedSchema;

impl PartialSchema for GainsAcceptedSchema {
    fn schema() -> RefOr<Schema> {
        let seq = ObjectBuilder::new()
            .schema_type(Type::Integer)
            .minimum(Some(0))
            .description(Some("Sample number when the change was handed to the loop"));
        RefOr::T(
            object_builder(Some(Group::Gains), true, "The gains as accepted, with seq.")
                .property("seq", seq)
                .required("seq")
                .into(),
        )
    }
}

impl ToSchema for GainsAcceptedSchema {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("GainsAccepted")
    }
}

impl PartialSchema for Settings {
    fn schema() -> RefOr<Schema> {
        object(None, true, "Every setting, flat (faults, limits.defaults).")
    }
}

impl ToSchema for Settings {}

macro_rules! named_schema {
    ($ty:ident, $name:literal, $doc:literal, $body:expr) => {
        #[doc = $doc]
        pub struct $ty;

        impl PartialSchema for $ty {
            fn schema() -> RefOr<Schema> {
                RefOr::T($body.description(Some($doc)).into())
            }
        }

        impl ToSchema for $ty {
            fn name() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
        }
    };
}

/// A closed object (no other properties).
fn closed() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ))
}

/// `{"<l.name>": x}` with x in `l`, required.
fn single(kind: Type, l: &Limit) -> ObjectBuilder {
    let x = number(kind, l).description(Some(format!("allowed: {}", l.allowed())));
    closed().property(l.name, x).required(l.name)
}

named_schema!(
    MotionBodySchema,
    "MotionBody",
    "`POST /api/motion` body: the trajectory to run from the current hold.",
    closed()
        .property(
            "trajectory",
            ObjectBuilder::new()
                .schema_type(Type::String)
                .enum_values(Some(trajectory_names())),
        )
        .required("trajectory")
);
named_schema!(
    StepBodySchema,
    "StepBody",
    "`POST /api/step` body: ticks to advance while paused.",
    single(Type::Integer, &limits::STEP_TICKS)
);
named_schema!(
    KickBodySchema,
    "KickBody",
    "`POST /api/kick` body: impulse along y [N s].",
    single(Type::Number, &limits::IMPULSE)
);
named_schema!(
    NoBodySchema,
    "NoBody",
    "The optional body of a command that takes no arguments: nothing, `{}` (or `null`).",
    closed().max_properties(Some(0))
);

fn integer_from(min: i64, description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(min))
        .description(Some(description))
}

fn string_of(options: impl IntoIterator<Item = impl Into<serde_json::Value>>) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(options))
}

named_schema!(
    HealthSchema,
    "Health",
    "`GET /api/health` answer.",
    closed()
        .property("status", string_of(["ok"]))
        .property("version", ObjectBuilder::new().schema_type(Type::String))
        .property("seq", integer_from(0, "Next sample's sequence number"))
        .required("status")
        .required("version")
        .required("seq")
);
named_schema!(
    ConfigChangedSchema,
    "ConfigChanged",
    "`PATCH /api/config` answer: the configuration after the change, and whether the run was reset for it.",
    closed()
        .property("config", Ref::from_schema_name("Config"))
        .property("reset", ObjectBuilder::new().schema_type(Type::Boolean))
        .required("config")
        .required("reset")
);
named_schema!(
    MotionStartedSchema,
    "MotionStarted",
    "`POST /api/motion` answer.",
    closed()
        .property("motion", string_of(trajectory_names()))
        .property(
            "start_seq",
            integer_from(0, "Sequence number of the motion's first sample")
        )
        .required("motion")
        .required("start_seq")
);
named_schema!(
    DoneSchema,
    "Done",
    "The answer of `reset` and `kick` (`impulse_ns`: the impulse applied, kick only).",
    closed()
        .property(
            "ok",
            ObjectBuilder::new()
                .schema_type(Type::Boolean)
                .enum_values(Some([true]))
        )
        .property("impulse_ns", number(Type::Number, &limits::IMPULSE))
        .required("ok")
);
named_schema!(
    PausedSchema,
    "Paused",
    "`POST /api/pause` and `/api/resume` answer.",
    closed()
        .property("paused", ObjectBuilder::new().schema_type(Type::Boolean))
        .required("paused")
);
named_schema!(
    SteppedSchema,
    "Stepped",
    "`POST /api/step` answer: the ticks queued.",
    closed()
        .property("ticks", number(Type::Integer, &limits::STEP_TICKS))
        .required("ticks")
);

/// The query of `GET /api/history`; other parameters are answered 400.
pub struct HistoryParams;

impl IntoParams for HistoryParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        let seconds = ObjectBuilder::new()
            .schema_type(Type::Number)
            .exclusive_minimum(Some(0.0))
            .maximum(Some(HISTORY_SECONDS as f64))
            .default(Some(60.0.into()));
        let format = ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(["csv", "json"]))
            .default(Some("csv".into()));
        vec![
            ParameterBuilder::new()
                .name("seconds")
                .parameter_in(ParameterIn::Query)
                .required(Required::False)
                .description(Some(format!(
                    "How far back [s]: 0 < seconds ≤ {HISTORY_SECONDS}, default 60"
                )))
                .schema(Some(seconds))
                .build(),
            ParameterBuilder::new()
                .name("format")
                .parameter_in(ParameterIn::Query)
                .required(Required::False)
                .description(Some(
                    "csv (default) or json (the stream's columnar samples shape)",
                ))
                .schema(Some(format))
                .build(),
        ]
    }
}

// ---- The run notebook (`/api/runs`, see `server::runs`) ----

fn any_object(description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .description(Some(description))
}

fn nullable_number() -> ObjectBuilder {
    ObjectBuilder::new().schema_type(SchemaType::from_iter([Type::Number, Type::Null]))
}

fn run_object(with_trace: bool) -> ObjectBuilder {
    let string = || ObjectBuilder::new().schema_type(Type::String);
    let metrics =
        || any_object("Metrics (the same keys as `simulate`'s metrics JSON and GET /api/metrics)");
    let mut b = ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("id", integer_from(1, "Run id"))
        .property(
            "started_at",
            string().description(Some("Wall-clock start, RFC 3339 UTC")),
        )
        .property("source", string_of(["live", "simulate"]))
        .property("motion", string_of(trajectory_names()))
        .property(
            "duration_s",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some("Recorded length [s]")),
        )
        .property(
            "end",
            string_of([
                "settled",
                "next_motion",
                "reset",
                "fault",
                "time_limit",
                "shutdown",
                "finished",
            ]),
        )
        .property("settings", Ref::from_schema_name("Settings"))
        .property("settings_changed_at_s", nullable_number())
        .property(
            "start",
            any_object("The state the run started from: q, q_dot, y_b, y_b_dot"),
        )
        .property("live", metrics())
        .property("twin", metrics())
        .property(
            "improvement_pct",
            any_object("100·(twin − live)/twin: settling_time, rms_base, peak [%]"),
        )
        .property(
            "fault",
            ObjectBuilder::new()
                .schema_type(SchemaType::from_iter([Type::Object, Type::Null]))
                .description(Some(
                    "t_s [s since the motion start] and reason, if the run diverged",
                )),
        )
        .property("note", string())
        .property("tags", ArrayBuilder::new().items(string()));
    for k in [
        "id",
        "started_at",
        "source",
        "motion",
        "duration_s",
        "end",
        "settings",
        "start",
        "live",
        "twin",
        "improvement_pct",
        "fault",
        "note",
        "tags",
    ] {
        b = b.required(k);
    }
    if with_trace {
        b = b
            .property(
                "trace",
                any_object("The 50 Hz trace as columns: rate_hz and t [s], y_b, y_b_twin [m], q1, q2, q1_d, q2_d [rad], tau1, tau2 [N m], tip_x, tip_y [m]"),
            );
    }
    b
}

named_schema!(
    NotebookInfoSchema,
    "NotebookInfo",
    "`GET /api/notebook` answer: whether runs are recorded (`--db`), and the notebook's state (path, recorded, dropped, failed, last_error; null when off).",
    closed()
        .property("enabled", ObjectBuilder::new().schema_type(Type::Boolean))
        .property(
            "status",
            ObjectBuilder::new().schema_type(SchemaType::from_iter([Type::Object, Type::Null]))
        )
        .required("enabled")
        .required("status")
);
named_schema!(
    RunSchema,
    "Run",
    "One recorded run; `trace` only in GET /api/runs/{id} (PATCH answers without it).",
    run_object(true)
);
named_schema!(
    RunListSchema,
    "RunList",
    "`GET /api/runs` answer: one page of runs, how many match, and the notebook's state.",
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("runs", ArrayBuilder::new().items(run_object(false)))
        .property("total", integer_from(0, "Runs matching the filters"))
        .property("limit", integer_from(1, "Page size"))
        .property("offset", integer_from(0, "Runs skipped"))
        .property("sort", ObjectBuilder::new().schema_type(Type::String))
        .property("order", string_of(["asc", "desc"]))
        .property(
            "notebook",
            any_object("path, recorded, dropped, failed, last_error")
        )
        .required("runs")
        .required("total")
        .required("notebook")
);
named_schema!(
    RunPatchSchema,
    "RunPatch",
    "`PATCH /api/runs/{id}` body: a new note and/or new tags.",
    closed()
        .property(
            "note",
            ObjectBuilder::new()
                .schema_type(Type::String)
                .max_length(Some(crate::notebook::MAX_NOTE_CHARS))
                .pattern(Some("^[^\\u0000-\\u0008\\u000b-\\u001f\\u007f-\\u009f]*$"))
        )
        .property(
            "tags",
            ArrayBuilder::new()
                .max_items(Some(crate::notebook::MAX_TAGS))
                .items(
                    ObjectBuilder::new()
                        .schema_type(Type::String)
                        .min_length(Some(1))
                        .max_length(Some(crate::notebook::MAX_TAG_CHARS))
                        .pattern(Some("^[A-Za-z0-9_.:+=-]+$"))
                )
        )
        .min_properties(Some(1))
);
named_schema!(
    RunAppliedSchema,
    "RunApplied",
    "`POST /api/runs/{id}/apply` answer: every setting as the loop now has it.",
    closed()
        .property("id", integer_from(1, "Run id"))
        .property("settings", Ref::from_schema_name("Settings"))
        .property("reset", ObjectBuilder::new().schema_type(Type::Boolean))
        .required("id")
        .required("settings")
        .required("reset")
);
named_schema!(
    RunDeletedSchema,
    "RunDeleted",
    "`DELETE /api/runs/{id}` answer.",
    closed()
        .property("id", integer_from(1, "Run id"))
        .property(
            "deleted",
            ObjectBuilder::new()
                .schema_type(Type::Boolean)
                .enum_values(Some([true]))
        )
        .required("id")
        .required("deleted")
);

/// The `{id}` of `/api/runs/{id}…`.
pub struct RunIdParam;

impl IntoParams for RunIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![
            ParameterBuilder::new()
                .name("id")
                .parameter_in(ParameterIn::Path)
                .required(Required::True)
                .description(Some(
                    "Run id (GET /api/runs); an unknown one is answered 404",
                ))
                .schema(Some(integer_from(1, "Run id")))
                .build(),
        ]
    }
}

/// The query of `GET /api/runs`; other parameters are answered 400.
pub struct RunListParams;

impl IntoParams for RunListParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        let q = |name: &str, description: String, schema: ObjectBuilder| {
            ParameterBuilder::new()
                .name(name)
                .parameter_in(ParameterIn::Query)
                .required(Required::False)
                .description(Some(description))
                .schema(Some(schema))
                .build()
        };
        let max_page = crate::notebook::store::MAX_PAGE;
        vec![
            q("trajectory", "Only runs of this trajectory".into(), string_of(trajectory_names())),
            q(
                "tag",
                "Only runs with this tag".into(),
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .min_length(Some(1))
                    .max_length(Some(crate::notebook::MAX_TAG_CHARS))
                    .pattern(Some("^[A-Za-z0-9_.:+=-]+$")),
            ),
            q(
                "sort",
                "Sort key: started_at (default), duration_s, or any live., twin., improvement_pct. or settings. value".into(),
                string_of(crate::server::runs::SORT_KEYS.iter().cloned()),
            ),
            q("order", "asc or desc (default)".into(), string_of(["asc", "desc"])),
            q(
                "limit",
                format!("Page size, 1 ≤ limit ≤ {max_page}, default {}", crate::notebook::store::DEFAULT_PAGE),
                number(Type::Integer, &Limit { name: "limit", min: 1.0, max: max_page as f64, unit: "runs", step: 1.0 }),
            ),
            q(
                "offset",
                "Runs skipped (default 0)".into(),
                number(Type::Integer, &Limit { name: "offset", min: 0.0, max: crate::server::runs::MAX_OFFSET as f64, unit: "runs", step: 1.0 }),
            ),
        ]
    }
}

/// An error answer with the [`FieldError`](crate::server::protocol::FieldError) body.
pub fn error_response(description: &str) -> Response {
    ResponseBuilder::new()
        .description(description)
        .content(
            "application/json",
            ContentBuilder::new()
                .schema(Some(Ref::from_schema_name("FieldError")))
                .build(),
        )
        .build()
}

/// Adds the answers the middleware gives to every operation: 413 (body over the limit), 408
/// (timeout), 421 (foreign Host), 403 (cross-origin) and 401 (token, when one is set). Handler-specific statuses are in each `#[utoipa::path]`.
pub struct Statuses;

impl Modify for Statuses {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{
            Http, HttpAuthScheme, SecurityRequirement, SecurityScheme,
        };
        doc.components
            .get_or_insert_with(Default::default)
            .add_security_scheme(
                "bearer",
                SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
            );
        for (path, item) in doc.paths.paths.iter_mut() {
            let stream = path == "/api/stream";
            if stream && let Some(op) = item.get.as_mut() {
                websocket_upgrade(op);
            }
            for (op, mutating) in operations(item) {
                let mut add = |code: &str, description: String| {
                    op.responses
                        .responses
                        .entry(code.to_string())
                        .or_insert_with(|| RefOr::T(error_response(&description)));
                };
                add(
                    "413",
                    format!("The request body exceeds {BODY_LIMIT} bytes."),
                );
                if !stream {
                    add("408", "The request timed out.".into());
                }
                add(
                    "421",
                    "The Host header names a host this server does not answer for (an IP address, localhost and --allow-host names are answered).".into(),
                );
                add(
                    "403",
                    "Cross-origin request (its Origin is not the server's own).".into(),
                );
                let _ = mutating;
                // Only when the server was started with a token (non-loopback bind);
                // `require_token` drops the "none" alternative in that server's document.
                op.security = Some(vec![
                    SecurityRequirement::default(),
                    SecurityRequirement::new("bearer", Vec::<String>::new()),
                ]);
                add(
                    "401",
                    "A bearer token is required (the server was started with one) and was missing or wrong.".into(),
                );
            }
        }
    }
}

/// The document of a server started with a token: the bearer is required, not optional, on
/// every mutating operation.
pub fn require_token(doc: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::security::SecurityRequirement;
    for item in doc.paths.paths.values_mut() {
        for (op, _) in operations(item) {
            if let Some(security) = op.security.as_mut() {
                security.retain(|r| *r != SecurityRequirement::default());
            }
        }
    }
}

/// `GET /api/stream` is a WebSocket upgrade (RFC 6455): the handshake headers are required,
/// and a plain GET is answered 400 with a plain-text reason.
fn websocket_upgrade(op: &mut Operation) {
    let header = |name: &str, schema: ObjectBuilder, description: &str| {
        ParameterBuilder::new()
            .name(name)
            .parameter_in(ParameterIn::Header)
            .required(Required::True)
            .description(Some(description))
            .schema(Some(schema.schema_type(Type::String)))
            .build()
    };
    let one = |v: &str| ObjectBuilder::new().enum_values(Some([v.to_string()]));
    op.parameters.get_or_insert_with(Vec::new).extend([
        header("Connection", one("Upgrade"), "Must include `Upgrade`."),
        header("Upgrade", one("websocket"), "The protocol to switch to."),
        header("Sec-WebSocket-Version", one("13"), "RFC 6455 version."),
        header(
            "Sec-WebSocket-Key",
            ObjectBuilder::new(),
            "Base64 of 16 random bytes (RFC 6455; not checked beyond being present).",
        ),
    ]);
    op.responses
        .responses
        .entry("400".into())
        .or_insert_with(|| {
            RefOr::T(
                ResponseBuilder::new()
                    .description(
                        "Not a WebSocket upgrade request (a plain GET); the body says why.",
                    )
                    .content(
                        "text/plain",
                        ContentBuilder::new()
                            .schema(Some(ObjectBuilder::new().schema_type(Type::String)))
                            .build(),
                    )
                    .build(),
            )
        });
}

/// The operations of `item`, each with whether its method is mutating.
fn operations(item: &mut PathItem) -> impl Iterator<Item = (&mut Operation, bool)> {
    [
        (&mut item.get, false),
        (&mut item.head, false),
        (&mut item.options, false),
        (&mut item.put, true),
        (&mut item.post, true),
        (&mut item.delete, true),
        (&mut item.patch, true),
        (&mut item.trace, true),
    ]
    .into_iter()
    .filter_map(|(op, mutating)| op.as_mut().map(|op| (op, mutating)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_carry_every_field_with_its_range() {
        let v = serde_json::to_value(Settings::schema()).unwrap();
        let props = v["properties"].as_object().unwrap();
        assert_eq!(props.len(), FIELDS.len());
        assert_eq!(v["required"].as_array().unwrap().len(), FIELDS.len());
        assert_eq!(props["kbd"]["maximum"], 1000.0);
        assert_eq!(props["kp"]["minItems"], 2);
        assert_eq!(props["kp"]["items"]["maximum"], 500.0);
        assert_eq!(props["tde"]["enum"], serde_json::json!(["filtered", "raw"]));
        assert_eq!(props["filter_order"]["type"], "integer");
        assert_eq!(v["additionalProperties"], false);
        let g = serde_json::to_value(GainsPatchSchema::schema()).unwrap();
        assert_eq!(g["properties"].as_object().unwrap().len(), 4);
        assert!(
            g.get("required")
                .is_none_or(|r| r.as_array().unwrap().is_empty())
        );
    }
}

fn nullable(kinds: &[Type]) -> ObjectBuilder {
    ObjectBuilder::new().schema_type(SchemaType::from_iter(
        kinds.iter().cloned().chain([Type::Null]),
    ))
}

fn pair(description: &str) -> ArrayBuilder {
    ArrayBuilder::new()
        .items(ObjectBuilder::new().schema_type(Type::Number))
        .min_items(Some(2))
        .max_items(Some(2))
        .description(Some(description))
}

/// One mode of the linear loop (open: new diagnostic keys may be added).
fn mode_schema() -> ObjectBuilder {
    let num = |d: &str| nullable(&[Type::Number]).description(Some(d));
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property(
            "z",
            pair("Eigenvalue z of the one-tick transition (re, im)"),
        )
        .property("magnitude", ObjectBuilder::new().schema_type(Type::Number))
        .property(
            "s",
            ArrayBuilder::new()
                .items(ObjectBuilder::new().schema_type(Type::Number))
                .min_items(Some(2))
                .max_items(Some(2))
                .schema_type(SchemaType::from_iter([Type::Array, Type::Null])),
        )
        .property("freq_rad_s", num("Natural frequency |s| [rad/s]"))
        .property("damped_freq_rad_s", num("Damped frequency |Im s| [rad/s]"))
        .property("zeta", num("Damping ratio ζ = −Re s / |s|"))
        .property(
            "kind",
            string_of([
                "base",
                "joint1",
                "joint2",
                "tde_filter",
                "base_filter",
                "torque_memory",
            ]),
        )
        .property(
            "base_participation",
            ObjectBuilder::new().schema_type(Type::Number),
        )
        .required("z")
        .required("magnitude")
        .required("kind")
}

named_schema!(
    AnalysisSchema,
    "Analysis",
    "The linear stability analysis of the sampled loop at a hold posture (Coulomb friction omitted, encoders unquantised; see `assumptions`).",
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("posture", pair("Hold posture q [rad]"))
        .property(
            "spectral_radius",
            nullable(&[Type::Number]).description(Some("max |z|; null if the eigenvalues failed"))
        )
        .property("stable", ObjectBuilder::new().schema_type(Type::Boolean))
        .property(
            "base_mode",
            RefOr::T(Schema::from(
                mode_schema().schema_type(SchemaType::from_iter([Type::Object, Type::Null]))
            ))
        )
        .property(
            "kbd_limit",
            nullable(&[Type::Number]).description(Some(
                "Smallest Kbd [1/s] at which the loop is unstable here; null: stable over the range"
            ))
        )
        .property("kbd_margin", nullable(&[Type::Number]))
        .property("kbd_limit_along", nullable(&[Type::Object]))
        .property(
            "motion_ends",
            nullable(&[Type::Object]).description(Some(
                "The next cubic's and circle's end posture and the Kbd limit there"
            ))
        )
        .property("modes", ArrayBuilder::new().items(mode_schema()))
        .property(
            "locus",
            ArrayBuilder::new()
                .items(ObjectBuilder::new().schema_type(Type::Object))
                .schema_type(SchemaType::from_iter([Type::Array, Type::Null]))
        )
        .property(
            "assumptions",
            ObjectBuilder::new().schema_type(Type::String)
        )
        .property("settings", Ref::from_schema_name("Settings"))
        .required("posture")
        .required("spectral_radius")
        .required("stable")
        .required("kbd_limit")
        .required("modes")
        .required("settings")
);

named_schema!(
    AnalysisRequestSchema,
    "AnalysisRequest",
    "`POST /api/analysis` body: a what-if, applied to nothing. Every key optional.",
    closed()
        .property(
            "settings",
            object_builder(None, false, "A settings patch on the current settings.")
                .min_properties(None)
        )
        .property(
            "posture",
            ArrayBuilder::new()
                .items(
                    ObjectBuilder::new()
                        .schema_type(Type::Number)
                        .minimum(Some(crate::analysis::POSTURE_RANGE.0))
                        .maximum(Some(crate::analysis::POSTURE_RANGE.1))
                )
                .min_items(Some(2))
                .max_items(Some(2))
                .description(Some("Hold posture q [rad] (default: the current hold)"))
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
                                .maximum(Some(crate::analysis::MAX_LOCUS_POINTS as f64))
                        )
                        .required("from")
                        .required("to")
                        .required("n")
                )
                .item(ObjectBuilder::new().schema_type(Type::Null))
        )
        .property(
            "along_paths",
            ObjectBuilder::new().schema_type(Type::Boolean)
        )
);

// ---- Sweep jobs and recorded studies (`/api/sweeps`, `/api/studies`) ----

mod sweeps;
pub use sweeps::*;
