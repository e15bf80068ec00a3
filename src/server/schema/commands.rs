//! The schemas of the loop commands' bodies (motion, step, kick, none) and of their answers;
//! ranges from `limits`, the trajectory names from `TrajectoryKind`.

use std::borrow::Cow;

use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::openapi::{Ref, RefOr};
use utoipa::{PartialSchema, ToSchema};

use super::{closed, integer_from, number, string_of};
use crate::limits::{self, Limit};
use crate::server::protocol::trajectory_names;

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
