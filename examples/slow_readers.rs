//! What slow readers of a large answer cost the server: starts the server binary, runs a
//! 10,000-run grid job (a short duration keeps it cheap), then opens READERS connections that
//! ask for the job's results (`GET /api/sweeps/{id}`, ~6.8 MB) and never read. Prints the
//! server's resident memory (`VmRSS` of /proc/PID/status) before and while they wait, the
//! statuses they got (200 / 429) and how fast `/api/health` answers meanwhile.
//!
//! `cargo run --example slow_readers -- [BINARY] [READERS] [job|study]` (default
//! `target/debug/active-damping`, 60 readers, `job`). Pass an older build as BINARY to compare
//! before and after a change. With `study` the server records into a fresh notebook in the
//! temporary directory and the readers ask for the job's study (`GET /api/studies/{id}`).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The server, killed on drop.
struct Server {
    child: Child,
    port: u16,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start(binary: &str, db: &str) -> anyhow::Result<Server> {
    let mut child = Command::new(binary)
        .args(["serve", "--port", "0", "--rerun", "off", "--db", db])
        .args(["--edges", "off"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()?;
    let mut out = BufReader::new(child.stdout.take().expect("piped"));
    let mut line = String::new();
    let port = loop {
        line.clear();
        if out.read_line(&mut line)? == 0 {
            anyhow::bail!("the server exited before printing its Dashboard: line");
        }
        if let Some(url) = line.trim().strip_prefix("Dashboard: ") {
            break url
                .split("127.0.0.1:")
                .nth(1)
                .and_then(|r| r.split('/').next())
                .and_then(|p| p.parse().ok())
                .ok_or_else(|| anyhow::anyhow!("no port in {url}"))?;
        }
    };
    // Keep draining its stdout so it never blocks on a full pipe.
    std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
    Ok(Server { child, port })
}

/// One request on a fresh connection: status and body.
fn request(port: u16, method: &str, path: &str, body: &str) -> anyhow::Result<(u16, String)> {
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut text = Vec::new();
    s.read_to_end(&mut text)?;
    let text = String::from_utf8_lossy(&text).to_string();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let chunked = head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked");
    Ok((status, if chunked { dechunk(body) } else { body.into() }))
}

/// The data of a chunked body (RFC 9112 §7.1; no trailers).
fn dechunk(mut body: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = body.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        body = rest[n..].strip_prefix("\r\n").unwrap_or(&rest[n..]);
    }
    out
}

/// The server's resident memory [MB].
fn rss_mb(pid: u32) -> anyhow::Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| anyhow::anyhow!("no VmRSS"))?;
    Ok(kb / 1024.0)
}

/// A connection that asks for `path` and, with a 4 KiB receive buffer, never reads.
fn slow_reader(port: u16, path: &str) -> anyhow::Result<TcpStream> {
    let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None)?;
    sock.set_recv_buffer_size(4096)?;
    sock.connect(&std::net::SocketAddr::from(([127, 0, 0, 1], port)).into())?;
    let mut s: TcpStream = sock.into();
    write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n")?;
    Ok(s)
}

fn health_ms(port: u16) -> anyhow::Result<f64> {
    let t0 = Instant::now();
    let (status, _) = request(port, "GET", "/api/health", "")?;
    anyhow::ensure!(status == 200, "/api/health answered {status}");
    Ok(t0.elapsed().as_secs_f64() * 1e3)
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let binary = args
        .next()
        .unwrap_or_else(|| "target/debug/active-damping".into());
    let readers: usize = args.next().map_or(Ok(60), |n| n.parse())?;
    let study = args.next().as_deref() == Some("study");
    let db = std::env::temp_dir().join(format!("slow_readers-{}.sqlite", std::process::id()));
    let _ = std::fs::remove_file(&db);
    let srv = start(
        &binary,
        if study {
            db.to_str().expect("a UTF-8 path")
        } else {
            "none"
        },
    )?;
    let (port, pid) = (srv.port, srv.child.id());

    let job = r#"{"vary": [{"param": "kbd", "from": 0, "to": 150, "steps": 10000}], "duration": 0.01, "trajectory": "cubic"}"#;
    let (status, created) = request(port, "POST", "/api/sweeps", job)?;
    anyhow::ensure!(
        status == 202,
        "POST /api/sweeps answered {status}: {created}"
    );
    let id = serde_json::from_str::<Value>(&created)?["id"]
        .as_u64()
        .ok_or_else(|| anyhow::anyhow!("no id in {created}"))?;
    let path = format!("/api/sweeps/{id}");
    let t0 = Instant::now();
    let (path, size) = loop {
        let (_, body) = request(port, "GET", &path, "")?;
        let v: Value = serde_json::from_str(&body)?;
        if v["status"] != "running" && v["status"] != "queued" {
            anyhow::ensure!(v["status"] == "done", "the job ended {}", v["status"]);
            if !study {
                break (path, body.len());
            }
            let path = format!("/api/studies/{}", v["notebook_id"]);
            let (status, body) = request(port, "GET", &path, "")?;
            anyhow::ensure!(status == 200, "GET {path} answered {status}");
            break (path, body.len());
        }
        anyhow::ensure!(t0.elapsed() < Duration::from_secs(600), "job not done");
        std::thread::sleep(Duration::from_millis(500));
    };
    println!(
        "job {id}: 10000 runs in {:.1} s; GET {path} is {:.2} MB",
        t0.elapsed().as_secs_f64(),
        size as f64 / 1e6
    );
    std::thread::sleep(Duration::from_secs(1));
    let before = rss_mb(pid)?;
    let health_before = health_ms(port)?;

    let conns = (0..readers)
        .map(|_| slow_reader(port, &path))
        .collect::<anyhow::Result<Vec<_>>>()?;
    std::thread::sleep(Duration::from_secs(3));
    let during = rss_mb(pid)?;
    let health_during = health_ms(port)?;
    let mut statuses = std::collections::BTreeMap::<u16, usize>::new();
    for mut s in conns.iter() {
        s.set_read_timeout(Some(Duration::from_secs(5)))?;
        let mut head = [0u8; 12];
        s.read_exact(&mut head)?;
        let code = String::from_utf8_lossy(&head[9..12]).parse().unwrap_or(0);
        *statuses.entry(code).or_default() += 1;
    }
    let peak = rss_mb(pid)?;
    drop(conns);
    std::thread::sleep(Duration::from_secs(2));
    let after = rss_mb(pid)?;

    println!("server VmRSS before the readers: {before:.1} MB");
    println!(
        "with {readers} slow readers (3 s in): {during:.1} MB (+{:.1} MB); {peak:.1} MB once their heads were read",
        during - before
    );
    println!("after they closed: {after:.1} MB");
    println!("statuses: {statuses:?}");
    println!("/api/health: {health_before:.1} ms before, {health_during:.1} ms with the readers");
    drop(srv);
    let _ = std::fs::remove_file(&db);
    for tail in ["-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{tail}", db.display()));
    }
    Ok(())
}
