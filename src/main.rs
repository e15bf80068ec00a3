//! The `active-damping` binary: parse the command line, hand each command to its driver in the
//! library (`cli::serve`, `cli::simulate`, `cli::analyze`, …) and turn the result into the exit
//! code.

use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;

use active_damping::cli::{
    self, Cli, Command, MergeArgs, ServeArgs, SweepArgs, TuneArgs, experiment_or_exit,
    notebook_path, usage_error,
};
use active_damping::experiment::Experiment;
use active_damping::notebook::{Store, StudyRecord, StudySource};
use active_damping::study;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli
        .command
        .unwrap_or_else(|| Command::Serve(ServeArgs::default()))
    {
        Command::Serve(args) => cli::serve(args),
        Command::Simulate(args) => cli::simulate(args),
        Command::Sweep(args) => run_sweep(args),
        Command::Analyze(args) => cli::analyze(args),
        Command::Merge(args) => merge(args),
        Command::Tune(args) => tune(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn progress_bar(len: usize) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(len as u64)
    } else {
        indicatif::ProgressBar::hidden()
    }
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<()> {
    let base = experiment_or_exit(&args.experiment);
    let plan = args
        .plan(base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    let shard = args
        .shard()
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    // Open the notebook first: a file we cannot write fails before the study, not after it.
    let mut store = match args.db.as_ref().and_then(notebook_path) {
        Some(path) => Some(Store::open(path)?),
        None => None,
    };
    let started_at = active_damping::notebook::record::now_rfc3339();
    let bar = progress_bar(shard.map_or(plan.runs(), |s| s.indices(plan.runs()).count()));
    let mut out = BufWriter::new(std::io::stdout().lock());
    let mut rows = Vec::new();
    let summary = plan.execute_with(shard, &mut out, &|n| bar.inc(n as u64), &mut |o| {
        if store.is_some() {
            rows.push(study::output::ResultRow::of(o));
        }
    })?;
    bar.finish_and_clear();
    out.flush()?;
    if let Some(store) = store.as_mut() {
        let info = serde_json::to_value(plan.info())?;
        let record = StudyRecord {
            started_at,
            source: StudySource::Cli,
            kind: info["kind"].as_str().unwrap_or("grid").into(),
            runs: rows.len(),
            request: cli_request(&base, info),
            answer: serde_json::to_value(&summary)?,
        };
        let id = store.insert_study(&record, &serde_json::to_value(&rows)?)?;
        eprintln!("recorded as study {id} in {}", store.path().display());
    }
    Ok(())
}

/// What the notebook keeps of a CLI study's request: the command line, what the study is and
/// the base experiment.
fn cli_request(base: &Experiment, study: serde_json::Value) -> serde_json::Value {
    serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "study": study,
        "trajectory": base.trajectory,
        "duration": base.duration,
        "start_q": base.start_q,
        "settings": base.settings,
    })
}

fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let inputs = args
        .files
        .iter()
        .map(|p| {
            std::fs::read_to_string(p)
                .map(|t| (p.display().to_string(), t))
                .with_context(|| format!("reading {}", p.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let text = study::merge::merge(&inputs).map_err(|e| anyhow::anyhow!(e))?;
    std::io::stdout().lock().write_all(text.as_bytes())?;
    Ok(())
}

fn tune(args: TuneArgs) -> anyhow::Result<()> {
    let base = experiment_or_exit(&args.experiment);
    let spec = args
        .spec(&base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    let mut store = match args.db.as_ref().and_then(notebook_path) {
        Some(path) => Some(Store::open(path)?),
        None => None,
    };
    let started_at = active_damping::notebook::record::now_rfc3339();
    let result = study::tune::tune(&base, &spec, |round, best, value| {
        eprintln!("round {round}: best {best:?} objective {value:?}");
    });
    println!("{}", serde_json::to_string(&result)?);
    if let Some(store) = store.as_mut() {
        let record = StudyRecord {
            started_at,
            source: StudySource::Cli,
            kind: "tune".into(),
            runs: result.evaluations,
            request: cli_request(&base, serde_json::json!({"kind": "tune"})),
            answer: serde_json::to_value(&result)?,
        };
        let id = store.insert_study(&record, &serde_json::Value::Array(Vec::new()))?;
        eprintln!("recorded as study {id} in {}", store.path().display());
    }
    Ok(())
}
