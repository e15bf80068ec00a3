//! The schemas of the linear stability analysis (`GET`/`POST /api/analysis`): the answer, one
//! mode, and the what-if request body.

use std::borrow::Cow;

use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::openapi::{Ref, RefOr};
use utoipa::{PartialSchema, ToSchema};

use super::{closed, nullable, number, object_builder, pair, string_of};
use crate::limits;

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
                        .minimum(Some(limits::JOINT_ANGLE.min))
                        .maximum(Some(limits::JOINT_ANGLE.max))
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
