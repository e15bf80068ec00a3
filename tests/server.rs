//! Real-socket tests: the WebSocket stream (contiguous sequence numbers, a gain change seen
//! within 2 ticks, faults reported while the server keeps serving), and the binary itself
//! (token auth on a non-loopback bind, clean exit on SIGTERM).

mod common;

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use common::{call, http, spawn_server, start};
use futures_util::StreamExt;
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn serve(srv: &active_damping::server::Running) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let app = srv.app.clone();
    let listener = axum::serve::ListenerExt::tap_io(listener, |tcp: &mut tokio::net::TcpStream| {
        active_damping::server::tune_socket(tcp)
    });
    tokio::spawn(async move { axum::serve(listener, app).await });
    addr
}

async fn connect(addr: std::net::SocketAddr) -> Ws {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/stream"))
        .await
        .expect("ws connects");
    ws
}

async fn next_json<S>(ws: &mut tokio_tungstenite::WebSocketStream<S>) -> Value
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("a frame within 5 s");
        if let Some(Ok(Message::Text(t))) = msg {
            return serde_json::from_str(&t).expect("frames are JSON");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_is_contiguous_and_shows_gain_changes_within_two_ticks() {
    let srv = start();
    let addr = serve(&srv).await;
    let mut ws = connect(addr).await;
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["gains"]["kbd"], 40.0);

    let mut expected: Option<u64> = None;
    let mut samples = 0u64;
    let mut frames = 0u64;
    let mut patched: Option<u64> = None;
    let mut applied: Option<u64> = None;
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(2) || applied.is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(6),
            "no gains event after the PATCH"
        );
        let v = next_json(&mut ws).await;
        match v["type"].as_str() {
            Some("samples") => {
                let seq0 = v["seq0"].as_u64().unwrap();
                let n = v["n"].as_u64().unwrap();
                assert_eq!(v["missed"], 0, "a reading client misses nothing");
                if let Some(e) = expected {
                    assert_eq!(seq0, e, "sequence numbers are contiguous");
                }
                let cols = &v["cols"];
                for k in [
                    "t",
                    "y_b",
                    "y_b_twin",
                    "q1",
                    "q2",
                    "q1_d",
                    "q2_d",
                    "tau1",
                    "tau2",
                    "tip_x",
                    "tip_y",
                    "sigma_h12",
                ] {
                    assert_eq!(
                        cols[k].as_array().map(|a| a.len() as u64),
                        Some(n),
                        "column {k}"
                    );
                }
                expected = Some(seq0 + n);
                samples += n;
                frames += 1;
                if patched.is_none() && samples > 200 {
                    let (s, g, _) =
                        call(&srv.app, "PATCH", "/api/gains", Some(r#"{"kbd": 77}"#)).await;
                    assert_eq!(s, StatusCode::OK);
                    patched = g["seq"].as_u64();
                }
            }
            Some("event") if v["kind"] == "gains" => {
                assert_eq!(v["gains"]["kbd"], 77.0);
                applied = v["seq"].as_u64();
            }
            _ => {}
        }
    }
    let (p, a) = (patched.unwrap(), applied.unwrap());
    assert!(
        a >= p && a - p <= 2,
        "gain change handed over at sample {p}, applied at {a}"
    );
    assert!(samples > 700, "about 500 samples/s: got {samples} in ≥2 s");
    // The hub's 20 ms batches go out joined, ≈ 20 samples a frame (25 frames/s, not 50).
    assert!(
        samples >= 15 * frames,
        "{samples} samples in {frames} frames: batches not joined"
    );
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn divergence_is_a_fault_and_the_server_keeps_serving() {
    let srv = start();
    let addr = serve(&srv).await;
    let mut ws = connect(addr).await;
    let _hello = next_json(&mut ws).await;
    let app = &srv.app;
    let (s, _, _) = call(app, "PATCH", "/api/config", Some(r#"{"tde": "raw"}"#)).await;
    assert_eq!(s, StatusCode::OK);
    let (s, _, _) = call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory": "cubic"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let fault = loop {
        let v = next_json(&mut ws).await;
        if v["type"] == "event" && v["kind"] == "fault" {
            break v["fault"].clone();
        }
    };
    let t = fault["t"].as_f64().unwrap();
    assert!(t > 0.0 && t < 1.5, "diverged at {t}");
    assert_eq!(fault["settings"]["tde"], "raw");
    // The fault carries every setting, so it says exactly what diverged.
    for f in &active_damping::settings::FIELDS {
        assert!(
            fault["settings"].get(f.name).is_some(),
            "the fault misses setting {}: {fault}",
            f.name
        );
    }
    assert!(
        fault["reason"].as_str().unwrap().contains('|')
            || fault["reason"].as_str().unwrap().contains("finite")
    );

    // Still serving: the stream goes on, the API answers, and motion waits for a reset.
    let v = next_json(&mut ws).await;
    assert!(v["type"].is_string());
    let (s, _, _) = call(app, "GET", "/api/health", None).await;
    assert_eq!(s, StatusCode::OK);
    let state = common::eventually(2.0, || async {
        let (_, v, _) = call(app, "GET", "/api/state", None).await;
        (!v["fault"].is_null()).then_some(v)
    })
    .await
    .expect("state reports the fault");
    assert!(
        state["y_b"].as_f64().unwrap().abs() < 1e-9,
        "plant held at rest after the fault"
    );
    let (s, _, _) = call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory": "cubic"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT);
    call(app, "PATCH", "/api/config", Some(r#"{"tde": "filtered"}"#)).await;
    let (s, _, _) = call(app, "POST", "/api/reset", None).await;
    assert_eq!(s, StatusCode::OK);
    let cleared = common::eventually(2.0, || async {
        let (_, v, _) = call(app, "GET", "/api/state", None).await;
        v["fault"].is_null().then_some(())
    })
    .await;
    assert!(cleared.is_some(), "reset clears the fault");
    let (s, _, _) = call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory": "circle"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    srv.stop().await.unwrap();
}

#[test]
fn a_token_guards_every_api_request_but_not_the_page() {
    let srv = spawn_server(&["--bind", "0.0.0.0", "--token", "s3cret"]);
    assert!(
        srv.first_line.contains("?token=s3cret"),
        "{}",
        srv.first_line
    );
    assert_eq!(
        http(srv.port, "GET", "/api/gains", None),
        401,
        "reads need the token too"
    );
    assert_eq!(http(srv.port, "GET", "/api/gains", Some("s3cret")), 200);
    assert_eq!(
        http(srv.port, "GET", "/api/history?seconds=1&token=s3cret", None),
        200,
        "a download link carries it in the query"
    );
    assert_eq!(
        http(srv.port, "GET", "/", None),
        200,
        "the page itself is public"
    );
    assert_eq!(http(srv.port, "POST", "/api/reset", None), 401);
    assert_eq!(http(srv.port, "POST", "/api/reset", Some("wrong")), 401);
    assert_eq!(http(srv.port, "POST", "/api/reset", Some("s3cret")), 200);
}

#[test]
fn non_loopback_bind_without_token_generates_one() {
    let srv = spawn_server(&["--bind", "0.0.0.0"]);
    let token = srv
        .first_line
        .split("?token=")
        .nth(1)
        .expect("a generated token in the URL")
        .to_string();
    assert!(token.len() >= 16);
    assert_eq!(http(srv.port, "POST", "/api/pause", None), 401);
    assert_eq!(http(srv.port, "POST", "/api/pause", Some(&token)), 200);
}

#[test]
fn loopback_default_needs_no_token() {
    let srv = spawn_server(&[]);
    assert!(!srv.first_line.contains("token"));
    assert_eq!(http(srv.port, "POST", "/api/reset", None), 200);
}

#[cfg(unix)]
#[test]
fn sigterm_exits_zero_within_two_seconds() {
    let mut srv = spawn_server(&[]);
    // A stream client is connected: shutdown must not wait for it.
    let mut ws = TcpStream::connect(("127.0.0.1", srv.port)).unwrap();
    write!(
        ws,
        "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(srv.child.id() as i32, libc::SIGTERM);
    }
    let start = Instant::now();
    let status = loop {
        if let Some(s) = srv.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "still running 2 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "exit status {status:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_skipped_ahead_and_told_what_it_missed() {
    let srv = start();
    let addr = serve(&srv).await;
    // A tiny receive buffer so the backlog lands in the server's broadcast queue quickly (it
    // lags after ~10 s of not reading: 256 frames plus the kernel buffers); 20 s is a margin.
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    let tcp = sock.connect(addr).await.unwrap();
    let (mut ws, _) = tokio_tungstenite::client_async(format!("ws://{addr}/api/stream"), tcp)
        .await
        .unwrap();
    let _hello = next_json(&mut ws).await;
    // Meanwhile a well-behaved client keeps up.
    let mut good = connect(addr).await;
    let _ = next_json(&mut good).await;
    let t0 = Instant::now();
    let mut good_expected = None;
    while t0.elapsed() < Duration::from_secs(20) {
        let v = next_json(&mut good).await;
        if v["type"] == "samples" {
            let seq0 = v["seq0"].as_u64().unwrap();
            if let Some(e) = good_expected {
                assert_eq!(
                    seq0, e,
                    "the reading client is not disturbed by the stalled one"
                );
            }
            good_expected = Some(seq0 + v["n"].as_u64().unwrap());
        }
    }
    let (_, health, _) = call(&srv.app, "GET", "/api/loop", None).await;
    assert_eq!(
        health["dropped"], 0,
        "the loop never waits for or drops because of a client"
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    let (mut frames, mut last_seq, mut first_seq) = (0, None, None);
    let missed = loop {
        assert!(
            Instant::now() < deadline,
            "the stalled client was never told it missed samples ({frames} frames read, seq {first_seq:?}..{last_seq:?})"
        );
        let v = next_json(&mut ws).await;
        frames += 1;
        if v["type"] == "samples" {
            last_seq = v["seq0"].as_u64();
            first_seq = first_seq.or(last_seq);
        }
        if v["type"] == "samples" && v["missed"].as_u64().unwrap_or(0) > 0 {
            break v["missed"].as_u64().unwrap();
        }
    };
    assert!(missed > 100, "missed {missed}");
    srv.stop().await.unwrap();
}
