//! active-damping: Lew & Moon (2001) active damping of a compliant-base 2R arm. Layers point
//! one way: `sim` (plant) and `control` (controller) are pure and know nothing of each other
//! (both call `fmath`, the one implementation of the transcendental functions);
//! `closed_loop` joins them; `settings` is the one user-settable configuration; `metrics`,
//! `experiment`, `lockstep` and `study` run it headless (one run, lane batches, studies);
//! `live` is what the live loop reports; `telemetry` logs to Rerun; `server` owns the threads,
//! channels and I/O; `cli` parses the command line.

pub mod analysis;
pub mod cli;
pub mod closed_loop;
pub mod control;
pub mod experiment;
pub mod fmath;
pub mod limits;
pub mod live;
pub mod lockstep;
pub mod metrics;
pub mod notebook;
pub mod server;
pub mod settings;
pub mod sim;
pub mod study;
pub mod telemetry;
