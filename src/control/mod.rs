//! The controller side: sensors (§5), Butterworth filters (§6.1), the Lew & Moon control law
//! (§6.2–6.4), the reference trajectories (§7) and input shapers on them. Pure: no threads, clocks or I/O. The
//! sensors' `read` takes `dt`; the controller is built for one sample period (its filters are
//! designed for it in `Controller::new`) and its `step` runs one sample of that period.

mod controller;
mod filter;
pub mod lqg;
pub mod schedule;
mod sensors;
mod shaper;
mod trajectory;

pub use controller::{
    ConfigError, Controller, ControllerConfig, ControllerModel, DampingSign, Gains, H12_EPSILON,
    H12Arg, Law, LawInput, Output, Tde,
};
pub use filter::{Butterworth, Iir, MAX_ORDER};
pub use lqg::{LqgDesign, LqgTable, LqgWeights};
pub use schedule::KbdSchedule;
pub use sensors::{BASE_QUANTUM, JOINT_QUANTUM, Measurement, Sensors};
pub use shaper::{EI_TOLERANCE, MAX_IMPULSES, Shaper, ShaperKind};
pub use trajectory::{
    CIRCLE_CENTRE, CIRCLE_DURATION, CIRCLE_RADIUS, CUBIC_DURATION, Reference, Trajectory,
    TrajectoryKind, circle_tip, forward_kinematics, inverse_kinematics,
};
