//! `active-damping analyze`: the linear stability analysis of the flags' settings, printed as
//! one JSON line (the work is `analysis::analyze`), with `--edges` the simulated Kbd edges of
//! the dashboard's motions too (`study::edge`).

use super::AnalyzeArgs;
use super::shared::settings_or_exit;
use crate::analysis;
use crate::experiment::Experiment;
use crate::study::{edge, motion::MotionSet};

/// Runs `analyze`: prints the report as the last stdout line.
pub fn analyze(args: AnalyzeArgs) -> anyhow::Result<()> {
    let settings = settings_or_exit(&args.settings);
    let analysis = analysis::analyze(&settings, &args.request());
    let report = analysis::Report { analysis, settings };
    if !args.edges {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let base = Experiment {
        settings,
        ..Default::default()
    };
    let mut out = serde_json::to_value(&report)?;
    out["edges"] = serde_json::to_value(edge::edges(&base, &MotionSet::default(), &|| false))?;
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}
