//! The `sweep`, `tune`, `compare` and `merge` commands once their flags are checked: run the
//! study with a progress bar on a terminal, print its JSON lines, and record it in the run
//! notebook when asked (`--db`). Flag parsing is in `study_args` and `compare_args`; the
//! studies themselves in `crate::study`.

use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::experiment::Experiment;
use crate::notebook::{Store, StudyRecord, StudySource};
use crate::study::compare::{self, CompareSpec};
use crate::study::job::JobKind;
use crate::study::output::ResultRow;
use crate::study::plan::Plan;
use crate::study::shard::Shard;
use crate::study::tune::TuneSpec;

/// A bar on stderr when it is a terminal, else a hidden one.
fn progress_bar(len: usize) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(len as u64)
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// The notebook at `db`, opened before the study: a file we cannot write fails before the
/// study, not after it.
fn open(db: Option<&Path>) -> anyhow::Result<Option<Store>> {
    db.map(Store::open).transpose().map_err(Into::into)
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

/// Records a finished CLI study in the notebook and says so on stderr: its `kind`, the `runs`
/// it made, its `request` (see [`cli_request`]), its `answer` (the line it printed last) and
/// the rows of its runs (`results`, none for the tuner and the comparison).
fn record(
    store: &mut Store,
    started_at: String,
    kind: &str,
    runs: usize,
    request: serde_json::Value,
    answer: &impl serde::Serialize,
    results: &[ResultRow],
) -> anyhow::Result<()> {
    let record = StudyRecord {
        started_at,
        source: StudySource::Cli,
        kind: kind.into(),
        runs,
        request,
        answer: serde_json::to_value(answer)?,
    };
    let id = store.insert_study(&record, &serde_json::to_value(results)?)?;
    eprintln!("recorded as study {id} in {}", store.path().display());
    Ok(())
}

/// `sweep`: runs `plan` (the runs of `shard`, or all), prints a line per run and the summary
/// line to stdout, and records the study in the notebook at `db`.
pub fn sweep(plan: &Plan, shard: Option<Shard>, db: Option<&Path>) -> anyhow::Result<()> {
    let mut store = open(db)?;
    let started_at = crate::notebook::record::now_rfc3339();
    let bar = progress_bar(shard.map_or(plan.runs(), |s| s.indices(plan.runs()).count()));
    let mut out = BufWriter::new(std::io::stdout().lock());
    let mut rows = Vec::new();
    let summary = plan.execute_with(shard, &mut out, &|n| bar.inc(n as u64), &mut |o| {
        if store.is_some() {
            rows.push(ResultRow::of(o));
        }
    })?;
    bar.finish_and_clear();
    out.flush()?;
    if let Some(store) = store.as_mut() {
        let info = serde_json::to_value(plan.info())?;
        let kind = info["kind"]
            .as_str()
            .unwrap_or(JobKind::Grid.name())
            .to_owned();
        let request = cli_request(&plan.base, info);
        record(
            store,
            started_at,
            &kind,
            rows.len(),
            request,
            &summary,
            &rows,
        )?;
    }
    Ok(())
}

/// `tune`: runs the tuner from `base`, reports each round on stderr, prints its answer to
/// stdout and records it in the notebook at `db`.
pub fn tune(base: &Experiment, spec: &TuneSpec, db: Option<&Path>) -> anyhow::Result<()> {
    let mut store = open(db)?;
    let started_at = crate::notebook::record::now_rfc3339();
    let result = crate::study::tune::tune(base, spec, |round, best, value, runs| {
        eprintln!("round {round}: best {best:?} objective {value:?} ({runs} runs so far)");
    });
    println!("{}", serde_json::to_string(&result)?);
    if let Some(store) = store.as_mut() {
        let kind = JobKind::Tune.name();
        let request = cli_request(base, serde_json::json!({ "kind": kind }));
        record(
            store,
            started_at,
            kind,
            result.evaluations,
            request,
            &result,
            &[],
        )?;
    }
    Ok(())
}

/// `compare`: runs it, prints the table, then the answer as one JSON line (the last line), and
/// records it in the notebook at `db`.
pub fn compare(base: &Experiment, spec: &CompareSpec, db: Option<&Path>) -> anyhow::Result<()> {
    let mut store = open(db)?;
    let started_at = crate::notebook::record::now_rfc3339();
    let r = compare::compare(base, spec).map_err(|e| anyhow::anyhow!("{e}"))?;
    print!("{}", compare::table(&r));
    for row in r.rows.iter().filter(|r| r.unavailable.is_none()) {
        println!("# {} ({}):", row.candidate.name, row.candidate.label);
        for c in row.commands.iter().chain(&row.sweep_command) {
            println!("#   {c}");
        }
    }
    println!("{}", serde_json::to_string(&r)?);
    if let Some(store) = store.as_mut() {
        let kind = JobKind::Compare.name();
        let request = cli_request(base, serde_json::json!({ "kind": kind }));
        record(store, started_at, kind, r.evaluations, request, &r, &[])?;
    }
    Ok(())
}

/// `merge`: the shard outputs in `files` joined into the unsharded output, on stdout.
pub fn merge(files: &[PathBuf]) -> anyhow::Result<()> {
    let inputs = files
        .iter()
        .map(|p| {
            std::fs::read_to_string(p)
                .map(|t| (p.display().to_string(), t))
                .with_context(|| format!("reading {}", p.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let text = crate::study::merge::merge(&inputs).map_err(|e| anyhow::anyhow!(e))?;
    std::io::stdout().lock().write_all(text.as_bytes())?;
    Ok(())
}
