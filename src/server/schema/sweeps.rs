//! OpenAPI schemas of the sweep jobs (`/api/sweeps`) and the recorded studies
//! (`/api/studies`): the request body with every range the parser enforces per field, and
//! the answers (their nested summary, tuner result and metrics as open objects).

use utoipa::openapi::Required;
use utoipa::openapi::path::{Parameter, ParameterBuilder, ParameterIn};
use utoipa::openapi::schema::{AdditionalProperties, ArrayBuilder, ObjectBuilder, Type};
use utoipa::{IntoParams, PartialSchema, ToSchema};

use super::{
    any_object, closed, deleted_schema, integer_from, nullable, number, object_builder, pair,
    query_param, string_of,
};
use crate::server::protocol::{
    JOB_DURATION, MAX_AXES, MAX_JOB_RUNS, MAX_ROUNDS, MAX_SEED, trajectory_names,
};
use crate::study::grid::MAX_STEPS;
use std::borrow::Cow;
use utoipa::openapi::{RefOr, Schema};

fn bounded_integer(min: f64, max: f64, description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(min))
        .maximum(Some(max))
        .description(Some(description))
}

fn fraction(description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Number)
        .minimum(Some(0.0))
        .exclusive_maximum(Some(1.0))
        .description(Some(description))
}

fn positive_or_null(description: &str) -> ObjectBuilder {
    nullable(&[Type::Number])
        .exclusive_minimum(Some(0.0))
        .description(Some(description))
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

fn axis() -> ObjectBuilder {
    closed()
        .property(
            "param",
            string_of(crate::settings::numeric_names()).description(Some(
                "A numeric setting, or one joint of a pair (kp1, mhat2, …)",
            )),
        )
        .property(
            "from",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some("First value, in the setting's range and unit")),
        )
        .property(
            "to",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some("Last value, in the setting's range and unit")),
        )
        .property(
            "steps",
            bounded_integer(
                1.0,
                MAX_STEPS as f64,
                "Values on the axis (required for a grid; a tune's coarse-grid points, default 33 for one axis, 9 each for more)",
            ),
        )
        .required("param")
        .required("from")
        .required("to")
}

named_schema!(
    SweepRequestSchema,
    "SweepRequest",
    "`POST /api/sweeps` body: a grid (`vary`), a Monte Carlo (`monte_carlo` + `spread`) or, with `tune`, the auto-tuner over the `vary` ranges (`monte_carlo` + `spread` then give its robust plants), over the current settings with the `settings` patch. A job of more than 10000 runs, or more than 500000 simulated seconds (runs × duration), is answered 422.",
    closed()
        .property(
            "vary",
            ArrayBuilder::new()
                .items(axis())
                .min_items(Some(1))
                .max_items(Some(MAX_AXES))
                .description(Some("Grid axes (the last changes fastest), or the tuner's ranges")),
        )
        .property(
            "monte_carlo",
            bounded_integer(1.0, MAX_JOB_RUNS as f64, "Monte Carlo samples (needs spread)"),
        )
        .property(
            "spread",
            ObjectBuilder::new()
                .schema_type(Type::Object)
                .min_properties(Some(1))
                .property_names(Some(string_of(spreadable())))
                .additional_properties(Some(AdditionalProperties::RefOr(RefOr::T(Schema::from(
                    fraction("Relative half-width F: uniform in nominal × [1 − F, 1 + F]"),
                )))))
                .description(Some("{setting: F}, e.g. {\"base_stiffness\": 0.2, \"mhat\": 0.3}")),
        )
        .property(
            "seed",
            bounded_integer(0.0, MAX_SEED as f64, "Seed of the Monte Carlo samples (default 0)"),
        )
        .property("duration", number(Type::Number, &JOB_DURATION).description(Some("Run length [s], default 20")))
        .property("trajectory", string_of(trajectory_names()).description(Some("Default cubic")))
        .property(
            "start_q",
            RefOr::T(Schema::from(
                pair("Rest posture [rad] the motion starts from, each within ±π; null: the trajectory's start")
                    .items(
                        ObjectBuilder::new()
                            .schema_type(Type::Number)
                            .minimum(Some(crate::limits::JOINT_ANGLE.min))
                            .maximum(Some(crate::limits::JOINT_ANGLE.max)),
                    )
                    .schema_type(utoipa::openapi::schema::SchemaType::from_iter([Type::Array, Type::Null])),
            )),
        )
        .property(
            "settings",
            object_builder(None, false, "A settings patch on the current settings (the base of every run).")
                .min_properties(None),
        )
        .property(
            "tune",
            closed()
                .property("objective", string_of(["settling_time", "rms_base", "peak"]))
                .property("max_tau", positive_or_null("Largest allowed max |τ| [N m]"))
                .property("max_tip_dev", positive_or_null("Largest allowed max tip deviation from the circle [m]"))
                .property("margin", fraction("Keep Kbd ≤ (1 − margin) × the stability limit (default 0.2)"))
                .property("rounds", bounded_integer(0.0, MAX_ROUNDS as f64, "Refinement rounds (default 4)"))
                .description(Some("Makes the job a tune")),
        )
);

fn progress() -> ObjectBuilder {
    closed()
        .property("done", integer_from(0, "Runs finished"))
        .property(
            "total",
            integer_from(0, "Runs in the job (the tuner: at most)"),
        )
        .required("done")
        .required("total")
}

fn kind() -> ObjectBuilder {
    string_of(["grid", "monte_carlo", "tune"])
}

fn status() -> ObjectBuilder {
    string_of(["queued", "running", "done", "cancelled", "failed"])
}

named_schema!(
    SweepCreatedSchema,
    "SweepCreated",
    "`POST /api/sweeps` answer (202): the job's id, kind, status and run count.",
    closed()
        .property("id", integer_from(1, "Job id"))
        .property("kind", kind())
        .property("status", status())
        .property("total", integer_from(0, "Runs (the tuner: at most)"))
        .required("id")
        .required("kind")
        .required("status")
        .required("total")
);
named_schema!(
    SweepJobSchema,
    "SweepJob",
    "One sweep job: status, progress, the normalised request, the linear Kbd limit, the results from `results_from` on, and the summary or tuner result once done.",
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("id", integer_from(1, "Job id"))
        .property("kind", kind())
        .property("status", status())
        .property("progress", progress())
        .property("created_at", ObjectBuilder::new().schema_type(Type::String))
        .property("elapsed_s", nullable(&[Type::Number]))
        .property("request", any_object("The request with every default filled in and the full base settings"))
        .property("kbd_limit", nullable(&[Type::Object]).description(Some("{kbd, source, posture}: the linear analysis at the motion's end posture")))
        .property("results_from", integer_from(0, "Index of the first result below in the job's result list"))
        .property(
            "results",
            ArrayBuilder::new().items(any_object("One run: index, vary {setting: value}, stability, and its metrics (as simulate prints them)")),
        )
        .property("summary", nullable(&[Type::Object]).description(Some("The study's summary line (as sweep prints it)")))
        .property("tune", nullable(&[Type::Object]).description(Some("The tuner's result (as tune prints it)")))
        .property("error", nullable(&[Type::String]))
        .property("notebook_id", nullable(&[Type::Integer]))
        .required("id")
        .required("kind")
        .required("status")
        .required("progress")
        .required("request")
        .required("results_from")
        .required("results")
);
named_schema!(
    SweepListSchema,
    "SweepList",
    "`GET /api/sweeps` answer: the jobs the server holds, newest first.",
    closed()
        .property(
            "jobs",
            ArrayBuilder::new().items(
                closed()
                    .property("id", integer_from(1, "Job id"))
                    .property("kind", kind())
                    .property("status", status())
                    .property("progress", progress())
                    .property("created_at", ObjectBuilder::new().schema_type(Type::String))
                    .required("id")
                    .required("kind")
                    .required("status")
                    .required("progress")
                    .required("created_at"),
            ),
        )
        .property(
            "max_queued",
            integer_from(0, "Jobs that may wait behind the running one")
        )
        .property("threads", integer_from(1, "Threads of the job pool"))
        .required("jobs")
        .required("max_queued")
        .required("threads")
);

fn study(with_results: bool) -> ObjectBuilder {
    let b = ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("id", integer_from(1, "Study id"))
        .property("started_at", ObjectBuilder::new().schema_type(Type::String))
        .property("source", string_of(["server", "cli"]))
        .property("kind", kind())
        .property("runs", integer_from(0, "Runs it made"))
        .property("request", any_object("What was asked"))
        .property(
            "answer",
            any_object("The summary line, or the tuner's result"),
        )
        .required("id")
        .required("started_at")
        .required("source")
        .required("kind")
        .required("runs");
    if with_results {
        b.property(
            "results",
            ArrayBuilder::new().items(any_object("One run in brief")),
        )
        .required("results")
    } else {
        b
    }
}

named_schema!(
    StudyListSchema,
    "StudyList",
    "`GET /api/studies` answer: recorded studies, newest first, without their runs.",
    closed()
        .property("studies", ArrayBuilder::new().items(study(false)))
        .property("total", integer_from(0, "Studies in the notebook"))
        .required("studies")
        .required("total")
);
named_schema!(
    StudySchema,
    "Study",
    "`GET /api/studies/{id}` answer: a recorded study with its runs in brief.",
    study(true)
);
named_schema!(
    StudyDeletedSchema,
    "StudyDeleted",
    "`DELETE /api/studies/{id}` answer.",
    deleted_schema("Study id")
);

fn path_id(description: &str) -> Vec<Parameter> {
    vec![
        ParameterBuilder::new()
            .name("id")
            .parameter_in(ParameterIn::Path)
            .required(Required::True)
            .description(Some(description))
            .schema(Some(integer_from(1, "Id")))
            .build(),
    ]
}

/// The `{id}` of `/api/sweeps/{id}`.
pub struct JobIdParam;

impl IntoParams for JobIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        path_id("Job id (GET /api/sweeps); an unknown one is answered 404")
    }
}

/// `?since=N` of `GET /api/sweeps/{id}`.
pub struct SinceParam;

impl IntoParams for SinceParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![query_param(
            "since",
            "Results you already have: the answer lists the results from this index on (default 0)",
            integer_from(0, "Results already read"),
        )]
    }
}

/// The `{id}` of `/api/studies/{id}`.
pub struct StudyIdParam;

impl IntoParams for StudyIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        path_id("Study id (GET /api/studies); an unknown one is answered 404")
    }
}

/// The query of `GET /api/studies`.
pub struct StudyListParams;

impl IntoParams for StudyListParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        let max_page = crate::notebook::store::MAX_PAGE as f64;
        vec![
            query_param(
                "limit",
                "Page size (default 100)",
                bounded_integer(1.0, max_page, "Page size"),
            ),
            query_param(
                "offset",
                "Studies skipped (default 0)",
                bounded_integer(
                    0.0,
                    crate::notebook::store::MAX_OFFSET as f64,
                    "Studies skipped",
                ),
            ),
        ]
    }
}
