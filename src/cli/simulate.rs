//! `active-damping simulate`: one headless run (`Experiment::run`) with its optional CSV,
//! `.rrd` and notebook outputs; the report JSON is the last stdout line.

use std::io::{BufWriter, Write};

use anyhow::Context;

use super::SimulateArgs;
use super::shared::{experiment_or_exit, notebook_path};
use crate::experiment::{CSV_HEADER, csv_row};
use crate::notebook::Store;
use crate::notebook::headless::HeadlessRecorder;
use crate::telemetry::RrdWriter;

/// Runs `simulate`: the experiment of the flags, its outputs, then the report on stdout.
pub fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let exp = experiment_or_exit(&args.experiment);
    let mut csv = match &args.csv {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut w = BufWriter::new(f);
            writeln!(w, "{CSV_HEADER}")?;
            Some(w)
        }
        None => None,
    };
    let mut rrd = match &args.rrd {
        Some(path) => Some(RrdWriter::create(path, &exp)?),
        None => None,
    };
    // Open the notebook first: a file we cannot write fails before the run, not after it.
    let mut notebook = match args.db.as_ref().and_then(notebook_path) {
        Some(path) => Some((Store::open(path)?, HeadlessRecorder::new(&exp))),
        None => None,
    };
    let mut line = String::with_capacity(256);
    let mut io_error = None;
    let report = exp.run(|s| {
        if let Some((_, rec)) = notebook.as_mut() {
            rec.push(s);
        }
        if let Some(w) = csv.as_mut() {
            line.clear();
            csv_row(s, &mut line);
            if let Err(e) = writeln!(w, "{line}") {
                io_error.get_or_insert(e);
            }
        }
        if let Some(r) = rrd.as_mut() {
            r.push(s);
        }
    });
    if let Some(e) = io_error {
        return Err(e).context("writing the CSV");
    }
    if let Some(mut w) = csv {
        w.flush().context("writing the CSV")?;
    }
    if let Some(r) = rrd {
        r.finish()?;
    }
    if let Some((mut store, rec)) = notebook {
        let (record, trace) = rec.finish(&report);
        let id = store.insert(&record, &trace)?;
        eprintln!("recorded as run {id} in {}", store.path().display());
    }
    if let Some(t) = report.metrics.diverged_at_s {
        eprintln!("run diverged at t = {t:.3} s; metrics below cover the run up to then");
    }
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
