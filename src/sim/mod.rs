//! The plant: a base mass-spring-damper along y carrying a planar 2R arm (spec §1–4).
//! Pure: no threads, clocks, I/O or allocation per step; every step takes `dt`.

mod batch;
mod dynamics;
mod params;

/// The plant's sin/cos/tanh live in the neutral [`crate::fmath`], shared with `control`.
pub use crate::fmath;
pub use batch::{LANES, LaneLoop, PlantBatch, SUBSTEPS, StateBatch};
pub use dynamics::{Plant, PlantState};
pub use params::{ParamError, PlantParams};
