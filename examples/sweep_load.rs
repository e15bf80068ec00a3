//! The 500 Hz loop's lateness with and without a sweep job running, side by side in one run:
//! two fresh in-process servers (Rerun off, no notebook), each watched for SECONDS; the second
//! runs a long grid job (`POST /api/sweeps`) the whole time. Prints both `/api/loop` figures
//! and the job's throughput, and — when `cyclictest` (Debian `rt-tests`) is on PATH — the
//! machine's own wake-up floor measured beside each phase (`cyclictest -p 10 -i 2000 -m`, the
//! loop's priority and period).
//!
//! `cargo run --release --no-default-features --example sweep_load -- [SECONDS] [--threads N]`
//! (`--threads`: the job pool's size, default every core but one).

use std::time::{Duration, Instant};

use active_damping::server::{self, ServerOptions};
use axum::body::Body;
use axum::http::Request;
use serde_json::{Value, json};
use tower::ServiceExt;

async fn call(app: &axum::Router, method: &str, path: &str, body: Option<Value>) -> Value {
    let mut req = Request::builder().method(method).uri(path);
    if body.is_some() {
        req = req.header("content-type", "application/json");
    }
    let req = req
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .expect("a request");
    let res = app.clone().oneshot(req).await.expect("the router answers");
    let bytes = axum::body::to_bytes(res.into_body(), 1 << 26)
        .await
        .expect("a body");
    serde_json::from_slice(&bytes).unwrap_or(Value::Null)
}

struct Phase {
    name: &'static str,
    health: Value,
    job: Option<(f64, f64)>,
    cyclictest: Option<String>,
}

/// `cyclictest` for `seconds` beside the phase; its summary line (min / avg / max µs).
fn cyclictest(seconds: u64) -> Option<std::process::Child> {
    std::process::Command::new("cyclictest")
        .args(["-p", "10", "-i", "2000", "-m", "-q", "-D"])
        .arg(format!("{seconds}"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()
}

fn summary_of(child: std::process::Child) -> Option<String> {
    let out = child.wait_with_output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.contains("Max:"))?;
    let field = |k: &str| {
        line.split(k)
            .nth(1)?
            .split_whitespace()
            .next()
            .map(str::to_string)
    };
    Some(format!(
        "{} / {} / {}",
        field("Min:")?,
        field("Avg:")?,
        field("Max:")?
    ))
}

async fn phase(seconds: u64, threads: Option<usize>, with_job: bool) -> anyhow::Result<Phase> {
    let srv = server::start(ServerOptions {
        sweep_threads: threads,
        ..Default::default()
    })?;
    let app = &srv.app;
    // The loop runs a cubic back and forth meanwhile, as a user's session would.
    let mut job = None;
    if with_job {
        // 3 000 points × the default motion set's 3 motions = 9 000 runs of 30 s: inside a
        // server job's 10 000-run cap, and longer than any phase.
        let body = json!({"vary": [{"param": "kbd", "from": 0, "to": 150, "steps": 3000}], "duration": 30});
        let created = call(app, "POST", "/api/sweeps", Some(body)).await;
        job = created["id"].as_u64();
        anyhow::ensure!(job.is_some(), "the job was refused: {created}");
    }
    let floor = cyclictest(seconds);
    let t0 = Instant::now();
    let stop = t0 + Duration::from_secs(seconds);
    while Instant::now() < stop {
        call(
            app,
            "POST",
            "/api/motion",
            Some(json!({"trajectory": "cubic"})),
        )
        .await;
        tokio::time::sleep(Duration::from_secs(15).min(stop - Instant::now())).await;
    }
    let health = call(app, "GET", "/api/loop", None).await;
    let job = match job {
        Some(id) => {
            let v = call(app, "GET", &format!("/api/sweeps/{id}?since=1000000"), None).await;
            let done = v["progress"]["done"].as_f64().unwrap_or(0.0);
            call(app, "DELETE", &format!("/api/sweeps/{id}"), None).await;
            Some((done, done * 30.0 / t0.elapsed().as_secs_f64()))
        }
        None => None,
    };
    srv.stop().await?;
    Ok(Phase {
        name: if with_job {
            "with a sweep job"
        } else {
            "no job"
        },
        health,
        job,
        cyclictest: floor.and_then(summary_of),
    })
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seconds: u64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(60);
    let threads: Option<usize> = args
        .iter()
        .position(|a| a == "--threads")
        .and_then(|i| args.get(i + 1))
        .and_then(|a| a.parse().ok());
    println!(
        "sweep_load: {seconds} s per phase, job pool {} thread(s), {} cores",
        threads.unwrap_or_else(server::default_sweep_threads),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!(
        "| phase | ticks | overruns | lateness p50 / p99 / max [µs] | real-time factor | job runs | job sim-s/s | cyclictest min / avg / max [µs] |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for with_job in [false, true] {
        let p = phase(seconds, threads, with_job).await?;
        let h = &p.health;
        let j = &h["jitter_us"];
        let (runs, rate) = p.job.map_or(("—".into(), "—".into()), |(n, r)| {
            (format!("{n:.0}"), format!("{r:.0}"))
        });
        println!(
            "| {} | {} | {} | {:.1} / {:.1} / {:.0} | {:.4} | {runs} | {rate} | {} |",
            p.name,
            h["ticks"],
            h["overruns"],
            j["p50"].as_f64().unwrap_or(f64::NAN),
            j["p99"].as_f64().unwrap_or(f64::NAN),
            j["max"].as_f64().unwrap_or(f64::NAN),
            h["realtime_factor"].as_f64().unwrap_or(f64::NAN),
            p.cyclictest.as_deref().unwrap_or("—"),
        );
    }
    Ok(())
}
