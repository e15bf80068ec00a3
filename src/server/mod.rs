//! The live server (placeholder until the server lands).

pub mod telemetry;

/// Runs the live server.
pub fn main(_args: crate::cli::ServeArgs) -> anyhow::Result<()> {
    anyhow::bail!("the live server is not built yet")
}
