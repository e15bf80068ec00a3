//! The OpenAPI document's schemas, one file per area of the API, and the builders they share.
//! The schemas of the settings come from `settings::FIELDS` (every field with its type, range,
//! unit and choices), the command bodies from `limits` and `TrajectoryKind`, so a client
//! generated from `/api/openapi.json` knows exactly what the server accepts. Nothing here
//! handles a request.

use utoipa::openapi::Required;
use utoipa::openapi::path::{Parameter, ParameterBuilder, ParameterIn};
use utoipa::openapi::schema::{ObjectBuilder, SchemaType, Type};

/// A `$ty` schema named `$name`, described by `$doc`, built by `$body`.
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

mod runs;

pub use crate::server::http::body::NoBody as NoBodySchema;
pub use crate::server::http::openapi::Statuses;
pub use runs::{
    NotebookInfoSchema, RunAppliedSchema, RunDeletedSchema, RunIdParam, RunListParams,
    RunListSchema, RunPatchSchema, RunSchema,
};

/// A number (`kind`: number or integer) in `l`'s range.
fn number(kind: Type, l: &crate::limits::Limit) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(kind)
        .minimum(Some(l.min))
        .maximum(Some(l.max))
}

/// A closed object (no other properties).
fn closed() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ))
}

/// An integer from `min` up.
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

/// An optional query parameter `name` of `schema`.
fn query_param(name: &str, description: impl Into<String>, schema: ObjectBuilder) -> Parameter {
    ParameterBuilder::new()
        .name(name)
        .parameter_in(ParameterIn::Query)
        .required(Required::False)
        .description(Some(description))
        .schema(Some(schema))
        .build()
}

/// `{"id": N, "deleted": true}`, the answer of a DELETE.
fn deleted_schema(id: &str) -> ObjectBuilder {
    closed()
        .property("id", integer_from(1, id))
        .property(
            "deleted",
            ObjectBuilder::new()
                .schema_type(Type::Boolean)
                .enum_values(Some([true])),
        )
        .required("id")
        .required("deleted")
}

/// An open object (any keys).
fn any_object(description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .description(Some(description))
}

/// `kinds` or null.
fn nullable(kinds: &[Type]) -> ObjectBuilder {
    ObjectBuilder::new().schema_type(SchemaType::from_iter(
        kinds.iter().cloned().chain([Type::Null]),
    ))
}
