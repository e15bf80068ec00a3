//! The run notebook against a real SQLite file in a temp dir (no mocks): the store's round
//! trip, migrations of an existing file, user-only permissions, `simulate --db`, the API's
//! errors, a read-only path at start-up, and the issue's "done when": a live cubic at Kbd 40
//! recorded with its metrics, surviving `kill -9` of the server and a restart, its card, and
//! `apply` restoring its gains.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use active_damping::experiment::Experiment;
use active_damping::notebook::headless::HeadlessRecorder;
use active_damping::notebook::{self, ListQuery, Store, migrations};
use active_damping::server::{self, ServerOptions};
use serde_json::{Value, json};

mod common;

fn headless(kbd: f64, duration: f64) -> (notebook::RunRecord, notebook::Trace) {
    let exp = Experiment {
        duration,
        settings: active_damping::settings::Settings::default()
            .with_number("kbd", kbd)
            .unwrap(),
        ..Default::default()
    };
    let mut rec = HeadlessRecorder::new(&exp);
    let report = exp.run(|s| rec.push(s));
    rec.finish(&report)
}

#[cfg(unix)]
fn mode(p: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).unwrap().permissions().mode() & 0o777
}

#[test]
fn store_round_trip_sort_filter_annotate_delete_and_permissions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/notebook.sqlite");
    let mut store = Store::open(&path).unwrap();
    #[cfg(unix)]
    {
        assert_eq!(mode(&path), 0o600, "the database file is user-only");
        assert_eq!(
            mode(path.parent().unwrap()),
            0o700,
            "so is the directory it made"
        );
    }
    let mut ids = Vec::new();
    for kbd in [20.0, 40.0, 80.0] {
        let (r, t) = headless(kbd, 6.0);
        ids.push(store.insert(&r, &t).unwrap());
    }
    #[cfg(unix)]
    assert_eq!(
        mode(&path.with_extension("sqlite-wal")),
        0o600,
        "and its WAL"
    );
    let (r, t) = headless(40.0, 6.0);
    let back = store.get(ids[1], true).unwrap().unwrap();
    assert_eq!(back.record.settings, r.settings);
    assert_eq!(back.record.live, r.live, "metrics round-trip exactly");
    assert_eq!(back.record.twin, r.twin);
    assert_eq!(
        back.trace.unwrap().to_blob(),
        t.to_blob(),
        "traces bit for bit"
    );
    assert!(store.get(999, false).unwrap().is_none());

    // Newest first by default; any metric sorts; pages.
    let page = store.list(&ListQuery::default()).unwrap();
    assert_eq!(page.total, 3);
    assert_eq!(
        page.runs.iter().map(|r| r.id).collect::<Vec<_>>(),
        [ids[2], ids[1], ids[0]]
    );
    let by_peak = ListQuery {
        sort: notebook::sort_of("live.peak_base_excursion_m", false).unwrap(),
        ..Default::default()
    };
    let peaks: Vec<f64> = store
        .list(&by_peak)
        .unwrap()
        .runs
        .iter()
        .map(|r| r.record.live.peak_base_excursion_m)
        .collect();
    assert!(peaks.windows(2).all(|w| w[0] <= w[1]), "{peaks:?}");
    let by_kbd = ListQuery {
        sort: notebook::sort_of("settings.kbd", true).unwrap(),
        limit: 2,
        offset: 1,
        ..Default::default()
    };
    let kbds: Vec<f64> = store
        .list(&by_kbd)
        .unwrap()
        .runs
        .iter()
        .map(|r| r.record.settings.gains.kbd)
        .collect();
    assert_eq!(kbds, [40.0, 20.0]);
    assert!(notebook::sort_of("live; DROP TABLE runs", true).is_none());
    assert!(notebook::sort_keys().contains(&"settings.kp[1]".to_string()));

    // Note and tags; the tag filter.
    let tags = vec!["best".to_string(), "paper".to_string()];
    let a = store
        .annotate(ids[1], Some("the paper's 40 %"), Some(&tags))
        .unwrap()
        .unwrap();
    assert_eq!(
        (a.note.as_str(), a.tags.clone()),
        ("the paper's 40 %", tags)
    );
    let tagged = store
        .list(&ListQuery {
            tag: Some("paper".into()),
            ..Default::default()
        })
        .unwrap();
    assert_eq!(
        tagged.runs.iter().map(|r| r.id).collect::<Vec<_>>(),
        [ids[1]]
    );
    let circles = store
        .list(&ListQuery {
            trajectory: Some(active_damping::control::TrajectoryKind::Circle),
            ..Default::default()
        })
        .unwrap();
    assert_eq!(circles.total, 0);
    assert!(store.annotate(999, Some("x"), None).unwrap().is_none());

    assert!(store.delete(ids[0]).unwrap());
    assert!(!store.delete(ids[0]).unwrap());
    assert_eq!(store.list(&ListQuery::default()).unwrap().total, 2);
    let traces: i64 = store
        .connection()
        .query_row("SELECT COUNT(*) FROM run_traces", [], |r| r.get(0))
        .unwrap();
    assert_eq!(traces, 2, "a deleted run takes its trace along");
    assert_eq!(store.integrity_check().unwrap(), "ok");

    // Reopening finds everything.
    drop(store);
    let store = Store::open(&path).unwrap();
    assert_eq!(store.list(&ListQuery::default()).unwrap().total, 2);
}

#[test]
fn migrations_upgrade_an_existing_older_file_and_refuse_a_newer_one() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v1.sqlite");
    let (r, _) = headless(40.0, 3.0);
    {
        let mut c = rusqlite::Connection::open(&path).unwrap();
        migrations::first(1).to_latest(&mut c).unwrap();
        c.execute(
            "INSERT INTO runs (started_at, source, motion, record, note) VALUES (?1, 'simulate', 'cubic', ?2, 'old')",
            rusqlite::params![r.started_at, serde_json::to_string(&r).unwrap()],
        )
        .unwrap();
        let v: i64 = c
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .unwrap();
        assert_eq!(v, 1);
    }
    let store = Store::open(&path).unwrap();
    let v: i64 = store
        .connection()
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(v as usize, migrations::latest_version());
    let index: i64 = store
        .connection()
        .query_row(
            "SELECT COUNT(*) FROM sqlite_master WHERE type = 'index' AND name = 'runs_motion_started_at'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(index, 1);
    let page = store.list(&ListQuery::default()).unwrap();
    assert_eq!(page.total, 1);
    assert_eq!(page.runs[0].note, "old");
    assert_eq!(page.runs[0].record, r);
    drop(store);

    // A file from a newer program is refused with a clear error, not touched.
    {
        let c = rusqlite::Connection::open(&path).unwrap();
        c.pragma_update(None, "user_version", 99).unwrap();
    }
    let e = Store::open(&path)
        .err()
        .expect("a newer schema is refused")
        .to_string();
    assert!(e.contains("schema"), "{e}");
}

#[test]
fn a_path_the_server_cannot_write_is_one_clear_error_at_start_up() {
    let dir = tempfile::tempdir().unwrap();
    // As root permission bits do not apply; sysfs refuses new files even to root.
    // SAFETY: geteuid has no preconditions and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    let path = if root {
        std::path::PathBuf::from("/sys/active-damping-test/notebook.sqlite")
    } else {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o500)).unwrap();
        ro.join("notebook.sqlite")
    };
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args(["serve", "--port", "0", "--rerun", "off", "--db"])
        .arg(&path)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("run notebook") && stderr.contains(&path.display().to_string()),
        "{stderr}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        !stdout.contains("Dashboard:"),
        "it does not start serving: {stdout}"
    );
    assert!(t0.elapsed() < Duration::from_secs(20));
    if !root {
        // An existing file made read-only.
        let f = dir.path().join("ro-file.sqlite");
        drop(Store::open(&f).unwrap());
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o400)).unwrap();
        let e = Store::open(&f).err().unwrap().to_string();
        assert!(e.contains("read-only"), "{e}");
    }
}

#[test]
fn simulate_db_records_the_headless_run_the_same_way() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nb.sqlite");
    let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args(["simulate", "--kbd", "40", "--db"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    let store = Store::open(&path).unwrap();
    let page = store.list(&ListQuery::default()).unwrap();
    assert_eq!(page.total, 1);
    let run = store.get(page.runs[0].id, true).unwrap().unwrap();
    let r = &run.record;
    assert_eq!(r.source, notebook::Source::Simulate);
    assert_eq!(
        Some(r.live.settling_time_s.unwrap()),
        report["settling_time_s"].as_f64(),
        "the notebook has the numbers simulate printed"
    );
    assert!((r.live.settling_time_s.unwrap() - 13.66).abs() < 0.02);
    assert!(
        (r.twin.settling_time_s.unwrap() - 22.54).abs() < 0.02,
        "the twin is Kbd's damping off"
    );
    assert!((r.improvement_pct.settling_time.unwrap() - 39.4).abs() < 0.5);
    assert_eq!(run.trace.unwrap().rows.len(), 1501, "30 s at 50 Hz");
}

#[test]
fn sweep_tune_and_compare_db_record_their_studies() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("nb.sqlite");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_active-damping"))
            .args(args)
            .arg("--db")
            .arg(&db)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let lines = run(&["sweep", "--vary", "kbd=0:100:3", "--duration", "4"]);
    let summary: Value = serde_json::from_str(lines.lines().last().unwrap()).unwrap();
    let tuned = run(&[
        "tune",
        "--vary",
        "kbd=0:100:3",
        "--rounds",
        "0",
        "--duration",
        "4",
    ]);
    let tuned: Value = serde_json::from_str(tuned.lines().last().unwrap()).unwrap();
    let compared = run(&[
        "compare",
        "--candidate",
        r#"pd={"damping": false}"#,
        "--candidate",
        r#"lm={"kbd": 40}"#,
        "--runs",
        "0",
        "--motions",
        "cubic@0,0",
        "--duration",
        "4",
    ]);
    let compared: Value = serde_json::from_str(compared.lines().last().unwrap()).unwrap();
    let store = notebook::Store::open(&db).unwrap();
    let (list, total) = store.list_studies(10, 0).unwrap();
    assert_eq!(total, 3);
    let (compare, tune, sweep) = (&list[0], &list[1], &list[2]);
    assert_eq!(compare.record.kind, "compare");
    assert_eq!(
        compare.record.answer, compared,
        "the comparison's line as printed"
    );
    assert_eq!(
        compare.record.runs, 2,
        "two candidates, nominal only, one motion"
    );
    assert!(
        compare.record.request["command"]
            .as_str()
            .unwrap()
            .contains("--candidate")
    );
    // Issue 23: a one-axis sweep is a `sweep`, not a `grid`.
    assert_eq!(
        (tune.record.kind.as_str(), sweep.record.kind.as_str()),
        ("tune", "sweep")
    );
    assert_eq!(sweep.record.answer, summary, "the summary line as printed");
    assert_eq!(tune.record.answer, tuned, "the tuner's line as printed");
    assert!(
        sweep.record.request["command"]
            .as_str()
            .unwrap()
            .contains("kbd=0:100:3")
    );
    assert_eq!(sweep.record.request["settings"]["kbd"], 40.0);
    let full = store.get_study(sweep.id).unwrap().unwrap();
    let rows = full.results.unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 3);
    for (i, r) in rows.as_array().unwrap().iter().enumerate() {
        let line: Value = serde_json::from_str(lines.lines().nth(i).unwrap()).unwrap();
        assert_eq!(r["vary"], line["vary"]);
        assert_eq!(r["settling_time_s"], line["settling_time_s"]);
        assert_eq!(r["stability"], line["stability"]);
    }
}

// ---------------------------------------------------------------- the server

fn start_with(db: Option<&Path>) -> server::Running {
    server::start(ServerOptions {
        db: db.map(Path::to_path_buf),
        ..Default::default()
    })
    .unwrap()
}

/// Issue 21: a motion that ends before its first metrics report (250 ms) is not recorded,
/// and says so: `skipped` in the notebook's status (and `GET /api/runs`), and a `skipped`
/// event; the motion after it is recorded as usual.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_motion_cut_off_before_250_ms_is_counted_as_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nb.sqlite");
    let running = start_with(Some(&path));
    let app = &running.app;
    let motion = Some(r#"{"trajectory":"cubic"}"#);
    let (s, v, _) = common::call(app, "POST", "/api/motion", motion).await;
    assert_eq!(s, 200, "{v}");
    // Straight away (well under 250 ms of motion, however loaded the machine: the loop's
    // time only runs slower), the next one cuts it off.
    let (s, v, _) = common::call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory":"circle"}"#),
    )
    .await;
    assert_eq!(s, 200, "{v}");
    let st = common::eventually(10.0, || async {
        let (_, v, _) = common::call(app, "GET", "/api/notebook", None).await;
        (v["status"]["skipped"] == 1).then_some(v)
    })
    .await
    .expect("the cut-off motion is counted as skipped");
    assert_eq!(st["status"]["recorded"], 0, "{st}");
    let (_, runs, _) = common::call(app, "GET", "/api/runs", None).await;
    assert_eq!(
        (&runs["total"], &runs["notebook"]["skipped"]),
        (&serde_json::json!(0), &serde_json::json!(1)),
        "{runs}"
    );
    running.stop().await.unwrap();
}

#[tokio::test]
async fn api_bad_ids_are_404_json_bad_notes_422_and_no_db_is_404() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nb.sqlite");
    {
        let mut s = Store::open(&path).unwrap();
        let (r, t) = headless(40.0, 4.0);
        s.insert(&r, &t).unwrap();
    }
    let running = start_with(Some(&path));
    let app = &running.app;
    for p in [
        "/api/runs/999",
        "/api/runs/abc",
        "/api/runs/-1",
        "/api/runs/999/card",
        "/api/runs/0/csv",
    ] {
        let (st, v, _) = common::call(app, "GET", p, None).await;
        assert_eq!(st, 404, "{p}");
        assert_eq!(v["field"], "id", "{p}: {v}");
    }
    let (st, _, _) = common::call(app, "POST", "/api/runs/999/apply", None).await;
    assert_eq!(st, 404);
    let (st, _, _) = common::call(app, "DELETE", "/api/runs/999", None).await;
    assert_eq!(st, 404);
    let (st, v, _) = common::call(app, "GET", "/api/runs", None).await;
    assert_eq!(st, 200);
    assert_eq!(v["total"], 1);
    assert_eq!(v["notebook"]["path"], path.display().to_string());
    let id = v["runs"][0]["id"].as_i64().unwrap();
    for (body, field) in [
        (json!({"note": "x".repeat(2001)}), "note"),
        (json!({"note": "bell\u{7}"}), "note"),
        (json!({"tags": ["has space"]}), "tags[0]"),
        (json!({"tags": vec!["a"; 17]}), "tags"),
        (json!({"tags": "a"}), "tags"),
        (json!({"colour": "red"}), "colour"),
    ] {
        let (st, v, _) = common::call(
            app,
            "PATCH",
            &format!("/api/runs/{id}"),
            Some(&body.to_string()),
        )
        .await;
        assert_eq!(st, 422, "{body}");
        assert_eq!(v["field"], field, "{body}: {v}");
    }
    let (st, v, _) = common::call(
        app,
        "PATCH",
        &format!("/api/runs/{id}"),
        Some(r#"{"note":"ok","tags":["b","a","a"]}"#),
    )
    .await;
    assert_eq!(st, 200, "{v}");
    assert_eq!(v["tags"], json!(["a", "b"]));
    for q in [
        "sort=bogus",
        "order=up",
        "limit=0",
        "limit=501",
        "offset=-1",
        "trajectory=line",
        "colour=red",
    ] {
        let (st, v, _) = common::call(app, "GET", &format!("/api/runs?{q}"), None).await;
        assert_eq!(st, 400, "{q}: {v}");
    }
    let (st, v, _) = common::call(
        app,
        "GET",
        "/api/runs?sort=live.settling_time_s&order=asc&tag=a",
        None,
    )
    .await;
    assert_eq!(st, 200, "{v}");
    assert_eq!(v["total"], 1, "{v}");
    let (st, _, csv) = common::call(app, "GET", &format!("/api/runs/{id}/csv"), None).await;
    assert_eq!(st, 200);
    let (comment, data) = csv.split_once('\n').unwrap();
    assert!(
        comment.starts_with(&format!(
            "# active-damping run {id}: cubic (0,0) → (1,1); start_q 0,0; Kbd 40; "
        )),
        "{comment}"
    );
    // Each column with its unit, worded as the history CSV words it (issue 23).
    assert!(
        data.starts_with(
            "t [s],y_b [m],y_b_twin [m],q1 [rad],q2 [rad],q1_d [rad],q2_d [rad],tau1 [N m],tau2 [N m],tip_x [m],tip_y [m]\n"
        ),
        "{data:.200}"
    );
    assert_eq!(data.lines().count(), 1 + 201);
    running.stop().await.unwrap();

    let off = start_with(None);
    for (m, p) in [
        ("GET", "/api/runs"),
        ("GET", "/api/runs/1"),
        ("POST", "/api/runs/1/apply"),
        ("GET", "/api/runs/1/card"),
    ] {
        let (st, v, _) = common::call(&off.app, m, p, None).await;
        assert_eq!(st, 404, "{p}");
        assert_eq!(v["field"], "db", "{p}: {v}");
        assert!(v["error"].as_str().unwrap().contains("--db none"), "{v}");
    }
    off.stop().await.unwrap();
}

/// A GET/POST/PATCH to a spawned server: (status, body).
fn http(port: u16, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut resp = Vec::new();
    let _ = s.read_to_end(&mut resp);
    let resp = String::from_utf8_lossy(&resp).to_string();
    let status = common::status_of(&resp);
    let body = resp
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

fn get_json(port: u16, path: &str) -> Value {
    let (st, body) = http(port, "GET", path, "");
    assert_eq!(st, 200, "GET {path}: {body}");
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("GET {path}: {e}: {body}"))
}

/// The issue's "done when", against the real binary (≈ 30 s: the twin settles 22.5 s in).
#[test]
fn done_when_a_live_cubic_at_kbd_40_is_recorded_survives_kill_9_and_applies() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notebook.sqlite");
    let db = path.to_str().unwrap();
    let mut server = common::spawn_server(&["--db", db, "--kbd", "40"]);
    assert!(
        server
            .lines
            .iter()
            .any(|l| l == &format!("Run notebook: {db}")),
        "{:?}",
        server.lines
    );
    let port = server.port;
    let (st, body) = http(port, "POST", "/api/motion", r#"{"trajectory":"cubic"}"#);
    assert_eq!(st, 200, "{body}");
    let deadline = Instant::now() + Duration::from_secs(60);
    let run = loop {
        let v = get_json(port, "/api/runs");
        if v["total"] == 1 {
            break v["runs"][0].clone();
        }
        assert!(
            Instant::now() < deadline,
            "no run recorded within 60 s: {v}"
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let live = run["live"]["settling_time_s"].as_f64().unwrap();
    let twin = run["twin"]["settling_time_s"].as_f64().unwrap();
    println!(
        "recorded: live {live} s, twin {twin} s, improvement {} %",
        run["improvement_pct"]["settling_time"]
    );
    assert!((live - 13.7).abs() < 0.1, "live settling {live}");
    assert!((twin - 22.5).abs() < 0.1, "twin settling {twin}");
    assert_eq!(run["end"], "settled");
    assert_eq!(run["settings"]["kbd"], 40.0);
    assert_eq!(run["motion"], "cubic");
    let id = run["id"].as_i64().unwrap();

    // The card: one file, the plot, the numbers, the command.
    let (st, card) = http(port, "GET", &format!("/api/runs/{id}/card"), "");
    assert_eq!(st, 200);
    assert!(card.contains("<svg") && card.contains("y_b baseline"));
    assert!(card.contains(&format!("{live:.2}")) && card.contains(&format!("{twin:.2}")));
    assert!(card.contains("active-damping simulate --trajectory cubic"));
    assert!(!card.contains("<script") && !card.contains("src=") && !card.contains("<link"));

    // kill -9 during the next run (the cubic back), then the file is intact.
    let (st, _) = http(port, "POST", "/api/motion", r#"{"trajectory":"cubic"}"#);
    assert_eq!(st, 200);
    std::thread::sleep(Duration::from_millis(1500));
    // SIGKILL: no shutdown code runs.
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    {
        let c = rusqlite::Connection::open(&path).unwrap();
        let ok: String = c
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .unwrap();
        assert_eq!(ok, "ok");
        let n: i64 = c
            .query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0))
            .unwrap();
        let t: i64 = c
            .query_row("SELECT COUNT(*) FROM run_traces", [], |r| r.get(0))
            .unwrap();
        assert_eq!(
            (n, t),
            (1, 1),
            "the interrupted run left nothing half-written"
        );
    }
    let server = common::spawn_server(&["--db", db, "--kbd", "70"]);
    let port = server.port;
    let v = get_json(port, "/api/runs");
    assert_eq!(v["total"], 1, "a restart lists the earlier run: {v}");
    assert_eq!(v["runs"][0]["id"], id);
    assert_eq!(get_json(port, "/api/gains")["kbd"], 70.0);
    let (st, body) = http(port, "POST", &format!("/api/runs/{id}/apply"), "");
    assert_eq!(st, 200, "{body}");
    let g = get_json(port, "/api/gains");
    assert_eq!(g["kbd"], 40.0, "apply restored the run's gains: {g}");
    assert_eq!(g["kp"], run["settings"]["kp"]);
}

#[test]
fn a_run_going_on_at_sigterm_is_recorded_as_shutdown() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nb.sqlite");
    let mut server = common::spawn_server(&["--db", path.to_str().unwrap()]);
    let (st, _) = http(
        server.port,
        "POST",
        "/api/motion",
        r#"{"trajectory":"circle"}"#,
    );
    assert_eq!(st, 200);
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: a signal to our own child process.
    let sent = unsafe { libc::kill(server.child.id() as i32, libc::SIGTERM) };
    assert_eq!(sent, 0);
    let status = server.child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let store = Store::open(&path).unwrap();
    let page = store.list(&ListQuery::default()).unwrap();
    assert_eq!(page.total, 1);
    let r = &page.runs[0].record;
    assert_eq!(r.end, notebook::EndReason::Shutdown);
    assert_eq!(r.motion, active_damping::control::TrajectoryKind::Circle);
    assert!(r.duration_s > 1.0 && r.duration_s < 3.0, "{}", r.duration_s);
}

/// Issue 21: PATCH /api/runs/{id} (a read, then a write) while the notebook thread records a
/// run every ~300 ms: no 5xx ("database is locked" was 1 in 600 with deferred transactions).
#[test]
fn annotating_while_runs_are_recorded_never_fails() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notebook.sqlite");
    let server = common::spawn_server(&["--db", path.to_str().unwrap()]);
    let port = server.port;
    // Two motions: the first is recorded when the second starts.
    for _ in 0..2 {
        let (st, body) = http(port, "POST", "/api/motion", r#"{"trajectory":"cubic"}"#);
        assert_eq!(st, 200, "{body}");
        std::thread::sleep(Duration::from_millis(400));
    }
    let id = common_first_run(port);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let motions = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut n = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let (st, _) = http(port, "POST", "/api/motion", r#"{"trajectory":"cubic"}"#);
                assert_eq!(st, 200);
                n += 1;
                std::thread::sleep(Duration::from_millis(300));
            }
            n
        })
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(8);
    let (mut patches, mut failures) = (0, Vec::new());
    while std::time::Instant::now() < deadline {
        let (st, body) = http(
            port,
            "PATCH",
            &format!("/api/runs/{id}"),
            &format!(r#"{{"note":"n{patches}"}}"#),
        );
        patches += 1;
        if st != 200 {
            failures.push((st, body));
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let motions = motions.join().unwrap();
    let runs = get_json(port, "/api/runs")["total"].as_u64().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {patches} failed: {failures:?}",
        failures.len()
    );
    assert!(
        patches > 100 && motions > 10 && runs > 10,
        "{patches} patches, {motions} motions, {runs} runs"
    );
}

fn common_first_run(port: u16) -> i64 {
    for _ in 0..50 {
        let v = get_json(port, "/api/runs");
        if let Some(id) = v["runs"][0]["id"].as_i64() {
            return id;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("no run recorded");
}

/// Issue 19 item 5, against the real binary (≈ 55 s: two live runs, each until its twin
/// settles): the dashboard's second *cubic* is recorded as the return cubic (1,1) → (0,0) with
/// its start posture, and its card's command — `--start-q 1,1` included — reproduces its
/// settling time within 1 % headless.
#[test]
fn a_live_return_cubic_says_its_direction_and_its_card_reproduces_it_within_1_percent() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notebook.sqlite");
    let server = common::spawn_server(&["--db", path.to_str().unwrap(), "--kbd", "40"]);
    let port = server.port;
    let wait_for = |n: u64| {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let v = get_json(port, "/api/runs?order=asc");
            if v["total"] == n {
                break v["runs"][n as usize - 1].clone();
            }
            assert!(Instant::now() < deadline, "no run {n} within 60 s: {v}");
            std::thread::sleep(Duration::from_millis(500));
        }
    };
    for _ in 0..2 {
        let (st, body) = http(port, "POST", "/api/motion", r#"{"trajectory":"cubic"}"#);
        assert_eq!(st, 200, "{body}");
        let n = get_json(port, "/api/runs")["total"].as_u64().unwrap() + 1;
        wait_for(n);
    }
    let runs = get_json(port, "/api/runs?order=asc");
    let (out, back) = (&runs["runs"][0], &runs["runs"][1]);
    assert_eq!(out["direction"], "cubic (0,0) → (1,1)", "{out}");
    assert_eq!(back["direction"], "cubic (1,1) → (0,0)", "{back}");
    assert_eq!(back["start_q"], json!([1.0, 1.0]));
    assert_eq!(back["end_q"], json!([0.0, 0.0]));
    assert_eq!(back["kind"], "cubic");
    assert_eq!(back["end"], "settled");
    let live = back["live"]["settling_time_s"].as_f64().unwrap();
    let id = back["id"].as_i64().unwrap();

    let (st, card) = http(port, "GET", &format!("/api/runs/{id}/card"), "");
    assert_eq!(st, 200);
    assert!(
        card.contains("cubic (1,1) → (0,0)"),
        "the card names the direction"
    );
    let cmd = card
        .split("<pre><code>")
        .nth(1)
        .and_then(|c| c.split("</code></pre>").next())
        .expect("the card has a command");
    assert!(cmd.contains(" --start-q 1,1 "), "{cmd}");
    let args: Vec<&str> = cmd.split(' ').skip(1).collect();
    let sim = Command::new(env!("CARGO_BIN_EXE_active-damping"))
        .args(&args)
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{cmd}: {}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let report: Value =
        serde_json::from_str(String::from_utf8_lossy(&sim.stdout).lines().last().unwrap()).unwrap();
    let headless = report["settling_time_s"].as_f64().unwrap();
    let off = 100.0 * (headless - live).abs() / live;
    println!("return cubic at Kbd 40: live {live} s, headless {headless} s ({off:.3} % apart)");
    assert!(
        off < 1.0,
        "live {live} s, headless {headless} s: {off:.2} %"
    );
    assert_eq!(report["settings"]["start_q"], json!([1.0, 1.0]));
}
