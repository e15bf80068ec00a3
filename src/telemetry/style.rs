//! The Rerun timeline and the colours that the logger's series and the scene's geometry share
//! (one declaration each, below both).

/// The timeline every entity is logged on.
pub const TIMELINE: &str = "sim_time";
/// Colour of the live run.
pub const LIVE: [u8; 3] = [220, 80, 30];
/// Colour of the twin (the baseline with damping off).
pub const TWIN: [u8; 3] = [150, 150, 150];
/// Colour of joint 1.
pub const J1: [u8; 3] = [31, 119, 180];
/// Colour of joint 2.
pub const J2: [u8; 3] = [44, 160, 44];
