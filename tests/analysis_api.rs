//! The stability analysis over HTTP and the stream: `GET /api/analysis` follows the applied
//! settings and the hold posture, `POST /api/analysis` analyses a what-if without applying it,
//! bad what-ifs are 422 naming the field, a settings change pushes an `analysis` message, and
//! the dashboard motions' simulated edges are pushed and served by `GET /api/edges`.

mod common;

use std::time::Duration;

use axum::http::StatusCode;
use common::{call, eventually, start};
use futures_util::StreamExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn get_follows_the_settings_and_post_changes_nothing() {
    let srv = start();
    let app = &srv.app;
    // the edge scan is off here: GET /api/edges says so with a null body, not an error
    let (s, e, _) = call(app, "GET", "/api/edges", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(e, json!({"computing": false, "edges": null}));
    let (s, a, _) = call(app, "GET", "/api/analysis", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(a["posture"], json!([0.0, 0.0]), "the home posture");
    assert_eq!(a["stable"], true);
    assert_eq!(a["settings"]["kbd"], 40.0);
    let here = a["kbd_limit"].as_f64().unwrap();
    assert!((80.0..110.0).contains(&here), "{here}");
    assert!(a["locus"].as_array().unwrap().len() > 10);
    assert_eq!(a["base_mode"]["kind"], "base");

    // A what-if: M̂1 +30 % and another posture, applied to nothing.
    let body =
        json!({"settings": {"mhat": [0.0364, 0.005]}, "posture": [1.0, 1.0], "along_paths": false});
    let (s, w, _) = call(app, "POST", "/api/analysis", Some(&body.to_string())).await;
    assert_eq!(s, StatusCode::OK, "{w}");
    assert_eq!(w["posture"], json!([1.0, 1.0]));
    assert_eq!(w["settings"]["mhat"], json!([0.0364, 0.005]));
    assert!(w["kbd_limit_along"].is_null());
    assert_ne!(w["kbd_limit"], a["kbd_limit"]);
    let (_, cfg, _) = call(app, "GET", "/api/config", None).await;
    assert_eq!(
        cfg["mhat"],
        json!([0.028, 0.005]),
        "the what-if applied nothing"
    );

    // Applied, the analysis follows.
    let (s, _, _) = call(app, "PATCH", "/api/config", Some(r#"{"filter_hz": 8}"#)).await;
    assert_eq!(s, StatusCode::OK);
    let (_, b, _) = call(app, "GET", "/api/analysis", None).await;
    assert_eq!(b["settings"]["filter_hz"], 8.0);
    assert!(b["kbd_limit"].as_f64().unwrap() < here - 5.0, "{b}");

    // The hold posture follows the motion: a cubic ends at (1, 1).
    let (s, _, _) = call(
        app,
        "POST",
        "/api/motion",
        Some(r#"{"trajectory": "cubic"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let moved = eventually(5.0, || async {
        let (_, v, _) = call(app, "GET", "/api/analysis", None).await;
        (v["posture"] == json!([1.0, 1.0])).then_some(v)
    })
    .await;
    assert!(moved.is_some(), "posture did not follow the motion");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_what_ifs_are_422_naming_the_field() {
    let srv = start();
    let app = &srv.app;
    let cases: [(&str, &str); 10] = [
        (r#"{"posture": [1.0]}"#, "posture"),
        (r#"{"posture": [1.0, "a"]}"#, "posture"),
        (r#"{"posture": [100.0, 0.0]}"#, "posture"),
        // one turn, as `--start-q` and `analyze --posture` (limits::check_posture)
        (r#"{"posture": [0.0, 3.2]}"#, "posture"),
        (r#"{"locus": {"from": 0, "to": 100, "n": 0}}"#, "locus"),
        (r#"{"locus": {"from": -1, "to": 100, "n": 5}}"#, "locus"),
        (r#"{"locus": "everything"}"#, "locus"),
        (r#"{"settings": {"kbd": 5000}}"#, "kbd"),
        (r#"{"settings": {"nope": 1}}"#, "nope"),
        (r#"{"what": 1}"#, "what"),
    ];
    for (body, field) in cases {
        let (s, v, _) = call(app, "POST", "/api/analysis", Some(body)).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {v}");
        assert_eq!(v["field"], field, "{body}: {v}");
        assert!(v["allowed"].is_string(), "{body}: {v}");
    }
    let (s, _, _) = call(app, "POST", "/api/analysis", Some("{not json")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    let (_, g, _) = call(app, "GET", "/api/gains", None).await;
    assert_eq!(g["kbd"], 40.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_settings_change_pushes_an_analysis_message() {
    let srv = start();
    let mut ws = stream_of(&srv.app).await;
    let (s, _, _) = call(&srv.app, "PATCH", "/api/gains", Some(r#"{"kbd": 77}"#)).await;
    assert_eq!(s, StatusCode::OK);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let msg = tokio::time::timeout_at(deadline, ws.next())
            .await
            .expect("an analysis message within 10 s");
        let Some(Ok(Message::Text(t))) = msg else {
            continue;
        };
        let v: Value = serde_json::from_str(&t).unwrap();
        if v["type"] == "analysis" && v["settings"]["kbd"] == 77.0 {
            assert!(v["kbd_margin"].as_f64().unwrap() > 1.0);
            break;
        }
    }
}

/// Issue 19 item 4: the server finds the simulated edge of each dashboard motion on its own and
/// pushes it: the return cubic ends in a limit cycle below its linear limit (93.3 at (0,0)).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_simulated_edges_of_the_dashboard_motions_are_pushed() {
    let srv = active_damping::server::start(active_damping::server::ServerOptions {
        edges: true,
        ..Default::default()
    })
    .unwrap();
    let mut ws = stream_of(&srv.app).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(300);
    let edges = loop {
        let msg = tokio::time::timeout_at(deadline, ws.next())
            .await
            .expect("an edges message within 300 s");
        let Some(Ok(Message::Text(t))) = msg else {
            continue;
        };
        let v: Value = serde_json::from_str(&t).unwrap();
        if v["type"] == "edges" && v["computing"] == false {
            break v["edges"].clone();
        }
    };
    let motions = edges["motions"].as_array().unwrap();
    let names: Vec<_> = motions.iter().map(|m| m["motion"].clone()).collect();
    assert_eq!(
        names,
        [json!("cubic@0,0"), json!("cubic@1,1"), json!("circle@0,0")]
    );
    let back = &motions[1];
    let (sim, lin) = (
        back["simulated"]["kbd"].as_f64().unwrap(),
        back["linear"].as_f64().unwrap(),
    );
    assert!(
        sim < lin && sim < 90.0,
        "return cubic: simulated {sim}, linear {lin}"
    );
    assert_eq!(edges["binding"]["motion"], "cubic@1,1", "{edges}");
    // the same without a stream client: GET /api/edges
    let (s, got, _) = call(&srv.app, "GET", "/api/edges", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(got, json!({"computing": false, "edges": edges}));
    srv.stop().await.unwrap();
}

/// Serves `app` on an ephemeral port and opens its stream.
async fn stream_of(
    app: &axum::Router,
) -> tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let app = app.clone();
    tokio::spawn(async move { axum::serve(listener, app).await });
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/stream"))
        .await
        .unwrap();
    ws
}
