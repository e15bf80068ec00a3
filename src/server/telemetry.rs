//! Telemetry sinks (placeholder).

use crate::closed_loop::Sample;
use crate::experiment::Experiment;

/// Writes a headless run to an .rrd file.
pub struct RrdWriter;

impl RrdWriter {
    /// Creates the file.
    pub fn create(_path: &std::path::Path) -> anyhow::Result<Self> {
        anyhow::bail!("--rrd is not built yet")
    }
    /// Adds one row.
    pub fn push(&mut self, _s: &Sample) {}
    /// Finishes the file.
    pub fn finish(self, _e: &Experiment) -> anyhow::Result<()> {
        Ok(())
    }
}
