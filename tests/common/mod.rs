//! Helpers shared by the server tests: a started server core, one-shot requests through the
//! router, the server binary as a child process, and raw HTTP/1.1 requests to it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use active_damping::server::{self, Running, ServerOptions};
use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

/// Starts the loop, hub and router with Rerun off.
pub fn start() -> Running {
    server::start(ServerOptions::default()).expect("server core starts")
}

/// One request through the router; the body is parsed as JSON when it is JSON.
pub async fn call(
    app: &Router,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> (StatusCode, Value, String) {
    let mut req = Request::builder().method(method).uri(path);
    if body.is_some() {
        req = req.header("content-type", "application/json");
    }
    let req = req
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .unwrap();
    call_req(app, req).await
}

/// Sends a prepared request.
pub async fn call_req(app: &Router, req: Request<Body>) -> (StatusCode, Value, String) {
    let res = app.clone().oneshot(req).await.expect("router answers");
    let status = res.status();
    let bytes = axum::body::to_bytes(res.into_body(), 64 << 20)
        .await
        .unwrap();
    let text = String::from_utf8_lossy(&bytes).to_string();
    let json = serde_json::from_str(&text).unwrap_or(Value::Null);
    (status, json, text)
}

/// Polls `f` every 20 ms until it returns `Some`, for at most `secs`.
pub async fn eventually<T, F, Fut>(secs: f64, mut f: F) -> Option<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    while tokio::time::Instant::now() < deadline {
        if let Some(v) = f().await {
            return Some(v);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    None
}

/// Longest the server may take to print its `Dashboard:` line.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// The server binary as a child process; killed and reaped on drop, also when a test panics.
pub struct Server {
    /// The child process.
    pub child: Child,
    /// Its HTTP port.
    pub port: u16,
    /// The `Dashboard: …` line it printed.
    pub first_line: String,
    /// The dashboard URL (`http://127.0.0.1:PORT/`, with `?token=…` if it printed one).
    pub url: String,
    /// Every stdout line up to and including the `Dashboard:` line (e.g. `Rerun web viewer: …`).
    pub lines: Vec<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `active-damping serve --port 0 --rerun off --db none ARGS` (a `--rerun` or `--db` in
/// ARGS replaces that default) and waits for its `Dashboard:` line; the one way every test starts the binary.
pub fn spawn_server(args: &[&str]) -> Server {
    spawn_server_with(args, |_| {})
}

/// [`spawn_server`], with `setup` given the command last (e.g. an environment variable, a
/// file for stderr, a resource limit).
pub fn spawn_server_with(args: &[&str], setup: impl FnOnce(&mut Command)) -> Server {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_active-damping"));
    cmd.args(["serve", "--port", "0"])
        .args(if args.contains(&"--rerun") {
            &[][..]
        } else {
            &["--rerun", "off"][..]
        })
        // Tests never write into the user's real notebook: off unless a test names a file.
        // The simulated-edge scan costs seconds of CPU per server: on only where a test asks.
        .args(if args.contains(&"--edges") {
            &[][..]
        } else {
            &["--edges", "off"][..]
        })
        .args(if args.contains(&"--db") {
            &[][..]
        } else {
            &["--db", "none"][..]
        })
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    setup(&mut cmd);
    let mut child = cmd.spawn().expect("server binary starts");
    let stdout = child.stdout.take().expect("piped stdout");
    // Read lines on a thread so a server that prints nothing cannot hang the test, and keep
    // draining afterwards so the child never blocks on a full pipe.
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        let mut out = BufReader::new(stdout);
        loop {
            let mut line = String::new();
            match out.read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    let _ = tx.send(line);
                }
            }
        }
    });
    let mut lines = Vec::new();
    let deadline = std::time::Instant::now() + STARTUP_TIMEOUT;
    let first_line = loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let Ok(line) = rx.recv_timeout(left) else {
            let exited = child.try_wait().ok().flatten();
            let _ = child.kill();
            panic!(
                "the server printed no `Dashboard:` line within {STARTUP_TIMEOUT:?} (exited: {exited:?}); stdout so far: {lines:?}"
            );
        };
        let line = line.trim().to_string();
        lines.push(line.clone());
        if line.starts_with("Dashboard: ") {
            break line;
        }
    };
    let url = first_line["Dashboard: ".len()..].trim().to_string();
    let port = url
        .split("127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split('/').next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {first_line:?}"));
    Server {
        child,
        port,
        first_line,
        url,
        lines,
    }
}

/// A minimal HTTP/1.1 request over a fresh connection; returns the status code.
pub fn http(port: u16, method: &str, path: &str, auth: Option<&str>) -> u16 {
    http_body(port, method, path, auth, "")
}

/// The same with a JSON body.
pub fn http_body(port: u16, method: &str, path: &str, auth: Option<&str>, body: &str) -> u16 {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let auth = auth.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(s, "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}", body.len()).unwrap();
    let mut resp = String::new();
    let _ = s.read_to_string(&mut resp);
    resp.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

/// Sends `request` (a complete HTTP/1.1 request, `\r\n` line ends) on a fresh connection and
/// returns everything the server answered before closing (or 5 s of silence).
pub fn raw(port: u16, request: &str) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut resp = Vec::new();
    let _ = s.read_to_end(&mut resp);
    String::from_utf8_lossy(&resp).to_string()
}

/// [`raw`], as bytes.
pub fn raw_bytes(port: u16, request: &str) -> Vec<u8> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut resp = Vec::new();
    let _ = s.read_to_end(&mut resp);
    resp
}

/// The status code of a raw answer.
pub fn status_of(resp: &str) -> u16 {
    resp.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

/// A client that sends `GET path` to 127.0.0.1:`port` and then reads slowly: its receive buffer
/// is 4 KiB, so a large answer stays stuck in the server's send path until the caller reads.
pub fn slow_reader(port: u16, path: &str) -> TcpStream {
    let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    sock.connect(&std::net::SocketAddr::from(([127, 0, 0, 1], port)).into())
        .unwrap();
    let mut s: TcpStream = sock.into();
    write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n").unwrap();
    s
}
