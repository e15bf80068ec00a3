//! Load benchmark: N WebSocket clients and an HTTP request loop against a running server for T
//! seconds, then the server's `/api/loop` (rate, overruns, jitter, drops) and RSS.
//!
//! `cargo run --release --example load -- [CLIENTS] [SECONDS] [--slow K] [--stalled S]
//! [--url http://127.0.0.1:PORT --pid PID]` starts the server in this process (loop thread +
//! the real `server::run` on 127.0.0.1:0, Rerun off unless `web`) and loads it — or, with
//! `--url`, loads a separate server process (its RSS read from `/proc/PID` with `--pid`), so
//! the load and the server do not share a process. K of the clients read only one frame per
//! second (slow consumers); S more connect and never read (stalled).

use std::time::{Duration, Instant};

use active_damping::server::{self, ServerOptions};
use active_damping::telemetry::{RerunMode, RerunOptions};
use futures_util::StreamExt;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

fn rss_of(status: &str) -> f64 {
    std::fs::read_to_string(status)
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .map(|l| l.to_string())
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|k| k.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

async fn get(addr: std::net::SocketAddr, path: &str, body: Option<&str>) -> String {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = match body {
        Some(b) => format!(
            "PATCH {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{b}",
            b.len()
        ),
        None => format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"),
    };
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out).await;
    out.split("\r\n\r\n").nth(1).unwrap_or("").to_string()
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter("warn,active_damping=info")
        .with_writer(std::io::stderr)
        .init();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let clients: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(20);
    let seconds: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(60);
    let slow: usize = args
        .iter()
        .position(|a| a == "--slow")
        .and_then(|i| args.get(i + 1))
        .and_then(|a| a.parse().ok())
        .unwrap_or(0);
    let rerun_web = args.iter().any(|a| a == "web");
    let mut rerun = RerunOptions::default();
    if rerun_web {
        rerun.mode = RerunMode::Web {
            grpc_port: 19876,
            web_port: 19090,
        };
    }
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let stalled: usize = flag("--stalled").and_then(|a| a.parse().ok()).unwrap_or(0);
    let pid: Option<u32> = flag("--pid").and_then(|a| a.parse().ok());
    let (addr, server) = match flag("--url") {
        Some(url) => {
            let hostport = url
                .trim_start_matches("http://")
                .split('/')
                .next()
                .unwrap_or("")
                .to_string();
            (
                tokio::net::lookup_host(hostport)
                    .await?
                    .next()
                    .expect("an address"),
                None,
            )
        }
        None => {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let addr = listener.local_addr()?;
            let opts = ServerOptions {
                rerun,
                ..Default::default()
            };
            let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
            let task = tokio::spawn(server::run(listener, opts, async move {
                let _ = stop_rx.await;
            }));
            tokio::time::sleep(Duration::from_millis(300)).await;
            (addr, Some((stop_tx, task)))
        }
    };
    let in_process = server.is_some();
    let rss_mb = move || match pid {
        Some(p) => rss_of(&format!("/proc/{p}/status")),
        None if !in_process => f64::NAN,
        None => rss_of("/proc/self/status"),
    };
    println!(
        "load: {clients} stream clients ({slow} slow), {stalled} stalled, HTTP loop, {seconds} s, server {}",
        if in_process {
            if rerun_web {
                "in process, Rerun web"
            } else {
                "in process, Rerun off"
            }
        } else {
            "separate process"
        }
    );
    let rss0 = rss_mb();
    let stop = Instant::now() + Duration::from_secs(seconds);
    let mut tasks = Vec::new();
    for i in 0..clients {
        let is_slow = i < slow;
        tasks.push(tokio::spawn(async move {
            let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/stream"))
                .await
                .expect("connect");
            let (mut frames, mut bytes, mut missed) = (0u64, 0u64, 0u64);
            while Instant::now() < stop {
                if is_slow {
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
                match tokio::time::timeout(Duration::from_secs(2), ws.next()).await {
                    Ok(Some(Ok(m))) => {
                        let t = m.into_text().unwrap_or_default();
                        if let Some(i) = t.find("\"missed\":") {
                            missed += t[i + 9..]
                                .split(',')
                                .next()
                                .and_then(|x| x.parse::<u64>().ok())
                                .unwrap_or(0);
                        }
                        frames += 1;
                        bytes += t.len() as u64;
                    }
                    _ => break,
                }
            }
            (frames, bytes, missed)
        }));
    }
    // Let the streaming clients connect before the stalled ones fill the server's cap.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut stalled_socks = Vec::new();
    let mut refused = 0;
    for _ in 0..stalled {
        let sock = tokio::net::TcpSocket::new_v4()?;
        sock.set_recv_buffer_size(4096)?;
        let tcp = sock.connect(addr).await?;
        // Past the server's stream-client cap the upgrade is refused (503): counted.
        match tokio_tungstenite::client_async(format!("ws://{addr}/api/stream"), tcp).await {
            Ok((ws, _)) => stalled_socks.push(ws),
            Err(_) => refused += 1,
        }
    }
    if refused > 0 {
        println!(
            "stalled clients: {} connected, {refused} refused by the server's cap",
            stalled_socks.len()
        );
    }
    let http = tokio::spawn(async move {
        let mut n = 0u64;
        let mut kbd = 40.0;
        while Instant::now() < stop {
            let _ = get(addr, "/api/state", None).await;
            let _ = get(addr, "/api/metrics", None).await;
            kbd = if kbd > 60.0 { 20.0 } else { kbd + 1.0 };
            let _ = get(addr, "/api/gains", Some(&format!("{{\"kbd\": {kbd}}}"))).await;
            n += 3;
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        n
    });
    let mut rss_mid = 0.0;
    let t0 = Instant::now();
    while Instant::now() < stop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        if t0.elapsed() >= Duration::from_secs(seconds / 2) && rss_mid == 0.0 {
            rss_mid = rss_mb();
        }
    }
    let mut total = (0, 0, 0);
    for t in tasks {
        let (f, b, m) = t.await?;
        total = (total.0 + f, total.1 + b, total.2 + m);
    }
    let requests = http.await?;
    let health = get(addr, "/api/loop", None).await;
    println!("/api/loop: {health}");
    println!(
        "stream: {} frames, {:.1} MB to {clients} clients ({:.0} frames/s per client), {} samples reported missed; HTTP: {requests} requests ({:.0}/s)",
        total.0,
        total.1 as f64 / 1e6,
        total.0 as f64 / clients.max(1) as f64 / seconds as f64,
        total.2,
        requests as f64 / seconds as f64
    );
    println!(
        "RSS ({}): start {rss0:.1} MB, mid {rss_mid:.1} MB, end {:.1} MB",
        if pid.is_some() {
            "server process"
        } else {
            "this process, incl. clients"
        },
        rss_mb()
    );
    drop(stalled_socks);
    if let Some((stop, task)) = server {
        let _ = stop.send(());
        task.await??;
    }
    Ok(())
}
