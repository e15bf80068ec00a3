//! The attacks of issue 9, each against the real binary on loopback: DNS rebinding (foreign
//! Host), a cross-site page (foreign Origin, WebSocket included), framing, a history flood,
//! slowloris, too many connections, and Rerun's servers on a non-loopback bind.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::{http, raw, spawn_server, status_of};

fn kbd(port: u16) -> String {
    let resp = raw(
        port,
        &format!("GET /api/gains HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"),
    );
    resp.split("\"kbd\":")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .unwrap_or("?")
        .to_string()
}

#[test]
fn dns_rebinding_a_foreign_host_is_refused_and_changes_nothing() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    let before = kbd(p);
    let body = r#"{"kbd":41}"#;
    let attack = format!(
        "PATCH /api/gains HTTP/1.1\r\nHost: evil.example:{p}\r\nOrigin: http://evil.example:{p}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let resp = raw(p, &attack);
    assert_eq!(status_of(&resp), 421, "{resp}");
    assert!(resp.contains("\"field\":\"Host\""), "{resp}");
    assert_eq!(kbd(p), before, "the gains did not change");
    let read = raw(
        p,
        &format!("GET /api/state HTTP/1.1\r\nHost: evil.example:{p}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(status_of(&read), 421, "reads are refused too: {read}");
    let page = raw(
        p,
        "GET / HTTP/1.1\r\nHost: rebind.attacker.test\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(status_of(&page), 421, "and the page");
    // Our own names work, and `--allow-host` adds one.
    for host in [format!("localhost:{p}"), format!("127.0.0.1:{p}")] {
        let ok = raw(
            p,
            &format!("GET /api/health HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
        );
        assert_eq!(status_of(&ok), 200, "{host}");
    }
    let srv2 = spawn_server(&["--allow-host", "lab.example"]);
    let ok = raw(
        srv2.port,
        "GET /api/health HTTP/1.1\r\nHost: lab.example\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(status_of(&ok), 200);
}

fn upgrade(port: u16, origin: &str) -> String {
    raw(
        port,
        &format!(
            "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: {origin}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
        ),
    )
}

#[test]
fn a_cross_site_page_can_neither_drive_nor_read_the_server() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    // A page on another origin (another site, or another local port) opening the stream.
    for origin in [
        "http://evil.example",
        &format!("http://127.0.0.1:{}", p + 1),
        "null",
    ] {
        let resp = upgrade(p, origin);
        assert_eq!(status_of(&resp), 403, "{origin}: {resp}");
    }
    let mut own = TcpStream::connect(("127.0.0.1", p)).unwrap();
    own.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(
        own,
        "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nOrigin: http://127.0.0.1:{p}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
    )
    .unwrap();
    let mut buf = [0u8; 12];
    own.read_exact(&mut buf).unwrap();
    assert_eq!(&buf, b"HTTP/1.1 101", "the page's own origin may");
    // A cross-site form POST (no preflight) and a cross-site read.
    let post = raw(
        p,
        &format!(
            "POST /api/reset HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nOrigin: http://evil.example\r\nContent-Type: text/plain\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
        ),
    );
    assert_eq!(status_of(&post), 403, "{post}");
    let get = raw(
        p,
        &format!(
            "GET /api/history?seconds=1 HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nOrigin: http://evil.example\r\nConnection: close\r\n\r\n"
        ),
    );
    assert_eq!(status_of(&get), 403, "{get}");
    assert!(
        !get.to_ascii_lowercase()
            .contains("access-control-allow-origin")
    );
}

#[test]
fn every_answer_carries_the_security_headers() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    for path in ["/", "/js/app.js", "/api/gains", "/api/nope"] {
        let resp = raw(
            p,
            &format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nConnection: close\r\n\r\n"),
        )
        .to_ascii_lowercase();
        for h in [
            "content-security-policy: default-src 'self'",
            "frame-ancestors 'none'",
            "x-frame-options: deny",
            "x-content-type-options: nosniff",
            "referrer-policy: no-referrer",
        ] {
            assert!(resp.contains(h), "{path} lacks {h}: {resp:.400}");
        }
    }
}

#[test]
fn slowloris_connections_are_closed() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    let mut socks: Vec<TcpStream> = (0..50)
        .map(|_| {
            let mut s = TcpStream::connect(("127.0.0.1", p)).unwrap();
            s.write_all(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                .unwrap();
            s
        })
        .collect();
    let t0 = Instant::now();
    // The header timeout is 10 s; give it 6 s more on a loaded machine.
    let mut closed = 0;
    for s in &mut socks {
        let left = Duration::from_secs(16).saturating_sub(t0.elapsed());
        s.set_read_timeout(Some(left.max(Duration::from_millis(10))))
            .unwrap();
        let mut b = [0u8; 256];
        // Closed: end of file, the server's 408, or a reset; still open: the read timed out.
        let timed_out = matches!(&s.read(&mut b), Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut));
        if !timed_out {
            closed += 1;
        }
    }
    assert_eq!(
        closed, 50,
        "only {closed} of 50 half-sent requests were closed"
    );
    assert!(t0.elapsed() >= Duration::from_secs(9), "closed too early?");
    assert_eq!(
        http(p, "GET", "/api/health", None),
        200,
        "the server still serves"
    );
}

#[test]
fn connections_beyond_the_cap_get_503() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    let cap = active_damping::server::MAX_CONNECTIONS;
    let idle: Vec<TcpStream> = (0..cap)
        .map(|_| TcpStream::connect(("127.0.0.1", p)).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let resp = raw(
        p,
        &format!("GET /api/health HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(status_of(&resp), 503, "{resp}");
    assert!(resp.contains("Retry-After"), "{resp}");
    drop(idle);
    let deadline = Instant::now() + Duration::from_secs(5);
    while http(p, "GET", "/api/health", None) != 200 {
        assert!(Instant::now() < deadline, "slots came back");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_history_flood_is_bounded() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    // History of a moving arm first, so each body (≈ 140 kB per second as JSON; at rest the
    // numbers are short) is well over the socket buffers (the server's 256 KiB send buffer,
    // doubled by the kernel, plus the client's): a body that fits in them is handed over at
    // once and frees its slot.
    assert_eq!(
        common::http_body(p, "POST", "/api/motion", None, r#"{"trajectory":"cubic"}"#),
        200
    );
    std::thread::sleep(Duration::from_secs(9));
    let readers: Vec<TcpStream> = (0..12)
        .map(|_| common::slow_reader(p, "/api/history?seconds=90&format=json"))
        .collect();
    std::thread::sleep(Duration::from_secs(2));
    let mut statuses = Vec::new();
    for mut s in readers {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut head = [0u8; 12];
        s.read_exact(&mut head).unwrap();
        statuses.push(status_of(&String::from_utf8_lossy(&head)));
        // Keep the slow ones open (not reading) until all are counted.
        std::mem::forget(s);
    }
    let ok = statuses.iter().filter(|&&c| c == 200).count();
    let busy = statuses.iter().filter(|&&c| c == 429).count();
    assert!(
        ok <= active_damping::server::HISTORY_CONCURRENCY && ok + busy == 12,
        "{statuses:?}"
    );
    assert!(ok >= 1, "{statuses:?}");
    let (s, _) = {
        let r = raw(
            p,
            &format!("GET /api/loop HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nConnection: close\r\n\r\n"),
        );
        (status_of(&r), r)
    };
    assert_eq!(s, 200, "cheap reads still work");
}

/// Issue 21: the stream cap is taken before the upgrade, so a burst cannot overshoot it: with
/// the cap nearly full, 140 upgrades at once (200 in all) admit at most the cap.
#[test]
fn a_burst_of_200_upgrades_admits_at_most_the_cap() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    let cap = active_damping::server::MAX_STREAM_CLIENTS as usize;
    let open = move || {
        let s = TcpStream::connect(("127.0.0.1", p)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s
    };
    let ask = move |s: &mut TcpStream| -> Option<[u8; 12]> {
        write!(
            s,
            "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
        )
        .unwrap();
        let mut buf = [0u8; 12];
        s.read_exact(&mut buf).map(|_| buf).ok()
    };
    // 60 clients one after the other, kept open.
    let mut held: Vec<(Option<[u8; 12]>, TcpStream)> = (0..60)
        .map(|_| {
            let mut s = open();
            (ask(&mut s), s)
        })
        .collect();
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(140));
    let burst: Vec<_> = (0..140)
        .map(|_| {
            let barrier = barrier.clone();
            std::thread::spawn(move || {
                let mut s = open();
                barrier.wait();
                // Keep the socket (and so its slot) until every thread has its answer.
                (ask(&mut s), s)
            })
        })
        .collect();
    held.extend(burst.into_iter().map(|h| h.join().unwrap()));
    let count = |want: &[u8; 12]| {
        held.iter()
            .filter(|(b, _)| b.as_ref() == Some(want))
            .count()
    };
    let (admitted, refused) = (count(b"HTTP/1.1 101"), count(b"HTTP/1.1 503"));
    assert!(admitted <= cap, "{admitted} admitted, cap {cap}");
    assert!(
        admitted >= 60 && admitted + refused == 200,
        "{admitted} + {refused}"
    );
}

/// Issue 21: a Host that is not ASCII is 400 and cannot smuggle a foreign Origin past the
/// check; an HTTP/1.1 request without Host is 400.
#[test]
fn a_non_ascii_or_missing_host_is_400() {
    let srv = spawn_server(&[]);
    let p = srv.port;
    let mut s = TcpStream::connect(("127.0.0.1", p)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(b"PATCH /api/gains HTTP/1.1\r\nHost: \xc3\xa9vil\r\nOrigin: http://evil.example\r\nContent-Type: application/json\r\nContent-Length: 11\r\nConnection: close\r\n\r\n{\"kbd\": 41}")
        .unwrap();
    let mut resp = String::new();
    let _ = s.read_to_string(&mut resp);
    assert_eq!(status_of(&resp), 400, "{resp}");
    assert!(resp.contains("\"field\":\"Host\""), "{resp}");
    let resp = raw(p, "GET /api/health HTTP/1.1\r\nConnection: close\r\n\r\n");
    assert_eq!(status_of(&resp), 400, "{resp}");
    assert_eq!(kbd(p), "40.0", "nothing changed");
}

/// Issue 21: a token with `+`, `/`, `=` and a space: the printed URL carries it
/// percent-encoded, and `?token=` (as the page sends it, `encodeURIComponent`) is decoded
/// before the compare, so the stream, card, CSV and history links work.
#[test]
fn a_token_with_url_special_characters_works_in_links_and_the_stream() {
    let token = "a+b/c= d";
    let srv = spawn_server(&["--token", token]);
    let p = srv.port;
    assert!(
        srv.url.ends_with("?token=a%2Bb%2Fc%3D%20d"),
        "printed URL: {}",
        srv.url
    );
    let query = srv.url.split_once('?').unwrap().1;
    let get = |path: &str| {
        raw(
            p,
            &format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nConnection: close\r\n\r\n"),
        )
    };
    assert_eq!(
        status_of(&get(&format!("/api/history?seconds=1&{query}"))),
        200
    );
    assert_eq!(status_of(&get("/api/history?seconds=1&token=a%2Bb")), 401);
    let resp = raw(
        p,
        &format!(
            "GET /api/stream?{query} HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
        ),
    );
    assert_eq!(status_of(&resp), 101, "{resp}");
}
