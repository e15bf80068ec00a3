//! The schemas of the linear stability analysis (`GET`/`POST /api/analysis`): the answer, one
//! mode, and the what-if request body.

use std::borrow::Cow;

use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, Type};
use utoipa::{PartialSchema, ToSchema};

use super::{closed, number, object_builder, string_of};
use crate::limits;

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
