//! The OpenAPI document's schemas, one file per area of the API, and the builders they share.
//! The schemas of the settings come from `settings::FIELDS` (every field with its type, range,
//! unit and choices), the command bodies from `limits` and `TrajectoryKind`, so a client
//! generated from `/api/openapi.json` knows exactly what the server accepts. Nothing here
//! handles a request.

use utoipa::openapi::schema::{ObjectBuilder, Type};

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

mod analysis;
mod settings;

pub use crate::server::http::openapi::Statuses;
pub use crate::server::live::wire::NoBody as NoBodySchema;
pub use analysis::AnalysisRequestSchema;
pub(crate) use settings::object_builder;
pub use settings::{
    ConfigPatchSchema, ConfigSchema, GainsAcceptedSchema, GainsPatchSchema, GainsSchema,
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

fn string_of(options: impl IntoIterator<Item = impl Into<serde_json::Value>>) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(options))
}
