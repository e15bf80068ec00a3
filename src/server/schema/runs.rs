//! The schemas of the run notebook's endpoints (`/api/notebook`, `/api/runs`, see
//! `server::runs`): a run, a page of runs, the patch body, the answers and the queries.

use std::borrow::Cow;

use utoipa::openapi::path::{Parameter, ParameterBuilder, ParameterIn};
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::openapi::{Ref, RefOr, Required};
use utoipa::{IntoParams, PartialSchema, ToSchema};

use super::{
    any_object, closed, deleted_schema, integer_from, nullable, number, query_param, string_of,
};
use crate::limits::Limit;
use crate::server::protocol::trajectory_names;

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
        .property("settings_changed_at_s", nullable(&[Type::Number]))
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
    deleted_schema("Run id")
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
        let max_page = crate::notebook::store::MAX_PAGE;
        vec![
            query_param(
                "trajectory",
                "Only runs of this trajectory",
                string_of(trajectory_names()),
            ),
            query_param(
                "tag",
                "Only runs with this tag",
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .min_length(Some(1))
                    .max_length(Some(crate::notebook::MAX_TAG_CHARS))
                    .pattern(Some("^[A-Za-z0-9_.:+=-]+$")),
            ),
            query_param(
                "sort",
                "Sort key: started_at (default), duration_s, or any live., twin., improvement_pct. or settings. value",
                string_of(crate::server::runs::SORT_KEYS.iter().cloned()),
            ),
            query_param("order", "asc or desc (default)", string_of(["asc", "desc"])),
            query_param(
                "limit",
                format!(
                    "Page size, 1 ≤ limit ≤ {max_page}, default {}",
                    crate::notebook::store::DEFAULT_PAGE
                ),
                number(
                    Type::Integer,
                    &Limit {
                        name: "limit",
                        min: 1.0,
                        max: max_page as f64,
                        unit: "runs",
                        step: 1.0,
                    },
                ),
            ),
            query_param(
                "offset",
                "Runs skipped (default 0)",
                number(
                    Type::Integer,
                    &Limit {
                        name: "offset",
                        min: 0.0,
                        max: crate::server::runs::MAX_OFFSET as f64,
                        unit: "runs",
                        step: 1.0,
                    },
                ),
            ),
        ]
    }
}
