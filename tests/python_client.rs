//! A generated Python client against the server binary: `openapi-python-client` builds a
//! client from the served `/api/openapi.json` (no warning allowed, every operationId unique)
//! and `tests/python_client/drive.py` drives the server with its typed models end to end.
//!
//! Prerequisite: `openapi-python-client` on PATH (`.ci/setup.sh` installs the pinned version;
//! the generated client needs the `httpx` and `attrs` it brings). When it is missing the test
//! prints `SKIPPING python client: …` and passes, except under CI (`CI` set and non-empty),
//! where it fails.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;

/// The version `.ci/setup.sh` installs; another one runs with a warning.
const GENERATOR_VERSION: &str = "0.29.1";
/// The generated package's name (a directory under the test's temporary directory).
const PACKAGE: &str = "active_damping_client";
/// Longest the driver may take before it is killed.
const DRIVER_TIMEOUT: Duration = Duration::from_secs(90);

fn in_ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
}

/// `Ok(version line)` when `openapi-python-client --version` runs.
fn generator_version() -> Result<String, String> {
    match Command::new("openapi-python-client")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) if o.status.success() => Ok(String::from_utf8_lossy(&o.stdout).trim().to_string()),
        Ok(o) => Err(format!(
            "`openapi-python-client --version` failed: {}",
            o.status
        )),
        Err(e) => Err(format!(
            "`openapi-python-client` is not on PATH ({e}); run .ci/setup.sh"
        )),
    }
}

/// The body of `GET path` (status 200 asserted).
fn get_body(port: u16, path: &str) -> String {
    let resp = common::raw(
        port,
        &format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(common::status_of(&resp), 200, "GET {path}: {resp}");
    resp.split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string()
}

/// `method path` of every operation, by operationId; more than one entry: a shared id.
fn operation_ids(doc: &Value) -> BTreeMap<String, Vec<String>> {
    let mut ids: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("path item") {
            if let Some(id) = op.get("operationId").and_then(Value::as_str) {
                ids.entry(id.to_string())
                    .or_default()
                    .push(format!("{} {path}", method.to_uppercase()));
            }
        }
    }
    ids
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Runs `cmd` to its end or kills it after `timeout`; `None` when it was killed.
fn run_with_timeout(cmd: &mut Command, timeout: Duration, log: &Path) -> Option<(bool, String)> {
    let out = std::fs::File::create(log).unwrap();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .expect("the driver starts");
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if started.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let output = std::fs::read_to_string(log).unwrap_or_default();
    status.map(|s| (s.success(), output))
}

#[test]
fn a_generated_python_client_drives_the_server_end_to_end() {
    let started = Instant::now();
    let version = match generator_version() {
        Ok(v) => v,
        Err(why) if in_ci() => panic!("openapi-python-client is missing under CI: {why}"),
        Err(why) => {
            eprintln!();
            eprintln!("==================================================================");
            eprintln!("SKIPPING python client: {why}");
            eprintln!("(set CI=1 to make this a failure)");
            eprintln!("==================================================================");
            eprintln!();
            return;
        }
    };
    if !version.contains(GENERATOR_VERSION) {
        eprintln!("warning: {version}, the pinned version is {GENERATOR_VERSION}");
    }

    // Kept after the run (the next one starts it afresh), so a failure can be looked into:
    // the document, the generated package, the driver's log.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("python_client");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("notebook.sqlite");
    let srv = common::spawn_server(&["--db", db.to_str().unwrap()]);
    let port = srv.port;

    // Every problem is collected, so one run names all of them.
    let mut problems: Vec<String> = Vec::new();

    let doc_text = get_body(port, "/api/openapi.json");
    let doc: Value = serde_json::from_str(&doc_text).expect("the document is JSON");
    for (id, ops) in operation_ids(&doc) {
        if ops.len() > 1 {
            problems.push(format!(
                "operationId `{id}` is shared by {} (the generated client keeps one function for them)",
                ops.join(", ")
            ));
        }
    }
    let doc_path = dir.join("openapi.json");
    std::fs::write(&doc_path, &doc_text).unwrap();

    let out_path = dir.join(PACKAGE);
    let generated = Command::new("openapi-python-client")
        .arg("generate")
        .arg("--path")
        .arg(&doc_path)
        .arg("--output-path")
        .arg(&out_path)
        .args(["--meta", "none", "--fail-on-warning"])
        .current_dir(&dir)
        .stdin(Stdio::null())
        .output()
        .expect("openapi-python-client starts");
    let gen_text = text(&generated);
    // It prints what it could not turn into code as warnings (and, with --fail-on-warning,
    // exits non-zero); either one is a gap in the document.
    let warned = gen_text.to_lowercase().contains("warning");
    if !generated.status.success() || warned {
        problems.push(format!(
            "openapi-python-client generate ({}) warned or failed:\n{gen_text}",
            generated.status
        ));
    }

    if out_path.join("client.py").exists() {
        let log = dir.join("drive.log");
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python_client/drive.py");
        let ran = run_with_timeout(
            Command::new("python3")
                .arg(script)
                .arg(format!("http://127.0.0.1:{port}"))
                .arg(&dir)
                .arg(PACKAGE)
                .arg(&doc_path)
                .env("PYTHONDONTWRITEBYTECODE", "1"),
            DRIVER_TIMEOUT,
            &log,
        );
        match ran {
            Some((true, output)) => println!("{output}"),
            Some((false, output)) => problems.push(format!(
                "drive.py failed (generated client and log in {}):\n{output}",
                dir.display()
            )),
            None => problems.push(format!(
                "drive.py did not finish within {DRIVER_TIMEOUT:?}; its output so far:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            )),
        }
    } else {
        problems.push("no client was generated, so none was driven".to_string());
    }
    drop(srv);

    assert!(
        problems.is_empty(),
        "the generated Python client falls short ({} problem(s)):\n\n{}",
        problems.len(),
        problems.join("\n\n")
    );
    println!(
        "generated and drove the Python client in {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
