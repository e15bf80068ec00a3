//! Real-browser checks of the embedded dashboard: starts the server binary, then runs the
//! headless-Chromium scripts in `tests/browser/` (node + playwright-core) against it.
//!
//! Prerequisites: `/usr/bin/chromium`, `node` (≥ 20) on PATH, and `npm ci` in `tests/browser`.
//! When one is missing the tests print `SKIPPING browser tests: …` and pass, except under CI
//! (`CI` set and non-empty), where a missing prerequisite fails the test.
//! Screenshots go to `target/browser-shots/`.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

const CHROMIUM: &str = "/usr/bin/chromium";
/// Longest a node script may run before it is killed (the scripts have their own budgets: 130 s for the dashboard and truth checks, 110 s for the Rerun viewer; the edges check runs a tune and a sweep after its scan).
const NODE_TIMEOUT: Duration = Duration::from_secs(300);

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

/// This test's turn (the browser tests take turns), if the prerequisites are there; `None`:
/// skip (see [`prerequisites_or_skip`]).
fn turn(test: &str) -> Option<std::sync::MutexGuard<'static, ()>> {
    let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    prerequisites_or_skip(test).then_some(turn)
}

/// Runs `tests/browser/<script> <url> <screenshot dir>` and asserts it passed, showing its
/// output (with `cargo test -- --nocapture`, and in the failure message).
fn run_script(script: &str, url: &str) {
    let out_dir = shots_dir();
    std::fs::create_dir_all(&out_dir).expect("create target/browser-shots");
    let out_dir = out_dir.to_string_lossy().into_owned();
    let path = format!("tests/browser/{script}");
    let run = run_node(&path, &[url, &out_dir]);
    println!("{}", run.stdout);
    assert!(
        run.success,
        "{path} failed ({}, after {:.1} s) against {url}\n--- node stdout ---\n{}\n--- node stderr ---\n{}\n(screenshots in {out_dir})",
        run.status,
        run.elapsed.as_secs_f64(),
        run.stdout,
        run.stderr,
    );
}

/// Runs `script` against a fresh server (Rerun off), in `test`'s turn.
fn against_a_server(test: &str, script: &str) {
    let Some(_turn) = turn(test) else {
        return;
    };
    let server = common::spawn_server(&["--rerun", "off"]);
    run_script(script, &server.url);
}

#[test]
fn dashboard_in_headless_chromium() {
    against_a_server("dashboard_in_headless_chromium", "dashboard.mjs");
}

/// The dashboard tells the truth and tunes precisely (issue 13): typed input, keyboard burst,
/// drag resolution, kick comparison, the Kp1 = 5 verdict, the chart 30 s in, the shared link.
#[test]
fn dashboard_tells_the_truth() {
    against_a_server("dashboard_tells_the_truth", "truth.mjs");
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
/// draws (software rendering), while a cubic runs. Needs the `rerun` feature (a binary without
/// it refuses `--rerun web`).
#[test]
#[cfg_attr(not(feature = "rerun"), ignore = "needs the `rerun` feature")]
fn rerun_web_viewer_page_loads() {
    let Some(_turn) = turn("rerun_web_viewer_page_loads") else {
        return;
    };
    let (grpc, web) = (free_port().to_string(), free_port().to_string());
    let server = common::spawn_server(&[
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
    run_script("rerun_viewer.mjs", &viewer_url);
}

fn post_motion(port: u16) {
    let status = common::http_body(
        port,
        "POST",
        "/api/motion",
        None,
        r#"{"trajectory":"cubic"}"#,
    );
    assert_eq!(status, 200, "POST /api/motion");
}

/// The Stability panel: predicted ζ, poles that move while Kbd is dragged, an unstable zone
/// that follows M̂, a warning before a motion past the limit (tests/browser/stability.mjs).
#[test]
fn stability_panel_in_headless_chromium() {
    against_a_server("stability_panel_in_headless_chromium", "stability.mjs");
}

/// The run-notebook panel (`tests/browser/runs.mjs`): a server whose notebook (a temp file)
/// already holds three headless runs recorded with `simulate --db`.
#[test]
fn runs_panel_in_headless_chromium() {
    let Some(_turn) = turn("runs_panel_in_headless_chromium") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("notebook.sqlite");
    for kbd in ["20", "40", "80"] {
        let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
            .args(["simulate", "--kbd", kbd, "--db"])
            .arg(&db)
            .output()
            .expect("simulate runs");
        assert!(
            out.status.success(),
            "simulate --db: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let server = common::spawn_server(&["--rerun", "off", "--db", db.to_str().unwrap()]);
    run_script("runs.mjs", &server.url);
}

/// The Sweep & tune panel (`tests/browser/sweeps.mjs`): a rejected range, a 1-D Kbd sweep with
/// its limit line and apply, a Kbd × Kp1 heatmap, a Monte Carlo histogram, the tuner's answer,
/// and the panel at 420 px. Jobs run on the server's low-priority pool (two threads here).
#[test]
fn sweeps_panel_in_headless_chromium() {
    let Some(_turn) = turn("sweeps_panel_in_headless_chromium") else {
        return;
    };
    let server = common::spawn_server(&["--rerun", "off", "--db", "none", "--sweep-threads", "2"]);
    run_script("sweeps.mjs", &server.url);
}

/// The Compare controllers panel (`tests/browser/compare.mjs`): a bad plants count, progress
/// and Cancel, a small comparison's table of the five candidates with the best mark and each
/// row's command, and the panel at 420 px.
#[test]
fn compare_panel_in_headless_chromium() {
    let Some(_turn) = turn("compare_panel_in_headless_chromium") else {
        return;
    };
    let server = common::spawn_server(&["--rerun", "off", "--db", "none", "--sweep-threads", "2"]);
    run_script("compare.mjs", &server.url);
}

/// Every numeric field validates, every number reads well (`tests/browser/inputs.mjs`): bad
/// values typed into each field show an error and send nothing, a garbage link shows a message,
/// the link's prompt is in the window, and at 420 px the verdict comes early and no card overflows.
#[test]
fn inputs_validate_in_headless_chromium() {
    against_a_server("inputs_validate_in_headless_chromium", "inputs.mjs");
}

/// The simulated Kbd edge on the dashboard (`tests/browser/edges.mjs`, issue 19): at (1,1)
/// with Kbd 90 the pre-motion warning names the return cubic's limit cycle in simulation.
#[test]
fn simulated_edge_warning_in_headless_chromium() {
    let Some(_turn) = turn("simulated_edge_warning_in_headless_chromium") else {
        return;
    };
    let server = common::spawn_server(&["--rerun", "off", "--edges", "on"]);
    run_script("edges.mjs", &server.url);
}
