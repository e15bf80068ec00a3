//! Large answers are bounded: slow readers of a 10,000-run job's results beyond the limit are
//! answered 429 with `Retry-After` (the body naming the limit), `/api/health` stays fast
//! meanwhile, and the places come back when the readers go; finished jobs are trimmed when
//! they finish, not only when a new job is posted. The memory figures are
//! `examples/slow_readers.rs`'s.

mod common;

use std::io::Read;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use active_damping::server::{self, LARGE_ANSWERS, ServerOptions};
use axum::http::StatusCode;
use common::call;
use serde_json::{Value, json};

/// A fresh connection's request and the whole answer (for small answers).
fn ask(port: u16, method: &str, path: &str, body: &str) -> String {
    common::raw(
        port,
        &format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\
             Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        ),
    )
}

/// The head of an answer, and its body if it has a `Content-Length`.
fn head_and_body(s: &mut TcpStream) -> (String, String) {
    let mut got = Vec::new();
    let mut byte = [0u8; 1];
    while !got.ends_with(b"\r\n\r\n") {
        s.read_exact(&mut byte).expect("an answer's head");
        got.push(byte[0]);
    }
    let head = String::from_utf8_lossy(&got).to_string();
    let len = head
        .lines()
        .find_map(|l| {
            l.to_ascii_lowercase()
                .strip_prefix("content-length:")
                .map(str::to_string)
        })
        .and_then(|n| n.trim().parse::<usize>().ok());
    let mut body = vec![0u8; len.unwrap_or(0)];
    s.read_exact(&mut body).expect("the body");
    (head, String::from_utf8_lossy(&body).to_string())
}

#[test]
fn slow_readers_beyond_the_limit_get_429_and_health_stays_fast() {
    let srv = common::spawn_server(&[]);
    let p = srv.port;
    // ~6.6 MB of results: far more than the socket buffers, so a reader that does not read
    // keeps its answer in flight.
    let created = ask(
        p,
        "POST",
        "/api/sweeps",
        r#"{"vary": [{"param": "kbd", "from": 0, "to": 150, "steps": 10000}], "duration": 0.01, "trajectory": "cubic"}"#,
    );
    assert_eq!(common::status_of(&created), 202, "{created}");
    let created: Value = serde_json::from_str(created.split_once("\r\n\r\n").unwrap().1).unwrap();
    let id = created["id"].as_u64().unwrap();
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let list = ask(p, "GET", "/api/sweeps", "");
        let list: Value = serde_json::from_str(list.split_once("\r\n\r\n").unwrap().1).unwrap();
        if list["jobs"][0]["status"] == "done" {
            break;
        }
        assert!(Instant::now() < deadline, "the job did not finish: {list}");
        std::thread::sleep(Duration::from_millis(500));
    }

    let n = LARGE_ANSWERS + 4;
    let mut readers: Vec<TcpStream> = (0..n)
        .map(|_| common::slow_reader(p, &format!("/api/sweeps/{id}")))
        .collect();
    std::thread::sleep(Duration::from_secs(2));

    // The server answers its own health at once meanwhile.
    let t0 = Instant::now();
    assert_eq!(common::status_of(&ask(p, "GET", "/api/health", "")), 200);
    let health = t0.elapsed();
    assert!(
        health < Duration::from_secs(1),
        "/api/health took {health:?}"
    );

    let (mut ok, mut busy) = (0, 0);
    for s in &mut readers {
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let mut status = [0u8; 12];
        s.read_exact(&mut status).unwrap();
        match common::status_of(&String::from_utf8_lossy(&status)) {
            200 => ok += 1,
            429 => {
                busy += 1;
                let (head, body) = head_and_body(s);
                assert!(
                    head.to_ascii_lowercase().contains("\r\nretry-after: 1\r\n"),
                    "{head}"
                );
                let v: Value = serde_json::from_str(&body).unwrap();
                assert_eq!(
                    v["allowed"],
                    format!("at most {LARGE_ANSWERS} at once"),
                    "{v}"
                );
                assert!(
                    v["error"].as_str().unwrap().contains("large answers"),
                    "{v}"
                );
            }
            other => panic!("a reader got {other}"),
        }
    }
    assert!(
        (1..=LARGE_ANSWERS).contains(&ok) && ok + busy == n,
        "{ok} answered 200, {busy} 429 of {n}"
    );

    // The places come back with the connections.
    drop(readers);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let small = ask(p, "GET", &format!("/api/sweeps/{id}?since=10000"), "");
        if common::status_of(&small) == 200 {
            break;
        }
        assert!(Instant::now() < deadline, "still refused: {small}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Ten jobs posted in bursts of four, four and two (the queue holds four), each once the
/// jobs before it are done: without a trim when a job finishes, the table would hold all ten
/// at the end (the last burst was posted while only eight were finished).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn finished_jobs_are_trimmed_when_they_finish() {
    let srv = server::start(ServerOptions {
        sweep_threads: Some(1),
        ..Default::default()
    })
    .unwrap();
    let app = &srv.app;
    let job = json!({"vary": [{"param": "kbd", "from": 0, "to": 10, "steps": 2}], "duration": 0.01, "trajectory": "cubic"});
    let all_done = |want: usize| async move {
        common::eventually(60.0, || async {
            let (_, v, _) = call(app, "GET", "/api/sweeps", None).await;
            let jobs = v["jobs"].as_array().unwrap().clone();
            let done = jobs.iter().filter(|j| j["status"] == "done").count();
            (done == jobs.len() && done >= want).then_some(jobs.len())
        })
        .await
    };
    let mut posted = 0;
    for burst in [4, 4, 2] {
        for _ in 0..burst {
            let (s, v, _) = call(app, "POST", "/api/sweeps", Some(&job.to_string())).await;
            assert_eq!(s, StatusCode::ACCEPTED, "{v}");
            posted += 1;
        }
        all_done(posted.min(8)).await.expect("the jobs finish");
    }
    // KEEP_FINISHED (8) of the ten are held, the two oldest forgotten.
    let held = common::eventually(10.0, || async {
        let (_, v, _) = call(app, "GET", "/api/sweeps", None).await;
        let jobs = v["jobs"].as_array().unwrap().clone();
        (jobs.len() == 8).then_some(jobs)
    })
    .await;
    let (_, v, _) = call(app, "GET", "/api/sweeps", None).await;
    let held = held.unwrap_or_else(|| panic!("held: {v}"));
    let ids: Vec<u64> = held.iter().map(|j| j["id"].as_u64().unwrap()).collect();
    assert_eq!(ids, (3..=10).rev().collect::<Vec<_>>());
    srv.stop().await.unwrap();
}

/// The document declares the 429 of every large answer (schemathesis checks the statuses).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_document_declares_the_429_of_every_large_answer() {
    let srv = common::start();
    let (_, doc, _) = call(&srv.app, "GET", "/api/openapi.json", None).await;
    for path in [
        "/api/sweeps/{id}",
        "/api/studies/{id}",
        "/api/runs/{id}",
        "/api/runs/{id}/csv",
        "/api/history",
    ] {
        let r = &doc["paths"][path]["get"]["responses"]["429"];
        assert!(r["description"].is_string(), "{path}: no 429");
    }
    srv.stop().await.unwrap();
}
