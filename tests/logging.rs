//! What the server writes to its log, read from the binary's stderr: with `RUST_LOG=debug`
//! no token (right or wrong, in the query or the header) ever appears; stream clients
//! refused past the cap are a counted warning (`refused_clients` in `GET /api/loop`), not a
//! line per client.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use common::{raw, spawn_server_with, status_of};

const TOKEN: &str = "tok3n-Very-Secret-42";
const WRONG: &str = "wr0ng-Guess-17";

fn upgrade(port: u16, query: &str) -> (Option<[u8; 12]>, TcpStream) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET /api/stream{query} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
    )
    .unwrap();
    let mut buf = [0u8; 12];
    let head = s.read_exact(&mut buf).map(|_| buf).ok();
    (head, s)
}

#[test]
fn tokens_never_reach_a_debug_log_and_refused_clients_are_counted_not_logged_each() {
    let dir = tempfile::tempdir().unwrap();
    let log_path = dir.path().join("stderr.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let srv = spawn_server_with(&["--token", TOKEN], |cmd| {
        cmd.env("RUST_LOG", "debug").stderr(log);
    });
    let p = srv.port;
    let get = |path: &str, auth: &str| {
        raw(
            p,
            &format!(
                "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\n{auth}Connection: close\r\n\r\n"
            ),
        )
    };
    // The token where clients put it: the query (the page's links, the stream) and the header.
    assert_eq!(
        status_of(&get(&format!("/api/health?token={TOKEN}"), "")),
        200
    );
    assert_eq!(
        status_of(&get(
            "/api/sweeps",
            &format!("Authorization: Bearer {TOKEN}\r\n")
        )),
        200
    );
    assert_eq!(
        status_of(&get(&format!("/api/sweeps?token={WRONG}"), "")),
        401
    );
    assert_eq!(
        status_of(&get(
            "/api/sweeps",
            &format!("Authorization: Bearer {WRONG}\r\n")
        )),
        401
    );
    get(&format!("/no/such/page?token={WRONG}"), "");

    // Fill the stream's cap, then 40 more are refused.
    let query = format!("?token={TOKEN}");
    let mut held = Vec::new();
    let mut admitted = 0;
    let mut refused = 0;
    while refused < 40 {
        let (head, s) = upgrade(p, &query);
        match head.as_ref().map(|b| &b[..]) {
            Some(b"HTTP/1.1 101") => admitted += 1,
            Some(b"HTTP/1.1 503") => refused += 1,
            other => panic!("unexpected answer {other:?}"),
        }
        held.push(s);
        assert!(admitted <= 64, "more than the cap admitted");
    }
    let loop_health = get("/api/loop", &format!("Authorization: Bearer {TOKEN}\r\n"));
    let body = loop_health.split_once("\r\n\r\n").unwrap().1;
    let v: serde_json::Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}"));
    assert_eq!(v["refused_clients"], refused, "{v}");
    assert_eq!(v["clients"], admitted, "{v}");
    drop(held);
    // Let the log catch up, then stop the server so everything is flushed.
    std::thread::sleep(Duration::from_millis(500));
    drop(srv);

    let text = std::fs::read_to_string(&log_path).unwrap();
    assert!(
        text.contains("DEBUG"),
        "debug logging was on: {} bytes",
        text.len()
    );
    for secret in [TOKEN, WRONG] {
        let lines: Vec<&str> = text.lines().filter(|l| l.contains(secret)).collect();
        assert!(lines.is_empty(), "{secret} in the log: {lines:#?}");
    }
    assert!(!text.contains("ERROR"), "no ERROR line: {text}");
    let warned = text
        .lines()
        .filter(|l| l.contains("stream client(s) refused"))
        .count();
    // The 1st, 2nd, 4th, 8th, 16th and 32nd of 40 refusals.
    assert_eq!(warned, 6, "a warning at powers of two, not one per client");
}
