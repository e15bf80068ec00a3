//! Run-notebook figures: writes N headless 30 s cubic runs (1501 trace rows each, the size of a
//! ~30 s live run) into a fresh notebook in a temp dir, one transaction each as the server's
//! notebook thread does, and prints the write time per run, the file size per run and the time
//! to list and to load one run.
//!
//! `cargo run --release --no-default-features --example notebook -- [N]` (default N = 100)

use std::time::Instant;

use active_damping::experiment::Experiment;
use active_damping::notebook::headless::HeadlessRecorder;
use active_damping::notebook::{ListQuery, Store};

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args().nth(1).map_or(Ok(100), |s| s.parse())?;
    let exp = Experiment::default();
    let mut rec = HeadlessRecorder::new(&exp);
    let report = exp.run(|s| rec.push(s));
    let (record, trace) = rec.finish(&report);
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("notebook.sqlite");
    let mut store = Store::open(&path)?;
    let mut times = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = Instant::now();
        store.insert(&record, &trace)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    store
        .connection()
        .execute_batch("PRAGMA wal_checkpoint(TRUNCATE);")?;
    let bytes = std::fs::metadata(&path)?.len();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / n as f64;
    let t0 = Instant::now();
    let page = store.list(&ListQuery::default())?;
    let list_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = Instant::now();
    let one = store.get(page.runs[0].id, true)?.expect("a run");
    let get_ms = t0.elapsed().as_secs_f64() * 1e3;
    println!(
        "{n} runs of {} trace rows: write per run mean {mean:.2} ms, median {:.2} ms, max {:.2} ms (synchronous=NORMAL, WAL)",
        trace.rows.len(),
        times[n / 2],
        times[n - 1]
    );
    println!(
        "file {:.1} kB after checkpoint = {:.1} kB per run (trace {} kB raw f64)",
        bytes as f64 / 1e3,
        bytes as f64 / 1e3 / n as f64,
        trace.to_blob().len() / 1000
    );
    println!(
        "list of {} (no traces) {list_ms:.1} ms; one run with its trace {get_ms:.2} ms ({} rows)",
        page.runs.len(),
        one.trace.map_or(0, |t| t.rows.len())
    );
    Ok(())
}
