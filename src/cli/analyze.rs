//! `active-damping analyze`: the linear stability analysis of the flags' settings, printed as
//! one JSON line (the work is `analysis::analyze`).

use super::AnalyzeArgs;
use super::shared::settings_or_exit;
use crate::analysis;

/// Runs `analyze`: prints the report as the last stdout line.
pub fn analyze(args: AnalyzeArgs) -> anyhow::Result<()> {
    let settings = settings_or_exit(&args.settings);
    let analysis = analysis::analyze(&settings, &args.request());
    let report = analysis::Report { analysis, settings };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
