//! Rerun recordings read back by the real reader (rerun-sdk 0.36.3, `tests/rerun/check_rrd.py`):
//! a headless `simulate --rrd` equals its CSV to 1e-12, and a server in `--rerun save=` mode
//! writes a complete, verifiable file when stopped with SIGTERM. Needs `pip install
//! "rerun-sdk[datafusion]==0.36.3"`; fails without it under CI, skips loudly elsewhere.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn reader_available() -> bool {
    let py = Command::new("python3")
        .args(["-c", "import rerun, datafusion, pandas"])
        .output();
    let cli = Command::new("rerun").arg("--version").output();
    let ok =
        matches!(py, Ok(o) if o.status.success()) && matches!(cli, Ok(o) if o.status.success());
    if !ok {
        let msg = "the Rerun reader is missing: pip install \"rerun-sdk[datafusion]==0.36.3\"";
        if std::env::var_os("CI").is_some_and(|v| !v.is_empty()) {
            panic!("{msg}");
        }
        eprintln!("SKIPPING Rerun read-back tests: {msg}");
    }
    ok
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rerun-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn check(args: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rerun/check_rrd.py");
    let out = Command::new("python3")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "check_rrd.py {args:?} failed:\n{text}"
    );
    eprintln!("{text}");
}

#[test]
fn headless_rrd_matches_the_csv_of_the_same_run() {
    if !reader_available() {
        return;
    }
    let dir = scratch("headless");
    let (rrd, csv) = (dir.join("run.rrd"), dir.join("run.csv"));
    let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args([
            "simulate",
            "--trajectory",
            "circle",
            "--duration",
            "8",
            "--rrd",
        ])
        .arg(&rrd)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    check(&[
        rrd.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--rows",
        "4001",
        "--entities",
        "/base/y_b_dot,/joints/q1,/joints/q2,/joints/q1_desired,/joints/q2_desired,/torque/tau1,/torque/tau2,/tip/deviation,/h12/sigma,/gains/kbd,/gains/kp1",
        "--text",
        "motion start",
    ]);
}

#[cfg(unix)]
#[test]
fn server_save_mode_writes_a_complete_file_on_sigterm() {
    if !reader_available() {
        return;
    }
    let dir = scratch("save");
    let rrd = dir.join("live.rrd");
    let mut srv = common::spawn_server(&["--rerun", &format!("save={}", rrd.display())]);
    let status = common::http_body(
        srv.port,
        "POST",
        "/api/motion",
        None,
        r#"{"trajectory":"cubic"}"#,
    );
    assert_eq!(status, 200);
    std::thread::sleep(Duration::from_millis(2500));
    // SAFETY: signalling our own child.
    unsafe {
        libc::kill(srv.child.id() as i32, libc::SIGTERM);
    }
    let start = Instant::now();
    let status = loop {
        if let Some(st) = srv.child.try_wait().unwrap() {
            break st;
        }
        if start.elapsed() > Duration::from_secs(5) {
            let _ = srv.child.kill();
            panic!("server still running 5 s after SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status:?}");
    // ~2.5 s at 500 Hz plus start-up: at least 2 s worth of samples must be in the file.
    check(&[
        rrd.to_str().unwrap(),
        "--min-rows",
        "1000",
        "--entities",
        "/base/y_b_twin,/loop/jitter_us,/joints/q1",
        "--text",
        "motion start",
    ]);
}
