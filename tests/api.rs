//! HTTP API through `tower::ServiceExt::oneshot` on the real router (with the real loop thread
//! behind it): every endpoint's happy path, and a table of bad inputs that must be rejected
//! with the right status and a JSON error while leaving gains and config unchanged.

mod common;

use axum::http::StatusCode;
use common::{call, eventually, start};
use serde_json::{Value, json};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn happy_paths() {
    let srv = start();
    let app = &srv.app;

    let (s, v, _) = call(app, "GET", "/api/health", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["status"], "ok");

    let (s, v, _) = call(app, "GET", "/api/gains", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(
        v,
        json!({"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true})
    );

    let (s, v, _) = call(app, "PATCH", "/api/gains", Some(r#"{"kbd": 55}"#)).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["kbd"], 55.0);
    assert!(v["seq"].is_u64());
    let (s, v, _) = call(
        app,
        "PUT",
        "/api/gains",
        Some(r#"{"kp":[20,25],"kd":[0.5,0.4],"kbd":10,"damping":false}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let (_, g, _) = call(app, "GET", "/api/gains", None).await;
    assert_eq!(
        g,
        json!({"kp": [20.0, 25.0], "kd": [0.5, 0.4], "kbd": 10.0, "damping": false})
    );
    assert_eq!(v["kp"], g["kp"]);

    let (s, c, _) = call(app, "GET", "/api/config", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(c["tde"], "filtered");
    assert_eq!(c["filter_hz"], 4.0);
    let (s, v, _) = call(
        app,
        "PATCH",
        "/api/config",
        Some(r#"{"h12_arg": "q", "torque_limit": 2.5}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["reset"], false);
    assert_eq!(v["config"]["h12_arg"], "q");
    let (_, v, _) = call(app, "PATCH", "/api/config", Some(r#"{"filter_hz": 8}"#)).await;
    assert_eq!(v["reset"], true, "a filter redesign resets the run");

    let (s, v, _) = call(app, "GET", "/api/limits", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["gains"]["kbd"]["max"], 1000.0);

    let (s, v, _) = call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory":"cubic"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["motion"], "cubic");

    let (s, v, _) = call(app, "POST", "/api/kick", Some(r#"{"impulse_ns": 0.1}"#)).await;
    assert_eq!(s, StatusCode::OK, "{v}");

    let (s, _, _) = call(app, "POST", "/api/pause", None).await;
    assert_eq!(s, StatusCode::OK);
    let state = |v: &Value| v["seq"].as_u64();
    let before = eventually(2.0, || async {
        let (_, v, _) = call(app, "GET", "/api/state", None).await;
        (v["paused"] == true).then(|| state(&v)).flatten()
    })
    .await
    .expect("paused state shows");
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    let (_, v, _) = call(app, "GET", "/api/state", None).await;
    assert_eq!(state(&v), Some(before), "no samples while paused");
    let (s, v, _) = call(app, "POST", "/api/step", Some(r#"{"ticks": 25}"#)).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let after = eventually(2.0, || async {
        let (_, v, _) = call(app, "GET", "/api/state", None).await;
        state(&v).filter(|s| *s == before + 25)
    })
    .await;
    assert_eq!(after, Some(before + 25), "step advances exactly 25 ticks");
    let (s, _, _) = call(app, "POST", "/api/resume", None).await;
    assert_eq!(s, StatusCode::OK);

    let m = eventually(3.0, || async {
        let (_, v, _) = call(app, "GET", "/api/metrics", None).await;
        (v["motion"] == "cubic" && v["live"]["peak_base_excursion_m"].as_f64().unwrap_or(0.0) > 0.0)
            .then_some(v)
    })
    .await
    .expect("metrics of the running cubic");
    assert!(m["twin"]["peak_base_excursion_m"].as_f64().unwrap() > 0.0);
    assert!(m.get("improvement_pct").is_some());

    let (s, v, _) = call(app, "GET", "/api/loop", None).await;
    assert_eq!(s, StatusCode::OK);
    for k in ["rate_hz", "ticks", "overruns", "jitter_us", "dropped"] {
        assert!(v.get(k).is_some(), "loop lacks {k}: {v}");
    }

    let (s, _, csv) = call(app, "GET", "/api/history?seconds=1", None).await;
    assert_eq!(s, StatusCode::OK);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "seq,server_time [s],run,t [s],y_b [m],y_b_dot [m/s],q1 [rad],q2 [rad],q1_dot [rad/s],\
q2_dot [rad/s],tau1 [N m],tau2 [N m],q1_d [rad],q2_d [rad],tip_x [m],tip_y [m],y_b_twin [m]"
    );
    let rows: Vec<&str> = lines.collect();
    assert!(!rows.is_empty() && rows.len() <= 500, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.split(',').count() == 17));

    let (s, v, _) = call(app, "GET", "/api/history?seconds=1&format=json", None).await;
    assert_eq!(s, StatusCode::OK);
    let n = v["n"].as_u64().unwrap();
    assert!(n > 0 && n <= 500);
    assert_eq!(v["cols"]["y_b"].as_array().unwrap().len() as u64, n);
    assert!(v["seq0"].is_u64());

    let (s, v, _) = call(app, "GET", "/api/rerun", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["mode"], "off");

    let (s, v, _) = call(app, "GET", "/api/openapi.json", None).await;
    assert_eq!(s, StatusCode::OK);
    assert!(v["openapi"].as_str().unwrap().starts_with("3."));
    for p in [
        "/api/gains",
        "/api/config",
        "/api/motion",
        "/api/history",
        "/api/stream",
        "/api/loop",
        "/api/edges",
    ] {
        assert!(v["paths"].get(p).is_some(), "OpenAPI lacks {p}");
    }

    let (s, v, _) = call(app, "POST", "/api/reset", None).await;
    assert_eq!(s, StatusCode::OK, "{v}");

    let (s, _, html) = call(app, "GET", "/", None).await;
    assert_eq!(s, StatusCode::OK);
    assert!(html.contains("<html"), "the dashboard is served at /");
    let (s, _, _) = call(app, "GET", "/../Cargo.toml", None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    let (s, _, _) = call(app, "GET", "/%2e%2e/src/main.rs", None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_inputs_are_rejected_and_change_nothing() {
    let srv = start();
    let app = &srv.app;
    let (_, gains0, _) = call(app, "GET", "/api/gains", None).await;
    let (_, config0, _) = call(app, "GET", "/api/config", None).await;
    let huge = format!("{{\"kbd\": 1, \"pad\": \"{}\"}}", "x".repeat(1 << 20));
    let cases: Vec<(&str, &str, String, StatusCode, Option<&str>)> = vec![
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": "fast"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kbd"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": -1}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kbd"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": 1e300}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kbd"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": "NaN"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kbd"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": "Infinity"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kbd"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kp": [30]}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kp"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kp": [30, -2]}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kp[1]"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kd": [0.8, 1e9]}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kd[1]"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"damping": "yes"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("damping"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": 50, "turbo": true}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("turbo"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"[1, 2]"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            None,
        ),
        (
            "PUT",
            "/api/gains",
            r#"{"kbd": 50}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("kp"),
        ),
        (
            "PATCH",
            "/api/gains",
            r#"{"kbd": 50"#.into(),
            StatusCode::BAD_REQUEST,
            None,
        ),
        (
            "PATCH",
            "/api/gains",
            "not json".into(),
            StatusCode::BAD_REQUEST,
            None,
        ),
        (
            "PATCH",
            "/api/gains",
            huge.clone(),
            StatusCode::PAYLOAD_TOO_LARGE,
            None,
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"tde": "magic"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("tde"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"damping_sign": 1}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("damping_sign"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"filter_order": 2.5}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("filter_order"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"filter_order": 99}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("filter_order"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"filter_hz": 0}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("filter_hz"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"mhat": [0.028, 0]}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("mhat[1]"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"torque_limit": -3}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("torque_limit"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"base_mass": 1e12}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("base_mass"),
        ),
        (
            "PATCH",
            "/api/config",
            r#"{"filter_hz": 8, "bogus": 1}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("bogus"),
        ),
        (
            "PATCH",
            "/api/config",
            huge,
            StatusCode::PAYLOAD_TOO_LARGE,
            None,
        ),
        (
            "POST",
            "/api/motion",
            r#"{"trajectory": "square"}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("trajectory"),
        ),
        (
            "POST",
            "/api/motion",
            r#"{}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("trajectory"),
        ),
        (
            "POST",
            "/api/kick",
            r#"{"impulse_ns": 100}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("impulse_ns"),
        ),
        (
            "POST",
            "/api/step",
            r#"{"ticks": 10}"#.into(),
            StatusCode::CONFLICT,
            None,
        ),
        (
            "POST",
            "/api/step",
            r#"{"ticks": 0}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("ticks"),
        ),
        (
            "POST",
            "/api/reset",
            r#"{"hard": true}"#.into(),
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("hard"),
        ),
        (
            "GET",
            "/api/history?seconds=abc",
            String::new(),
            StatusCode::BAD_REQUEST,
            Some("seconds"),
        ),
        (
            "GET",
            "/api/history?seconds=1000",
            String::new(),
            StatusCode::BAD_REQUEST,
            Some("seconds"),
        ),
        (
            "GET",
            "/api/nope",
            String::new(),
            StatusCode::BAD_REQUEST,
            None,
        ),
    ];
    for (method, path, body, status, field) in cases {
        let b = (!body.is_empty()).then_some(body.as_str());
        let (s, v, text) = call(app, method, path, b).await;
        let shown = &text[..text.len().min(200)];
        assert_eq!(
            s,
            status,
            "{method} {path} {}: {shown}",
            &body[..body.len().min(60)]
        );
        assert!(
            v.get("error").is_some_and(|e| e.is_string()),
            "{method} {path}: no JSON error: {shown}"
        );
        if let Some(f) = field {
            assert_eq!(v["field"], f, "{method} {path} {body:.60}: {shown}");
            assert!(
                v["allowed"].is_string(),
                "{method} {path}: no allowed range: {shown}"
            );
        }
        let (_, g, _) = call(app, "GET", "/api/gains", None).await;
        let (_, c, _) = call(app, "GET", "/api/config", None).await;
        assert_eq!(g, gains0, "{method} {path} changed the gains");
        assert_eq!(c, config0, "{method} {path} changed the config");
    }
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cross_origin_mutations_are_refused() {
    let srv = start();
    let req = axum::http::Request::builder()
        .method("POST")
        .uri("/api/reset")
        .header("host", "127.0.0.1:8080")
        .header("origin", "http://evil.example")
        .body(axum::body::Body::empty())
        .unwrap();
    let (s, v, _) = common::call_req(&srv.app, req).await;
    assert_eq!(s, StatusCode::FORBIDDEN, "{v}");
    let req = axum::http::Request::builder()
        .method("PATCH")
        .uri("/api/gains")
        .header("host", "127.0.0.1:8080")
        .header("origin", "http://127.0.0.1:8080")
        .body(axum::body::Body::from(r#"{"kbd": 41}"#))
        .unwrap();
    let (s, _, _) = common::call_req(&srv.app, req).await;
    assert_eq!(s, StatusCode::OK);
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn empty_patches_are_refused_and_argumentless_commands_take_null() {
    let srv = start();
    let app = &srv.app;
    for path in ["/api/gains", "/api/config"] {
        for body in [None, Some("{}"), Some("  ")] {
            let (s, v, text) = call(app, "PATCH", path, body).await;
            assert_eq!(
                s,
                StatusCode::UNPROCESSABLE_ENTITY,
                "PATCH {path} {body:?}: {text}"
            );
            assert!(
                v["error"]
                    .as_str()
                    .is_some_and(|e| e.contains("at least one")),
                "{text}"
            );
            assert!(v["allowed"].is_string(), "{text}");
        }
    }
    // JSON Schema's `integer` includes 5.0; the server takes it as 5 (a fraction stays 422).
    let (s, v, text) = call(
        app,
        "PATCH",
        "/api/config",
        Some(r#"{"filter_order": 5.0}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{text}");
    assert_eq!(v["config"]["filter_order"], 5, "{text}");
    for path in ["/api/pause", "/api/resume", "/api/reset"] {
        let (s, _, text) = call(app, "POST", path, Some("null")).await;
        assert_eq!(s, StatusCode::OK, "POST {path} null: {text}");
        let (s, _, text) = call(app, "POST", path, Some("[]")).await;
        assert_eq!(
            s,
            StatusCode::UNPROCESSABLE_ENTITY,
            "POST {path} []: {text}"
        );
    }
    srv.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn openapi_documents_ranges_enums_and_error_statuses() {
    let srv = start();
    let (s, doc, _) = call(&srv.app, "GET", "/api/openapi.json", None).await;
    assert_eq!(s, StatusCode::OK);
    let schemas = &doc["components"]["schemas"];
    let ticks = &schemas["StepBody"]["properties"]["ticks"];
    assert_eq!(
        (ticks["minimum"].as_f64(), ticks["maximum"].as_f64()),
        (Some(1.0), Some(5000.0))
    );
    let impulse = &schemas["KickBody"]["properties"]["impulse_ns"];
    assert_eq!(
        (impulse["minimum"].as_f64(), impulse["maximum"].as_f64()),
        (Some(-5.0), Some(5.0))
    );
    // The trajectory is the derived `TrajectoryKind` enum (a `$ref`, or inline).
    let trajectory = &schemas["MotionBody"]["properties"]["trajectory"];
    let trajectory = match trajectory["$ref"].as_str() {
        Some(r) => &schemas[r.rsplit('/').next().unwrap()],
        None => trajectory,
    };
    assert_eq!(trajectory["enum"], json!(["cubic", "circle"]));
    let history = doc["paths"]["/api/history"]["get"]["parameters"]
        .as_array()
        .unwrap();
    let format = history.iter().find(|p| p["name"] == "format").unwrap();
    assert_eq!(format["schema"]["enum"], json!(["csv", "json"]));
    let seconds = history.iter().find(|p| p["name"] == "seconds").unwrap();
    assert_eq!(seconds["schema"]["exclusiveMinimum"].as_f64(), Some(0.0));
    assert_eq!(seconds["schema"]["maximum"].as_f64(), Some(90.0));
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let responses = op["responses"].as_object().unwrap();
            let mut want = vec!["413"];
            if path != "/api/stream" {
                want.push("408");
            }
            if method != "get" {
                want.extend(["400", "401", "403", "422"]);
            }
            for code in want {
                assert!(responses.contains_key(code), "{method} {path} lacks {code}");
            }
            for (code, r) in responses {
                if code.starts_with('4') || code.starts_with('5') {
                    let content = r["content"].as_object().unwrap();
                    assert!(
                        content.contains_key("application/json")
                            || (path == "/api/stream" && code == "400"),
                        "{method} {path} {code} has no JSON error body"
                    );
                }
            }
        }
    }
    for path in ["/api/motion", "/api/step", "/api/kick", "/api/reset"] {
        assert!(
            doc["paths"][path]["post"]["responses"]["503"].is_object(),
            "{path} can answer 503"
        );
    }
    srv.stop().await.unwrap();
}

/// A kick starts a comparison like a motion: the metrics say `run: "kick"` from the kick's time,
/// with the twin started from the live state (both runs see the same impulse).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_kick_starts_a_comparison() {
    let srv = start();
    let app = &srv.app;
    let (s, _, _) = call(app, "POST", "/api/kick", Some(r#"{"impulse_ns": 0.2}"#)).await;
    assert_eq!(s, StatusCode::OK);
    let m = eventually(3.0, || async {
        let (_, m, _) = call(app, "GET", "/api/metrics", None).await;
        (m["run"] == "kick" && m["t_run_s"].as_f64().is_some_and(|t| t > 0.5)).then_some(m)
    })
    .await
    .expect("metrics of the kick");
    assert!(m["motion"].is_null(), "{m}");
    let t0 = m["run_start_t"].as_f64().unwrap();
    assert!(t0 >= 0.0, "{m}");
    let (live, twin) = (&m["live"], &m["twin"]);
    let peak = |r: &Value| r["peak_base_excursion_m"].as_f64().unwrap();
    // 0.2 N s on the base: a few mm, the same first swing for both (damping acts after it)
    assert!(peak(live) > 1e-3 && peak(twin) > 1e-3, "{m}");
    assert!((peak(live) - peak(twin)).abs() < 0.5 * peak(twin), "{m}");
    assert_eq!(live["status"], "running", "{m}");
}
