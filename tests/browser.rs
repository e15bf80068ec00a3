//! Real-browser checks of the embedded dashboard: starts the server binary, then runs the
//! headless-Chromium scripts in `tests/browser/` (node + playwright-core) against it.
//!
//! Prerequisites: `/usr/bin/chromium`, `node` (≥ 20) on PATH, and `npm ci` in `tests/browser`.
//! When one is missing the tests print `SKIPPING browser tests: …` and pass, except under CI
//! (`CI` set and non-empty), where a missing prerequisite fails the test.
//! Screenshots go to `target/browser-shots/`.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const CHROMIUM: &str = "/usr/bin/chromium";
/// Longest a node script may run before it is killed (the scripts have their own ~90 s budget).
const NODE_TIMEOUT: Duration = Duration::from_secs(150);
/// Longest the server may take to print its `Dashboard:` line.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// The browser tests take turns: two Chromiums (one compiling the Rerun viewer's wasm) on a
/// 2-core machine starve each other into timeouts.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn in_ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
}

/// `Ok(())` when Chromium, node and playwright-core are all there, else what is missing.
fn prerequisites() -> Result<(), String> {
    let mut missing = Vec::new();
    if !Path::new(CHROMIUM).exists() {
        missing.push(format!("{CHROMIUM} does not exist"));
    }
    match Command::new("node")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) if o.status.success() => {}
        Ok(o) => missing.push(format!("`node --version` failed: {}", o.status)),
        Err(e) => missing.push(format!("`node` is not on PATH ({e})")),
    }
    let pw = manifest_dir().join("tests/browser/node_modules/playwright-core");
    if !pw.exists() {
        missing.push(format!(
            "{} is missing (run `npm ci` in tests/browser)",
            pw.display()
        ));
    }
    if missing.is_empty() {
        Ok(())
    } else {
        Err(missing.join("; "))
    }
}

/// Panics under CI, otherwise prints a loud skip notice. Returns true when the test should go on.
fn prerequisites_or_skip(test: &str) -> bool {
    match prerequisites() {
        Ok(()) => true,
        Err(why) if in_ci() => panic!("{test}: browser test prerequisites missing under CI: {why}"),
        Err(why) => {
            eprintln!();
            eprintln!("==================================================================");
            eprintln!("SKIPPING browser tests ({test}): {why}");
            eprintln!("(set CI=1 to make this a failure)");
            eprintln!("==================================================================");
            eprintln!();
            false
        }
    }
}

/// The server binary as a child process; killed and reaped on drop, also when a test panics.
struct ServerGuard {
    child: Child,
    /// `http://127.0.0.1:PORT/` (with `?token=…` if the server printed one).
    url: String,
    /// Every stdout line up to and including the `Dashboard:` line (e.g. `Rerun web viewer: …`).
    lines: Vec<String>,
    drain: Option<JoinHandle<()>>,
}

impl Drop for ServerGuard {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(h) = self.drain.take() {
            let _ = h.join();
        }
    }
}

impl ServerGuard {
    /// Starts `active-damping serve --port 0 <extra>` and waits for its `Dashboard: URL` line.
    fn start(extra: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_active-damping"))
            .args(["serve", "--port", "0"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("the server binary starts");
        let stdout = child.stdout.take().expect("piped stdout");
        // Read lines on a thread so a server that prints nothing cannot hang the test.
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let drain = std::thread::spawn(move || {
            let mut out = BufReader::new(stdout);
            loop {
                let mut line = String::new();
                match out.read_line(&mut line) {
                    Ok(0) | Err(_) => break,
                    // Keep draining after the receiver is gone so the child never blocks on a full pipe.
                    Ok(_) => {
                        let _ = tx.send(line);
                    }
                }
            }
        });
        let mut guard = ServerGuard {
            child,
            url: String::new(),
            lines: Vec::new(),
            drain: Some(drain),
        };
        let deadline = Instant::now() + STARTUP_TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = match rx.recv_timeout(left) {
                Ok(l) => l,
                Err(_) => panic!(
                    "the server printed no `Dashboard:` line within {STARTUP_TIMEOUT:?} (exited: {:?}); stdout so far: {:?}",
                    guard.child.try_wait().ok().flatten(),
                    guard.lines
                ),
            };
            let line = line.trim().to_string();
            guard.lines.push(line.clone());
            if let Some(url) = line.strip_prefix("Dashboard: ") {
                guard.url = url.trim().to_string();
                break;
            }
        }
        assert!(
            guard.url.starts_with("http://"),
            "unexpected dashboard URL {:?}",
            guard.url
        );
        guard
    }
}

/// What a finished node script left behind.
struct NodeRun {
    success: bool,
    status: String,
    stdout: String,
    stderr: String,
    elapsed: Duration,
}

/// Runs `node <script> <args…>` in the crate root; kills it after `NODE_TIMEOUT`.
fn run_node(script: &str, args: &[&str]) -> NodeRun {
    let t0 = Instant::now();
    let mut child = Command::new("node")
        .arg(script)
        .args(args)
        .current_dir(manifest_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("node starts");
    let read_all = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = r.read_to_string(&mut s);
            s
        })
    };
    let out = read_all(Box::new(child.stdout.take().expect("piped stdout")));
    let err = read_all(Box::new(child.stderr.take().expect("piped stderr")));
    let mut timed_out = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if t0.elapsed() > NODE_TIMEOUT => {
                timed_out = true;
                let _ = child.kill();
                break child.wait().ok();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(100)),
            Err(_) => break None,
        }
    };
    let stdout = out.join().unwrap_or_default();
    let stderr = err.join().unwrap_or_default();
    NodeRun {
        success: !timed_out && status.is_some_and(|s| s.success()),
        status: if timed_out {
            format!("killed after {NODE_TIMEOUT:?}")
        } else {
            format!("{status:?}")
        },
        stdout,
        stderr,
        elapsed: t0.elapsed(),
    }
}

fn shots_dir() -> PathBuf {
    manifest_dir().join("target/browser-shots")
}

#[test]
fn dashboard_in_headless_chromium() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !prerequisites_or_skip("dashboard_in_headless_chromium") {
        return;
    }
    let server = ServerGuard::start(&["--rerun", "off"]);
    let out_dir = shots_dir();
    std::fs::create_dir_all(&out_dir).expect("create target/browser-shots");
    let out_dir = out_dir.to_string_lossy().into_owned();
    let run = run_node("tests/browser/dashboard.mjs", &[&server.url, &out_dir]);
    // Shown with `cargo test -- --nocapture`, and on failure below.
    println!("{}", run.stdout);
    assert!(
        run.success,
        "tests/browser/dashboard.mjs failed ({}, after {:.1} s) against {}\n--- node stdout ---\n{}\n--- node stderr ---\n{}\n(screenshots in {})",
        run.status,
        run.elapsed.as_secs_f64(),
        server.url,
        run.stdout,
        run.stderr,
        out_dir
    );
    drop(server);
}

/// A free loopback port (bound, then released for the server to take).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The Rerun web viewer served by `serve --rerun web` opens, connects to our gRPC server and
/// draws (software rendering), while a cubic runs.
#[test]
fn rerun_web_viewer_page_loads() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !prerequisites_or_skip("rerun_web_viewer_page_loads") {
        return;
    }
    let (grpc, web) = (free_port().to_string(), free_port().to_string());
    let server = ServerGuard::start(&[
        "--rerun",
        "web",
        "--rerun-grpc-port",
        &grpc,
        "--rerun-web-port",
        &web,
    ]);
    let viewer_url = server
        .lines
        .iter()
        .find_map(|l| l.strip_prefix("Rerun web viewer: "))
        .unwrap_or_else(|| panic!("no `Rerun web viewer:` line in {:?}", server.lines))
        .trim()
        .to_string();
    assert!(
        viewer_url.contains(&format!("127.0.0.1:{grpc}/proxy")),
        "{viewer_url}"
    );
    let port: u16 = server
        .url
        .trim_end_matches('/')
        .rsplit(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    post_motion(port);
    let out_dir = shots_dir();
    std::fs::create_dir_all(&out_dir).expect("create target/browser-shots");
    let out_dir = out_dir.to_string_lossy().into_owned();
    let run = run_node("tests/browser/rerun_viewer.mjs", &[&viewer_url, &out_dir]);
    println!("{}", run.stdout);
    assert!(
        run.success,
        "tests/browser/rerun_viewer.mjs failed ({}, after {:.1} s) against {viewer_url}\n--- node stdout ---\n{}\n--- node stderr ---\n{}",
        run.status,
        run.elapsed.as_secs_f64(),
        run.stdout,
        run.stderr
    );
}

fn post_motion(port: u16) {
    use std::io::Write;
    let body = r#"{"trajectory":"cubic"}"#;
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        s,
        "POST /api/motion HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut resp = String::new();
    let _ = s.read_to_string(&mut resp);
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
}
