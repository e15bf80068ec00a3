//! The schemas of the live loop's read-only endpoints: the health answer and the history query.

use std::borrow::Cow;

use utoipa::openapi::RefOr;
use utoipa::openapi::path::{Parameter, ParameterIn};
use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::{IntoParams, PartialSchema, ToSchema};

use super::{closed, integer_from, query_param, string_of};
use crate::server::hub::HISTORY_SECONDS;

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
            query_param(
                "seconds",
                format!("How far back [s]: 0 < seconds ≤ {HISTORY_SECONDS}, default 60"),
                seconds,
            ),
            query_param(
                "format",
                "csv (default) or json (the stream's columnar samples shape)",
                format,
            ),
        ]
    }
}
