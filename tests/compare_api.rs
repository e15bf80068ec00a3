//! The compare job over HTTP: `POST /api/sweeps` with `"kind": "compare"` is accepted (202),
//! reports progress, finishes with one row per default candidate whose numbers are
//! bit-identical to the library's `compare` and to the CLI's `compare` for the same inputs,
//! and lands in the notebook as a `compare` study; bad bodies are 422 naming the field and
//! queue nothing; DELETE cancels a running comparison.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use active_damping::experiment::Experiment;
use active_damping::server::{self, ServerOptions};
use active_damping::study::compare::{self, CompareSpec};
use active_damping::study::monte_carlo::MonteCarlo;
use active_damping::study::motion::{Motion, MotionSet};
use axum::Router;
use axum::http::StatusCode;
use common::call;
use serde_json::{Value, json};

fn start_with(db: Option<&Path>) -> server::Running {
    server::start(ServerOptions {
        db: db.map(Path::to_path_buf),
        sweep_threads: Some(2),
        ..Default::default()
    })
    .unwrap()
}

async fn post(app: &Router, body: &Value) -> (StatusCode, Value) {
    let (s, v, _) = call(app, "POST", "/api/sweeps", Some(&body.to_string())).await;
    (s, v)
}

async fn get(app: &Router, id: u64) -> Value {
    let (s, v, _) = call(app, "GET", &format!("/api/sweeps/{id}"), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    v
}

/// Polls the job until `ok` holds of it; its whole body.
async fn wait(app: &Router, id: u64, secs: u64, mut ok: impl FnMut(&Value) -> bool) -> Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let v = get(app, id).await;
        if ok(&v) {
            return v;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "job {id} not there in {secs} s: {} {}",
            v["status"],
            v["progress"]
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn is_final(v: &Value) -> bool {
    ["done", "cancelled", "failed", "interrupted"].contains(&v["status"].as_str().unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_compare_job_equals_the_library_and_the_cli_and_lands_in_the_notebook() {
    let dir = tempfile::tempdir().unwrap();
    let srv = start_with(Some(&dir.path().join("nb.sqlite")));
    let app = &srv.app;
    let body =
        json!({"kind": "compare", "runs": 2, "seed": 3, "motions": ["cubic@0,0"], "duration": 20});
    let (s, created) = post(app, &body).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{created}");
    assert_eq!(created["kind"], "compare");
    let candidates = compare::DEFAULT_CANDIDATES.len() as u64;
    // Five candidates × (nominal + 2 plants) × one motion.
    assert_eq!(created["total"], json!(candidates * 3));
    let id = created["id"].as_u64().unwrap();
    let mut seen_progress = Vec::new();
    let v = wait(app, id, 300, |v| {
        seen_progress.push(v["progress"]["done"].as_u64().unwrap());
        is_final(v)
    })
    .await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["progress"], json!({"done": 15, "total": 15}));
    assert!(
        seen_progress.windows(2).all(|w| w[0] <= w[1]),
        "progress only grows: {seen_progress:?}"
    );
    // The request echo: every default filled in.
    assert_eq!(v["request"]["kind"], "compare");
    assert_eq!(v["request"]["monte_carlo"]["runs"], 2);
    assert_eq!(
        v["request"]["candidates"].as_array().unwrap().len() as u64,
        candidates
    );
    let rows = v["compare"]["rows"].as_array().unwrap();
    assert_eq!(rows.len() as u64, candidates);
    assert_eq!(rows.iter().filter(|r| r["best"] == true).count(), 1);
    for r in rows {
        let cmd = r["commands"][0].as_str().unwrap();
        assert!(cmd.starts_with("active-damping simulate "), "{cmd}");
    }

    // The library, same inputs: bit-identical (JSON numbers round-trip f64 exactly).
    let spec = CompareSpec {
        motions: MotionSet {
            motions: vec![Motion::parse_list("cubic@0,0", "motions").unwrap()[0]],
            ..MotionSet::default()
        },
        plants: MonteCarlo {
            runs: 2,
            seed: 3,
            ..CompareSpec::default().plants
        },
        ..CompareSpec::default()
    };
    let base = Experiment {
        duration: 20.0,
        ..Default::default()
    };
    let lib = serde_json::to_value(compare::compare(&base, &spec).unwrap()).unwrap();
    assert_eq!(
        v["compare"], lib,
        "the server's comparison is the library's"
    );

    // The CLI, same inputs: its last line is the answer.
    let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args([
            "compare",
            "--runs",
            "2",
            "--seed",
            "3",
            "--motions",
            "cubic@0,0",
            "--duration",
            "20",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let cli: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(v["compare"], cli, "the server's comparison is the CLI's");

    // Recorded as a `compare` study with the rows in its answer.
    let nb = v["notebook_id"].as_i64().expect("recorded");
    let (s, study, _) = call(app, "GET", &format!("/api/studies/{nb}"), None).await;
    assert_eq!(s, StatusCode::OK, "{study}");
    assert_eq!(study["kind"], "compare");
    assert_eq!(study["source"], "server");
    assert_eq!(study["runs"], 15);
    assert_eq!(study["answer"], lib);
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_compare_bodies_are_422_naming_the_field_and_queue_nothing() {
    let srv = start_with(None);
    let app = &srv.app;
    let c = |patch: Value| json!([{"name": "a", "patch": patch}]);
    let nine: Vec<Value> = (0..9)
        .map(|i| json!({"name": format!("c{i}"), "patch": {}}))
        .collect();
    for (body, field) in [
        (json!({"kind": "compare", "runs": -1}), "runs"),
        (json!({"kind": "compare", "runs": 2.5}), "runs"),
        (json!({"kind": "compare", "runs": 1001}), "runs"),
        // 5 × 1001 × 3 runs: over the server's budget.
        (json!({"kind": "compare", "runs": 700}), "runs"),
        (json!({"kind": "compare", "candidates": []}), "candidates"),
        (json!({"kind": "compare", "candidates": nine}), "candidates"),
        (
            json!({"kind": "compare", "candidates": c(json!({"no_such_setting": 1}))}),
            "candidates[0].patch.no_such_setting",
        ),
        (
            json!({"kind": "compare", "candidates": c(json!({"kbd": -5}))}),
            "candidates[0].patch.kbd",
        ),
        (
            json!({"kind": "compare", "candidates": c(json!({"law": "pid"}))}),
            "candidates[0].patch.law",
        ),
        (
            json!({"kind": "compare", "candidates": c(json!([1]))}),
            "candidates[0].patch",
        ),
        (
            json!({"kind": "compare", "candidates": [{"name": "a", "patch": {}, "x": 1}]}),
            "candidates[0].x",
        ),
        (
            json!({"kind": "compare", "candidates": [{"patch": {}}]}),
            "candidates[0].name",
        ),
        (
            json!({"kind": "compare", "candidates": [{"name": "a", "patch": {}}, {"name": "a", "patch": {}}]}),
            "candidates[1].name",
        ),
        (
            json!({"kind": "compare", "vary": [{"param": "kbd", "from": 0, "to": 1, "steps": 2}]}),
            "vary",
        ),
        (json!({"kind": "compare", "monte_carlo": 4}), "monte_carlo"),
        (json!({"kind": "compare", "spread": {"mhat": 2}}), "spread"),
        (
            json!({"kind": "compare", "spread": {"nope": 0.1}}),
            "spread",
        ),
        (
            json!({"kind": "compare", "motions": ["spiral@0,0"]}),
            "motions",
        ),
        (json!({"kind": "compare", "duration": 0}), "duration"),
        (json!({"kind": "bogus"}), "kind"),
        (
            json!({"kind": "grid", "monte_carlo": 4, "spread": {"mhat": 0.1}}),
            "kind",
        ),
        (
            json!({"runs": 4, "monte_carlo": 4, "spread": {"mhat": 0.1}}),
            "runs",
        ),
        (
            json!({"candidates": [{"name": "a", "patch": {}}], "monte_carlo": 4, "spread": {"mhat": 0.1}}),
            "candidates",
        ),
    ] {
        let (s, e) = post(app, &body).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {e}");
        assert_eq!(e["field"], field, "{body}: {e}");
        assert!(
            e["allowed"].as_str().is_some_and(|a| !a.is_empty()),
            "{body}: {e}"
        );
    }
    let (_, list, _) = call(app, "GET", "/api/sweeps", None).await;
    assert_eq!(list["jobs"], json!([]), "nothing queued");
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_running_compare_reports_progress_and_cancels() {
    let srv = start_with(None);
    let app = &srv.app;
    // 5 × 601 × 3 = 9015 runs: minutes of work, well within the budget.
    let (s, created) = post(app, &json!({"kind": "compare", "runs": 600})).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{created}");
    let id = created["id"].as_u64().unwrap();
    let total = created["total"].as_u64().unwrap();
    assert_eq!(total, 5 * 601 * 3);
    let running = wait(app, id, 60, |v| {
        v["status"] == "running" && v["progress"]["done"].as_u64().unwrap() > 0
    })
    .await;
    assert!(running["compare"].is_null());
    let (s, v, _) = call(app, "DELETE", &format!("/api/sweeps/{id}"), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let v = wait(app, id, 30, is_final).await;
    assert_eq!(v["status"], "cancelled", "{v}");
    assert!(v["compare"].is_null());
    let done = v["progress"]["done"].as_u64().unwrap();
    assert!(done < total, "cancelled before the end: {done} of {total}");
    srv.stop().await.unwrap();
}
