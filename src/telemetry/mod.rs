//! Rerun telemetry, used by both the live server (`serve --rerun …`) and headless runs
//! (`simulate --rrd`): where it goes (`mode`), the live sink thread (`sink`), the logger both
//! share (`logger`), the arm geometry (`scene`), the timeline and colours those two share
//! (`style`) and `.rrd` files (`rrd`). Nothing here runs on the loop thread; without the
//! `rerun` feature only the plain options remain.

mod mode;

#[cfg(feature = "rerun")]
mod logger;
#[cfg(feature = "rerun")]
mod rrd;
#[cfg(feature = "rerun")]
mod scene;
#[cfg(feature = "rerun")]
mod sink;
#[cfg(feature = "rerun")]
mod style;

pub(crate) use mode::{DEFAULT_LIVE_RATE_HZ, DEFAULT_MEMORY_KB};
pub use mode::{RerunInfo, RerunMode, RerunOptions};
#[cfg(feature = "rerun")]
pub(crate) use rrd::RrdWriter;
#[cfg(feature = "rerun")]
pub(crate) use sink::{Sink, start};

#[cfg(not(feature = "rerun"))]
pub(crate) use disabled::{RrdWriter, Sink, start};

#[cfg(not(feature = "rerun"))]
mod disabled {
    //! Stand-ins when the binary is built without Rerun: every use fails with a clear error.
    use super::{RerunInfo, RerunMode, RerunOptions};
    use crate::live::Batch;

    /// Never constructed without the `rerun` feature.
    pub struct Sink {
        /// Batches in.
        pub batches: std::sync::mpsc::SyncSender<Batch>,
        /// What `GET /api/rerun` shows.
        pub info: RerunInfo,
    }

    impl Sink {
        /// Nothing to stop.
        pub fn finish(self) -> anyhow::Result<()> {
            Ok(())
        }
    }

    /// `None` when off, else an error.
    pub fn start(opts: &RerunOptions) -> anyhow::Result<Option<Sink>> {
        if opts.mode == RerunMode::Off {
            return Ok(None);
        }
        anyhow::bail!("this binary was built without the `rerun` feature; use --rerun off")
    }

    /// Fails: built without Rerun.
    pub struct RrdWriter;

    impl RrdWriter {
        /// Fails: built without Rerun.
        pub fn create(
            _path: &std::path::Path,
            _e: &crate::experiment::Experiment,
        ) -> anyhow::Result<Self> {
            anyhow::bail!("this binary was built without the `rerun` feature")
        }
        /// Unreachable.
        pub fn push(&mut self, _s: &crate::closed_loop::Sample) {}
        /// Unreachable.
        pub fn finish(self) -> anyhow::Result<()> {
            Ok(())
        }
    }
}
