//! The server against its OpenAPI document: schemathesis (property-based tests generated from
//! `/api/openapi.json`, every check) against the server binary, and a proptest of arbitrary
//! JSON bodies to every mutating endpoint through the router.
//!
//! Prerequisite of the schemathesis test: `schemathesis` on PATH (`.ci/setup.sh` installs the
//! pinned version). When it is missing the test prints `SKIPPING schemathesis: …` and passes,
//! except under CI (`CI` set and non-empty), where it fails.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use axum::http::StatusCode;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestError, TestRunner};
use serde_json::{Map, Value};

mod common;

/// The version `.ci/setup.sh` installs; another one runs with a warning.
const SCHEMATHESIS_VERSION: &str = "4.32.5";
/// Fixed, so a failure reproduces (`st replay` prints the case, the seed is in the output).
const SEED: &str = "1";
/// Cases per operation and phase: about 1000 requests, ~10 s on 2 cores.
const MAX_EXAMPLES: &str = "50";
/// Longest the whole run may take before it is killed.
const TIMEOUT: Duration = Duration::from_secs(180);

fn in_ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
}

/// `Ok(version line)` when `schemathesis --version` runs.
fn schemathesis_version() -> Result<String, String> {
    match Command::new("schemathesis")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) if o.status.success() => Ok(String::from_utf8_lossy(&o.stdout).trim().to_string()),
        Ok(o) => Err(format!("`schemathesis --version` failed: {}", o.status)),
        Err(e) => Err(format!(
            "`schemathesis` is not on PATH ({e}); run .ci/setup.sh"
        )),
    }
}

/// The schemathesis runs take turns (two at once on 2 cores only slow each other down).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn schemathesis_finds_no_failure() {
    schemathesis(&[], &[], "no-token");
}

/// With a token: schemathesis sends it, and its `ignored_auth` check also sends each
/// mutating request without it, which must be answered 401.
#[test]
fn schemathesis_finds_no_failure_with_a_token() {
    schemathesis(
        &["--token", "s3cret"],
        &["--header", "Authorization: Bearer s3cret"],
        "token",
    );
}

/// Runs `schemathesis run … --checks all` against `active-damping serve SERVER_ARGS`.
fn schemathesis(server_args: &[&str], extra_args: &[&str], name: &str) {
    let version = match schemathesis_version() {
        Ok(v) => v,
        Err(why) if in_ci() => panic!("schemathesis is missing under CI: {why}"),
        Err(why) => {
            eprintln!();
            eprintln!("==================================================================");
            eprintln!("SKIPPING schemathesis ({name}): {why}");
            eprintln!("(set CI=1 to make this a failure)");
            eprintln!("==================================================================");
            eprintln!();
            return;
        }
    };
    if !version.contains(SCHEMATHESIS_VERSION) {
        eprintln!("warning: {version}, the pinned version is {SCHEMATHESIS_VERSION}");
    }
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // The run notebook's routes are fuzzed against a real notebook file holding a few runs.
    let db_dir = tempfile::tempdir().unwrap();
    let db = db_dir.path().join("notebook.sqlite");
    for kbd in ["20", "40", "80"] {
        let ok = Command::new(env!("CARGO_BIN_EXE_active-damping"))
            .args(["simulate", "--duration", "3", "--kbd", kbd, "--db"])
            .arg(&db)
            .stdout(Stdio::null())
            .status()
            .unwrap()
            .success();
        assert!(ok, "simulate --db");
    }
    let mut server_args = server_args.to_vec();
    server_args.extend(["--db", db.to_str().unwrap()]);
    let srv = common::spawn_server(&server_args);
    let port = srv.port;

    // `/api/stream` is a WebSocket upgrade: a schema-valid request (the handshake headers the
    // document requires) is answered 101 and the connection turns into a WebSocket, which
    // schemathesis' HTTP client would then reuse for the next request. So it is left out of
    // the fuzzing (tests/server.rs covers the stream) and only its documented refusal of a
    // plain GET is checked here.
    let token = server_args
        .iter()
        .position(|a| *a == "--token")
        .map(|i| server_args[i + 1]);
    assert_eq!(
        common::http(port, "GET", "/api/stream", token),
        400,
        "a plain GET of /api/stream is answered 400, as the document says"
    );

    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("schemathesis")
        .join(name);
    // Its crash cache (replayed first on the next run) starts empty, so every run is the same.
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("output.txt");
    let out = std::fs::File::create(&log).unwrap();
    let url = format!("http://127.0.0.1:{port}/api/openapi.json");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/schemathesis.toml");
    let mut args = vec![
        "--config-file",
        config,
        "run",
        &url,
        "--checks",
        "all",
        "--exclude-path",
        "/api/stream",
        "--seed",
        SEED,
        "--max-examples",
        MAX_EXAMPLES,
        "--generation-database",
        "none",
        "--request-timeout",
        "15",
        "--no-color",
    ];
    args.extend(extra_args);
    let started = Instant::now();
    let mut child = Command::new("schemathesis")
        .args(&args)
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .expect("schemathesis starts");
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if started.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let output = std::fs::read_to_string(&log).unwrap_or_default();
    let command = format!("schemathesis {}", args.join(" "));
    match status {
        Some(s) if s.success() => {
            let summary = output.lines().rev().find(|l| !l.trim().is_empty());
            println!(
                "{command}: {} ({:.1} s)",
                summary
                    .unwrap_or("no output")
                    .trim_matches(|c| c == '=' || c == ' '),
                started.elapsed().as_secs_f64()
            );
        }
        Some(s) => panic!("{command} failed ({s}); its output:\n{output}"),
        None => {
            panic!("{command} did not finish within {TIMEOUT:?}; its output so far:\n{output}")
        }
    }
    drop(srv);
}

/// The fields `path` reads (none for the commands without arguments).
fn own_keys(path: &str) -> Vec<&'static str> {
    use active_damping::settings::{FIELDS, Group};
    let group = |g: Group| -> Vec<&'static str> {
        FIELDS
            .iter()
            .filter(|f| f.group == g)
            .map(|f| f.name)
            .collect()
    };
    match path {
        "/api/gains" => group(Group::Gains),
        "/api/config" => group(Group::Config),
        "/api/motion" => vec!["trajectory"],
        "/api/step" => vec!["ticks"],
        "/api/kick" => vec!["impulse_ns"],
        _ => vec![],
    }
}

/// Field names: mostly those `path` reads, sometimes any endpoint's.
fn known_key(path: &'static str) -> impl Strategy<Value = String> {
    let mut own = own_keys(path);
    own.push("hard");
    let mut all: Vec<&'static str> = active_damping::settings::FIELDS
        .iter()
        .map(|f| f.name)
        .collect();
    all.extend(["trajectory", "ticks", "impulse_ns"]);
    prop_oneof![
        3 => prop::sample::select(own).prop_map(String::from),
        1 => prop::sample::select(all).prop_map(String::from),
    ]
}

fn leaf() -> impl Strategy<Value = Value> {
    let words = [
        "cubic", "circle", "filtered", "raw", "flipped", "paper", "qd", "q", "", "NaN", "Infinity",
        "1",
    ];
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        (-10.0..10.0f64).prop_map(Value::from),
        (0u32..6000).prop_map(Value::from),
        prop::sample::select(vec![
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            -0.0,
            5.0,
            -5.0,
            5.000001,
            1e-4,
            0.5,
        ])
        .prop_map(Value::from),
        any::<f64>().prop_filter_map("finite", |x| x.is_finite().then(|| Value::from(x))),
        prop::sample::select(words.to_vec()).prop_map(Value::from),
        any::<String>().prop_map(Value::from),
    ]
}

fn object_of(
    path: &'static str,
    values: impl Strategy<Value = Value>,
) -> impl Strategy<Value = Value> {
    let key = prop_oneof![3 => known_key(path), 1 => "[a-z_]{0,10}", 1 => any::<String>()];
    prop::collection::vec((key, values), 0..6)
        .prop_map(|kv| Value::Object(kv.into_iter().collect::<Map<_, _>>()))
}

/// A value `key` accepts, or a near miss just outside a range.
fn valid_value(key: String) -> BoxedStrategy<Value> {
    use active_damping::limits::{self, Limit};
    use active_damping::server::protocol::trajectory_names;
    use active_damping::settings::{Domain, field_named};
    let num = |l: Limit| prop_oneof![9 => l.min..=l.max, 1 => Just(l.max * 1.01 + 0.01)];
    let int = |l: Limit| (l.min as i64..=l.max as i64 + 1).prop_map(Value::from);
    match (key.as_str(), field_named(&key).map(|f| f.domain)) {
        ("trajectory", _) => prop::sample::select(trajectory_names())
            .prop_map(Value::from)
            .boxed(),
        ("ticks", _) => int(limits::STEP_TICKS).boxed(),
        ("impulse_ns", _) => num(limits::IMPULSE).prop_map(Value::from).boxed(),
        (_, Some(Domain::Number(l))) => num(l).prop_map(Value::from).boxed(),
        (_, Some(Domain::Integer(l))) => int(l).boxed(),
        (_, Some(Domain::Pair(l))) => prop::collection::vec(num(l).prop_map(Value::from), 2..=2)
            .prop_map(Value::Array)
            .boxed(),
        (_, Some(Domain::OptionalNumber(l))) => prop::option::of(num(l).prop_map(Value::from))
            .prop_map(|v| v.unwrap_or(Value::Null))
            .boxed(),
        (_, Some(Domain::Bool)) => any::<bool>().prop_map(Value::from).boxed(),
        (_, Some(Domain::Choice(options))) => prop::sample::select(options.to_vec())
            .prop_map(Value::from)
            .boxed(),
        (_, None) => leaf().boxed(),
    }
}

/// Objects of the fields `path` reads with values they accept (sometimes a near miss), so
/// that many requests succeed and change the state the next case starts from.
fn plausible(path: &'static str) -> BoxedStrategy<Value> {
    let own = own_keys(path);
    if own.is_empty() {
        return Just(Value::Object(Map::new())).boxed();
    }
    let n = own.len();
    prop::sample::subsequence(own, 1..=n)
        .prop_flat_map(|keys| {
            keys.into_iter()
                .map(|k| (Just(k.to_string()), valid_value(k.to_string())))
                .collect::<Vec<_>>()
        })
        .prop_map(|kv| Value::Object(kv.into_iter().collect::<Map<_, _>>()))
        .boxed()
}

/// Arbitrary JSON: nested objects and arrays of numbers (huge, negative, fractional),
/// strings, bools and null; mostly objects with the endpoints' field names.
fn json_value(path: &'static str) -> impl Strategy<Value = Value> {
    let any_json = leaf().prop_recursive(3, 40, 6, move |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            object_of(path, inner),
        ]
    });
    let pair = prop::collection::vec(leaf(), 2..=2).prop_map(Value::Array);
    prop_oneof![
        3 => object_of(path, prop_oneof![3 => leaf(), 1 => pair, 1 => any_json.clone()]),
        2 => plausible(path),
        1 => any_json,
    ]
}

const MUTATING: [(&str, &str); 9] = [
    ("PUT", "/api/gains"),
    ("PATCH", "/api/gains"),
    ("PATCH", "/api/config"),
    ("POST", "/api/motion"),
    ("POST", "/api/step"),
    ("POST", "/api/kick"),
    ("POST", "/api/reset"),
    ("POST", "/api/pause"),
    ("POST", "/api/resume"),
];

/// Every mutating endpoint answers any JSON body (or none) below 500; a 4xx answer changes
/// neither the gains nor the config, and no endpoint changes the group it does not own.
#[test]
fn arbitrary_bodies_never_500_and_rejections_change_nothing() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let srv = rt.block_on(async { common::start() });
    let app = &srv.app;
    let cases = Config {
        cases: 400,
        failure_persistence: None,
        ..Config::default()
    };
    let strategy = prop::sample::select(MUTATING.to_vec()).prop_flat_map(|(method, path)| {
        (
            Just((method, path)),
            prop::option::weighted(0.95, json_value(path)),
        )
    });
    let accepted = std::cell::Cell::new(0usize);
    let mut runner = TestRunner::new(cases.clone());
    let result = runner.run(&strategy, |((method, path), body)| {
        rt.block_on(async {
            let text = body.as_ref().map(Value::to_string);
            let (_, gains0, _) = common::call(app, "GET", "/api/gains", None).await;
            let (_, config0, _) = common::call(app, "GET", "/api/config", None).await;
            let (status, answer, raw) = common::call(app, method, path, text.as_deref()).await;
            let (_, gains1, _) = common::call(app, "GET", "/api/gains", None).await;
            let (_, config1, _) = common::call(app, "GET", "/api/config", None).await;
            let shown = &raw[..raw.len().min(300)];
            prop_assert!(
                status.as_u16() < 500,
                "{method} {path} answered {status}: {shown}"
            );
            prop_assert!(
                status.is_success() || status.is_client_error(),
                "{method} {path} answered {status}: {shown}"
            );
            if status.is_client_error() {
                prop_assert!(
                    answer["error"].is_string(),
                    "{method} {path} {status} without a JSON error: {shown}"
                );
                prop_assert_eq!(
                    &gains1,
                    &gains0,
                    "{} {} {} changed the gains",
                    method,
                    path,
                    status
                );
                prop_assert_eq!(
                    &config1,
                    &config0,
                    "{} {} {} changed the config",
                    method,
                    path,
                    status
                );
            } else {
                accepted.set(accepted.get() + 1);
                if path != "/api/gains" {
                    prop_assert_eq!(&gains1, &gains0, "{} {} changed the gains", method, path);
                }
                if path != "/api/config" {
                    prop_assert_eq!(&config1, &config0, "{} {} changed the config", method, path);
                }
            }
            if status == StatusCode::OK && path == "/api/gains" {
                let mut shown = answer.clone();
                shown.as_object_mut().map(|o| o.remove("seq"));
                prop_assert_eq!(&shown, &gains1, "the answer is the gains as stored");
            }
            Ok::<(), TestCaseError>(())
        })
    });
    rt.block_on(async { srv.stop().await.unwrap() });
    match result {
        Ok(()) => println!("{} cases, {} answered 2xx", cases.cases, accepted.get()),
        Err(TestError::Fail(why, ((method, path), body))) => panic!(
            "{why}\nminimal failing case: {method} {path} {}",
            body.map_or("(no body)".into(), |b| b.to_string())
        ),
        Err(e) => panic!("{e}"),
    }
}
