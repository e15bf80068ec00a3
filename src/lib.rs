//! active-damping: Lew & Moon (2001) active damping of a compliant-base 2R arm — the plant
//! (`sim`), the controller (`control`), the closed loop joining them, headless experiments,
//! and the live server (`server`).

pub mod cli;
pub mod closed_loop;
pub mod control;
pub mod experiment;
pub mod limits;
pub mod metrics;
pub mod server;
pub mod sim;
pub mod sweep;
