//! Sweep and tune jobs over HTTP and the stream: a grid job's results equal the headless runs
//! of the same settings, its summary marks the stability limit; Monte Carlo is seeded; the
//! tuner keeps its margin; bad jobs are 422 naming the field and queue nothing; the queue is
//! bounded (429) and DELETE cancels; finished jobs land in the notebook's studies; the stream
//! carries `sweep` progress; the loop keeps ticking meanwhile. Jobs are durable: after a
//! `kill -9` or SIGTERM they read `interrupted` and ids never repeat; a study the disk cannot
//! take is counted and said in the job.

mod common;

use std::path::Path;
use std::time::Duration;

use active_damping::experiment::Experiment;
use active_damping::server::{self, ServerOptions};
use active_damping::settings::Settings;
use axum::Router;
use axum::http::StatusCode;
use common::call;
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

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

/// Polls the job until it is final; its whole body.
async fn finished(app: &Router, id: u64, secs: u64) -> Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let (s, v, _) = call(app, "GET", &format!("/api/sweeps/{id}"), None).await;
        assert_eq!(s, StatusCode::OK, "{v}");
        if ["done", "cancelled", "failed", "interrupted"].contains(&v["status"].as_str().unwrap()) {
            return v;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "job {id} not finished in {secs} s: {}",
            v["progress"]
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_grid_job_matches_headless_runs_and_marks_the_limit() {
    let srv = start_with(None);
    let app = &srv.app;
    let (_, l0, _) = call(app, "GET", "/api/state", None).await;
    let body = json!({"vary": [{"param": "kbd", "from": 0, "to": 150, "steps": 16}], "duration": 20, "trajectory": "cubic"});
    let (s, created) = post(app, &body).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{created}");
    assert_eq!(created["kind"], "grid");
    assert_eq!(created["total"], 16);
    let id = created["id"].as_u64().unwrap();

    // Partial reads: `since` skips what the client has.
    let v = finished(app, id, 300).await;
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["progress"], json!({"done": 16, "total": 16}));
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 16);
    let (_, tail, _) = call(app, "GET", &format!("/api/sweeps/{id}?since=10"), None).await;
    assert_eq!(tail["results_from"], 10);
    assert_eq!(tail["results"].as_array().unwrap()[..], results[10..]);
    for since in ["16", "99999999999999999999999999"] {
        let (s, past, _) = call(app, "GET", &format!("/api/sweeps/{id}?since={since}"), None).await;
        assert_eq!(s, StatusCode::OK, "{past}");
        assert_eq!(past["results"], json!([]), "since={since}");
    }
    for bad in ["-1", "x", ""] {
        let (s, v, _) = call(app, "GET", &format!("/api/sweeps/{id}?since={bad}"), None).await;
        assert_eq!(
            (s, v["field"].clone()),
            (StatusCode::BAD_REQUEST, json!("since")),
            "{bad:?}"
        );
    }

    // Each result is the headless run of the same settings, to 1e-9.
    for r in results
        .iter()
        .filter(|r| [0.0, 40.0, 130.0].contains(&r["vary"]["kbd"].as_f64().unwrap()))
    {
        let kbd = r["vary"]["kbd"].as_f64().unwrap();
        let exp = Experiment {
            duration: 20.0,
            settings: Settings::default().with_number("kbd", kbd).unwrap(),
            ..Default::default()
        };
        let m = serde_json::to_value(exp.run(|_| {}).metrics).unwrap();
        for key in [
            "peak_base_excursion_m",
            "settling_time_s",
            "rms_base_after_motion_m",
            "max_abs_tau_Nm",
        ] {
            match (m[key].as_f64(), r[key].as_f64()) {
                (Some(a), Some(b)) => {
                    assert!(close(a, b), "kbd {kbd} {key}: headless {a}, job {b}")
                }
                (a, b) => assert_eq!(a, b, "kbd {kbd} {key}"),
            }
        }
        assert_eq!(m["status"], r["status"], "kbd {kbd}");
    }

    // The summary's trace-judged limit sits just past the linear limit at the cubic's end.
    let linear = v["kbd_limit"]["kbd"].as_f64().unwrap();
    assert!((linear - 118.66).abs() < 0.5, "{linear}");
    let limit = v["summary"]["stability_limit"]
        .as_f64()
        .expect("a limit in 0…150");
    assert!(
        (linear..linear + 20.0).contains(&limit),
        "trace {limit} vs linear {linear}"
    );
    assert_eq!(
        v["summary"]["best"]["vary"]["kbd"]
            .as_f64()
            .map(|k| k < limit),
        Some(true)
    );

    // The loop kept ticking and the job is listed.
    let (_, l1, _) = call(app, "GET", "/api/state", None).await;
    assert!(
        l1["seq"].as_u64() > l0["seq"].as_u64(),
        "{} → {}",
        l0["seq"],
        l1["seq"]
    );
    let (_, list, _) = call(app, "GET", "/api/sweeps", None).await;
    assert_eq!(list["jobs"][0]["id"], id);
    assert_eq!(list["threads"], 2);
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_jobs_are_422_naming_the_field_and_queue_nothing() {
    let srv = start_with(None);
    let app = &srv.app;
    let axis = json!({"param": "kbd", "from": 0, "to": 100, "steps": 4});
    let cases = [
        (json!({"vary": [axis], "colour": 1}), "colour"),
        (
            json!({"vary": [{"param": "nope", "from": 0, "to": 1, "steps": 2}]}),
            "vary",
        ),
        (
            json!({"vary": [{"param": "kbd", "from": 0, "to": 5000, "steps": 2}]}),
            "vary",
        ),
        (
            json!({"vary": [{"param": "kbd", "from": 0, "to": 100}]}),
            "vary[0].steps",
        ),
        (
            json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 2.5}]}),
            "vary[0].steps",
        ),
        (json!({"vary": [axis, axis]}), "vary"),
        (json!({"vary": []}), "vary"),
        (json!({"vary": [axis], "duration": 1e9}), "duration"),
        (
            json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 9000}], "duration": 100, "trajectory": "cubic"}),
            "duration",
        ),
        (
            json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 200}, {"param": "kp1", "from": 10, "to": 40, "steps": 200}], "duration": 1}),
            "vary",
        ),
        (json!({"monte_carlo": 10}), "spread"),
        (
            json!({"monte_carlo": 10, "spread": {"base_stiffness": 1.5}}),
            "spread",
        ),
        (
            json!({"monte_carlo": 0, "spread": {"base_stiffness": 0.1}}),
            "monte_carlo",
        ),
        (json!({"vary": [axis], "seed": 3}), "seed"),
        (
            json!({"vary": [axis], "monte_carlo": 4, "spread": {"mhat": 0.1}}),
            "vary",
        ),
        (
            json!({"vary": [axis], "trajectory": "zigzag"}),
            "trajectory",
        ),
        (json!({"vary": [axis], "start_q": [9, 0]}), "start_q"),
        (
            json!({"vary": [axis], "settings": {"kd": [99, 1]}}),
            "kd[0]",
        ),
        (
            json!({"vary": [axis], "tune": {"margin": 1.5}}),
            "tune.margin",
        ),
        (
            json!({"vary": [axis], "tune": {"objective": "fastest"}}),
            "tune.objective",
        ),
        (json!({"tune": {}}), "vary"),
        (json!({}), "vary"),
    ];
    for (body, field) in cases {
        let (s, v) = post(app, &body).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {v}");
        assert_eq!(v["field"], field, "{body}: {v}");
        assert!(
            v["allowed"].as_str().is_some_and(|a| !a.is_empty()),
            "{body}: {v}"
        );
    }
    let (s, _, _) = call(app, "POST", "/api/sweeps", Some("{nope")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    let (_, list, _) = call(app, "GET", "/api/sweeps", None).await;
    assert_eq!(list["jobs"], json!([]), "nothing queued");
    for path in ["/api/sweeps/0", "/api/sweeps/99", "/api/sweeps/x"] {
        let (s, v, _) = call(app, "GET", path, None).await;
        assert_eq!(
            (s, v["field"].clone()),
            (StatusCode::NOT_FOUND, json!("id")),
            "{path}"
        );
    }
    let (s, v, _) = call(app, "GET", "/api/studies", None).await;
    assert_eq!(
        (s, v["field"].clone()),
        (StatusCode::NOT_FOUND, json!("db"))
    );
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_queue_is_bounded_and_delete_cancels() {
    let srv = start_with(None);
    let app = &srv.app;
    // Long enough to still run while the rest is posted and cancelled.
    let long = json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 2000}], "duration": 200, "trajectory": "cubic"});
    let mut ids = Vec::new();
    for _ in 0..5 {
        let (s, v) = post(app, &long).await;
        assert_eq!(s, StatusCode::ACCEPTED, "{v}");
        ids.push(v["id"].as_u64().unwrap());
    }
    // One running (or about to) + four queued: the next is refused.
    let (s, v) = post(app, &long).await;
    assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{v}");
    for &id in ids.iter().rev() {
        let (s, v, _) = call(app, "DELETE", &format!("/api/sweeps/{id}"), None).await;
        assert_eq!(s, StatusCode::OK, "{v}");
    }
    for &id in &ids {
        let v = finished(app, id, 30).await;
        assert_eq!(v["status"], "cancelled", "{v}");
        assert!(v["summary"].is_null());
        let done = v["progress"]["done"].as_u64().unwrap();
        assert!(done < 2000, "cancelled before the end: {done}");
    }
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn monte_carlo_is_seeded_tune_keeps_its_margin_and_both_land_in_the_notebook() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("nb.sqlite");
    let srv = start_with(Some(&db));
    let app = &srv.app;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let served = srv.app.clone();
    tokio::spawn(async move { axum::serve(listener, served).await });
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/stream"))
        .await
        .unwrap();
    // Read the stream all along (a client that stops reading is skipped ahead, by design).
    let seen = std::sync::Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
    let collected = seen.clone();
    tokio::spawn(async move {
        while let Some(Ok(msg)) = ws.next().await {
            if let Message::Text(txt) = msg {
                let v: Value = serde_json::from_str(&txt).unwrap();
                if v["type"] == "sweep" {
                    let key = (
                        v["id"].as_u64().unwrap(),
                        v["status"].as_str().unwrap().to_string(),
                    );
                    collected.lock().unwrap().insert(key);
                }
            }
        }
    });

    let mc = json!({"monte_carlo": 8, "spread": {"base_stiffness": 0.2, "mhat": 0.3}, "seed": 7, "duration": 15});
    let (s, a) = post(app, &mc).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{a}");
    assert_eq!(a["kind"], "monte_carlo");
    let (_, b) = post(app, &mc).await;
    let a = finished(app, a["id"].as_u64().unwrap(), 300).await;
    let b = finished(app, b["id"].as_u64().unwrap(), 300).await;
    assert_eq!(a["status"], "done", "{a}");
    let sorted = |v: &Value| {
        let mut r = v["results"].as_array().unwrap().clone();
        r.sort_by_key(|x| x["index"].as_u64());
        r
    };
    assert_eq!(
        sorted(&a),
        sorted(&b),
        "same seed, same samples and results"
    );
    let k = Settings::default().base_stiffness;
    for r in sorted(&a) {
        let ks = r["vary"]["base_stiffness"].as_f64().unwrap();
        assert!((0.8 * k..=1.2 * k).contains(&ks), "{ks}");
        assert!(
            r["vary"]["mhat1"].is_number() && r["vary"]["mhat2"].is_number(),
            "{r}"
        );
    }
    let summary = &a["summary"];
    assert!(summary["fraction_not_settled"].is_number(), "{summary}");
    assert!(
        summary["metrics"]["settling_time_s"]["p95"].is_number()
            || summary["metrics"]["settling_time_s"]["p95"].is_null()
    );

    let tune = json!({"vary": [{"param": "kbd", "from": 0, "to": 200, "steps": 9}], "tune": {"rounds": 1, "margin": 0.2}, "duration": 30});
    let (s, t) = post(app, &tune).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{t}");
    assert_eq!(t["kind"], "tune");
    let t = finished(app, t["id"].as_u64().unwrap(), 300).await;
    assert_eq!(t["status"], "done", "{t}");
    let answer = &t["tune"];
    let limit = answer["limit"]["limit"]["kbd"].as_f64().unwrap();
    let best = answer["best"]["kbd"].as_f64().unwrap();
    assert!(best <= 0.8 * limit + 1e-9, "best {best}, limit {limit}");
    assert!(
        answer["explanation"]
            .as_str()
            .unwrap()
            .contains("below the limit"),
        "{answer}"
    );
    assert_eq!(t["progress"]["done"], answer["evaluations"]);

    // The stream carried progress for the jobs.
    let id = t["id"].as_u64().unwrap();
    let done = (id, "done".to_string());
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while !seen.lock().unwrap().contains(&done) {
        assert!(
            tokio::time::Instant::now() < deadline,
            "no `sweep` done message for job {id}; saw {:?}",
            seen.lock().unwrap()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let seen = seen.lock().unwrap().clone();
    assert!(seen.iter().any(|(_, s)| s == "running"), "{seen:?}");

    // All three are studies in the notebook, with their runs.
    let nb_id = |v: &Value| v["notebook_id"].as_i64().expect("recorded");
    let (s, list, _) = call(app, "GET", "/api/studies", None).await;
    assert_eq!(s, StatusCode::OK, "{list}");
    assert_eq!(list["total"], 3);
    assert_eq!(list["studies"][0]["id"].as_i64(), Some(nb_id(&t)));
    assert_eq!(list["studies"][0]["kind"], "tune");
    let (_, one, _) = call(app, "GET", &format!("/api/studies/{}", nb_id(&a)), None).await;
    assert_eq!(one["kind"], "monte_carlo");
    assert_eq!(one["source"], "server");
    assert_eq!(one["results"].as_array().unwrap().len(), 8);
    assert_eq!(one["answer"]["summary"], true);
    let (s, _, _) = call(app, "DELETE", &format!("/api/studies/{}", nb_id(&b)), None).await;
    assert_eq!(s, StatusCode::OK);
    let (s, v, _) = call(app, "GET", &format!("/api/studies/{}", nb_id(&b)), None).await;
    assert_eq!(
        (s, v["field"].clone()),
        (StatusCode::NOT_FOUND, json!("id"))
    );
    srv.stop().await.unwrap();
}

/// A request to a spawned server: its status and JSON body (plain or chunked).
fn http_json(port: u16, method: &str, path: &str, body: &str) -> (u16, Value) {
    let resp = common::raw_bytes(
        port,
        &format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        ),
    );
    let split = resp
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or(resp.len());
    let head = String::from_utf8_lossy(&resp[..split]).to_ascii_lowercase();
    let mut rest = &resp[(split + 4).min(resp.len())..];
    let body = if head.contains("transfer-encoding: chunked") {
        let mut out = Vec::new();
        while let Some(eol) = rest.windows(2).position(|w| w == b"\r\n") {
            let len = std::str::from_utf8(&rest[..eol]).unwrap_or("0");
            let n =
                usize::from_str_radix(len.split(';').next().unwrap_or("0").trim(), 16).unwrap_or(0);
            if n == 0 || rest.len() < eol + 2 + n {
                break;
            }
            out.extend_from_slice(&rest[eol + 2..eol + 2 + n]);
            rest = &rest[(eol + 4 + n).min(rest.len())..];
        }
        out
    } else {
        rest.to_vec()
    };
    (
        common::status_of(&String::from_utf8_lossy(&resp[..split])),
        serde_json::from_slice(&body).unwrap_or(Value::Null),
    )
}

/// Polls job `id` of a spawned server until `ok` holds of its body (at most `secs`).
fn wait_job(port: u16, id: u64, secs: u64, what: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let deadline = std::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let (s, v) = http_json(port, "GET", &format!("/api/sweeps/{id}?since=999999"), "");
        if s == 200 && ok(&v) {
            return v;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "job {id}: not {what} in {secs} s: {s} {v}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn post_spawned(port: u16, body: &Value) -> u64 {
    let (s, v) = http_json(port, "POST", "/api/sweeps", &body.to_string());
    assert_eq!(s, 202, "{v}");
    v["id"].as_u64().unwrap()
}

/// Issue 21: a job running or queued when the server is killed (`kill -9`) or stopped
/// (SIGTERM) reads `interrupted` after the restart, with the runs it had finished counted;
/// the next job's id is larger than every earlier one.
#[test]
fn jobs_left_by_kill_9_or_sigterm_read_interrupted_and_ids_never_repeat() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("nb.sqlite");
    let args = ["--db", db.to_str().unwrap(), "--sweep-threads", "1"];
    let long = json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 2000}],
                      "duration": 20, "trajectory": "cubic"});

    // kill -9 with one job running (some runs done, progress written) and one queued.
    let mut srv = common::spawn_server(&args);
    let a = post_spawned(srv.port, &long);
    let b = post_spawned(srv.port, &long);
    wait_job(srv.port, a, 300, "past its first runs", |v| {
        v["progress"]["done"].as_u64().unwrap() > 0
    });
    // Progress is written with each progress message (every 250 ms).
    std::thread::sleep(Duration::from_millis(800));
    let (_, seen) = http_json(
        srv.port,
        "GET",
        &format!("/api/sweeps/{a}?since=999999"),
        "",
    );
    let done_seen = seen["progress"]["done"].as_u64().unwrap();
    srv.child.kill().unwrap();
    srv.child.wait().unwrap();
    drop(srv);

    let mut srv = common::spawn_server(&args);
    let (s, list) = http_json(srv.port, "GET", "/api/sweeps", "");
    assert_eq!(s, 200, "{list}");
    let status_in_list = |list: &Value, id: u64| {
        list["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|j| j["id"] == id)
            .map(|j| j["status"].clone())
    };
    for id in [a, b] {
        assert_eq!(
            status_in_list(&list, id),
            Some(json!("interrupted")),
            "{list}"
        );
    }
    let (s, va) = http_json(srv.port, "GET", &format!("/api/sweeps/{a}"), "");
    assert_eq!(s, 200, "{va}");
    assert_eq!(va["status"], "interrupted", "{va}");
    let done = va["progress"]["done"].as_u64().unwrap();
    assert!(
        done >= 1 && done <= done_seen,
        "{done} of {done_seen} seen before the kill"
    );
    assert_eq!(va["progress"]["total"], 2000);
    assert!(
        va["error"].as_str().unwrap().contains("interrupted"),
        "{va}"
    );
    assert_eq!(va["request"]["vary"][0]["steps"], 2000, "the spec is kept");
    let (_, vb) = http_json(srv.port, "GET", &format!("/api/sweeps/{b}"), "");
    assert_eq!(
        (&vb["status"], &vb["progress"]["done"]),
        (&json!("interrupted"), &json!(0))
    );

    // SIGTERM (an orderly stop) while a job runs: interrupted too, not `cancelled`.
    let c = post_spawned(srv.port, &long);
    assert!(c > b, "a new id after the restart: {c} after {a}, {b}");
    wait_job(srv.port, c, 300, "running", |v| v["status"] == "running");
    // SAFETY: a signal to our own child, by its pid.
    let sent = unsafe { libc::kill(srv.child.id() as i32, libc::SIGTERM) };
    assert_eq!(sent, 0);
    srv.child.wait().unwrap();
    drop(srv);

    let srv = common::spawn_server(&args);
    let (_, vc) = http_json(srv.port, "GET", &format!("/api/sweeps/{c}"), "");
    assert_eq!(vc["status"], "interrupted", "{vc}");
    let (_, list) = http_json(srv.port, "GET", "/api/sweeps", "");
    for id in [a, b, c] {
        assert_eq!(
            status_in_list(&list, id),
            Some(json!("interrupted")),
            "{list}"
        );
    }
    let d = post_spawned(
        srv.port,
        &json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 2}],
                                           "duration": 1, "trajectory": "cubic"}),
    );
    assert!(d > c, "{d} after {c}");
}

/// Issue 21: a study the disk cannot take (here a file-size limit on the server process,
/// so SQLite's writes past it fail as on a full disk) does not finish as a silent `done`
/// with `notebook_id: null`: the job says why in `notebook_error`, and the notebook's status
/// counts it (`studies_failed`) with the error.
#[test]
fn a_study_the_disk_cannot_take_is_counted_and_said_in_the_job() {
    use std::os::unix::process::CommandExt;
    const LIMIT: u64 = 256 << 10;
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("nb.sqlite");
    let srv = common::spawn_server_with(
        &["--db", db.to_str().unwrap(), "--sweep-threads", "2"],
        |cmd| {
            // SAFETY: async-signal-safe calls only, between fork and exec.
            unsafe {
                cmd.pre_exec(|| {
                    // A write past the limit then fails with EFBIG instead of killing us.
                    libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                    let lim = libc::rlimit {
                        rlim_cur: LIMIT,
                        rlim_max: LIMIT,
                    };
                    if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        },
    );
    // A small study first: recorded.
    let small = post_spawned(
        srv.port,
        &json!({"vary": [{"param": "kp1", "from": 50, "to": 150, "steps": 3}],
                                               "duration": 1, "trajectory": "cubic"}),
    );
    let v = wait_job(srv.port, small, 120, "done", |v| v["status"] == "done");
    assert!(v["notebook_id"].as_i64().is_some(), "{v}");
    assert!(v["notebook_error"].is_null(), "{v}");
    // Many runs: their results are more than the file may grow by.
    let big = post_spawned(
        srv.port,
        &json!({"vary": [{"param": "kp1", "from": 50, "to": 150, "steps": 1000}],
                                             "duration": 0.5, "trajectory": "cubic"}),
    );
    let v = wait_job(srv.port, big, 600, "final", |v| {
        ["done", "failed", "cancelled"].contains(&v["status"].as_str().unwrap_or(""))
    });
    assert_eq!(
        v["status"], "done",
        "the job's answer is still there: {}",
        v["error"]
    );
    assert!(v["summary"].is_object());
    assert!(v["notebook_id"].is_null(), "{}", v["notebook_id"]);
    let why = v["notebook_error"]
        .as_str()
        .unwrap_or_else(|| panic!("no notebook_error: {v}"));
    assert!(!why.is_empty());
    let (s, nb) = http_json(srv.port, "GET", "/api/notebook", "");
    assert_eq!(s, 200, "{nb}");
    let st = &nb["status"];
    assert_eq!(
        (&st["studies_recorded"], &st["studies_failed"]),
        (&json!(1), &json!(1)),
        "{nb}"
    );
    assert_eq!(st["last_error"].as_str(), Some(why), "{nb}");
    eprintln!("study record failure: {why}");
}
