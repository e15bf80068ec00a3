//! Helpers shared by the server tests: a started server core, one-shot requests through the
//! router, and a WebSocket reader.
#![allow(dead_code)]

use std::time::Duration;

use active_damping::server::{self, Running, ServerOptions};
use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

/// Starts the loop, hub and router with Rerun off.
pub fn start() -> Running {
    server::start(ServerOptions::default()).expect("server core starts")
}

/// One request through the router; the body is parsed as JSON when it is JSON.
pub async fn call(
    app: &Router,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> (StatusCode, Value, String) {
    let mut req = Request::builder().method(method).uri(path);
    if body.is_some() {
        req = req.header("content-type", "application/json");
    }
    let req = req
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .unwrap();
    call_req(app, req).await
}

/// Sends a prepared request.
pub async fn call_req(app: &Router, req: Request<Body>) -> (StatusCode, Value, String) {
    let res = app.clone().oneshot(req).await.expect("router answers");
    let status = res.status();
    let bytes = axum::body::to_bytes(res.into_body(), 64 << 20)
        .await
        .unwrap();
    let text = String::from_utf8_lossy(&bytes).to_string();
    let json = serde_json::from_str(&text).unwrap_or(Value::Null);
    (status, json, text)
}

/// Polls `f` every 20 ms until it returns `Some`, for at most `secs`.
pub async fn eventually<T, F, Fut>(secs: f64, mut f: F) -> Option<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    while tokio::time::Instant::now() < deadline {
        if let Some(v) = f().await {
            return Some(v);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    None
}
