//! The schemas of the settings and their API views (gains, config, their patches), generated
//! from `settings::FIELDS`: every field with its type, range, unit, choices and default.

use std::borrow::Cow;

use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::{PartialSchema, ToSchema};

use crate::settings::{Domain, FIELDS, Field, Group, Settings};

/// A number (`kind`: number or integer) in `l`'s range.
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

pub(crate) fn object_builder(
    group: Option<Group>,
    required: bool,
    description: &str,
) -> ObjectBuilder {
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
