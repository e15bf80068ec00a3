//! HTTP routes (`/api/*`), the WebSocket stream, the embedded dashboard, and the middleware:
//! body limit, timeouts, request tracing, same-origin and bearer-token checks.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{DefaultBodyLimit, Query, Request, State};
use axum::http::{HeaderMap, Method, StatusCode, Uri, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use include_dir::{Dir, include_dir};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::sync::{mpsc, oneshot, watch};
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;

use crate::control::Gains;
use crate::limits;
use crate::server::hub::{Frame, HISTORY_SECONDS, Hub};
use crate::server::protocol::{
    self, ConfigDto, FieldError, GainsDto, HISTORY_HEADER, LoopHealth, Settings,
};
use crate::server::rt::{Command, Shared};

/// Largest request body accepted [bytes].
pub const BODY_LIMIT: usize = 16 * 1024;
/// Per-request timeout (the WebSocket upgrade answers at once and is not affected).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);

static WEB: Dir<'static> = include_dir!("$CARGO_MANIFEST_DIR/web");

/// What the handlers share.
#[derive(Clone)]
pub struct AppState {
    /// Settings to the loop (last value wins).
    pub settings: watch::Sender<Settings>,
    /// Commands to the loop (bounded).
    pub commands: mpsc::Sender<Command>,
    /// The telemetry hub.
    pub hub: Arc<Hub>,
    /// Loop atomics.
    pub shared: Arc<Shared>,
    /// Bearer token required on mutating requests, if any.
    pub token: Option<Arc<str>>,
    /// Tells WebSocket tasks to close at shutdown.
    pub shutdown: watch::Receiver<bool>,
    /// Rerun mode and viewer URL, for `GET /api/rerun`.
    pub rerun: Arc<RerunInfo>,
}

/// How the server streams to Rerun.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RerunInfo {
    /// The `--rerun` mode.
    pub mode: String,
    /// URL of the served web viewer, in `web` mode.
    pub viewer_url: Option<String>,
    /// Where the data goes (gRPC URL or file).
    pub target: Option<String>,
}

/// A failed request.
#[derive(Debug)]
pub enum ApiError {
    /// Malformed request (bad JSON, bad query).
    BadRequest(FieldError),
    /// Well-formed but invalid (type, range, unknown field).
    Unprocessable(FieldError),
    /// Not allowed in the current state.
    Conflict(FieldError),
    /// Body too large.
    TooLarge,
    /// Missing or wrong token.
    Unauthorized,
    /// Cross-origin mutating request.
    Forbidden,
    /// The loop did not answer (queue full or stopped).
    Unavailable(&'static str),
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, body) = match self {
            Self::BadRequest(e) => (StatusCode::BAD_REQUEST, e),
            Self::Unprocessable(e) => (StatusCode::UNPROCESSABLE_ENTITY, e),
            Self::Conflict(e) => (StatusCode::CONFLICT, e),
            Self::TooLarge => (
                StatusCode::PAYLOAD_TOO_LARGE,
                FieldError {
                    error: format!("request body exceeds {BODY_LIMIT} bytes"),
                    field: None,
                    allowed: None,
                },
            ),
            Self::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                FieldError::new(
                    "Authorization",
                    "a valid bearer token is required",
                    "Authorization: Bearer <token>",
                ),
            ),
            Self::Forbidden => (
                StatusCode::FORBIDDEN,
                FieldError::general("cross-origin requests are not allowed"),
            ),
            Self::Unavailable(why) => (StatusCode::SERVICE_UNAVAILABLE, FieldError::general(why)),
        };
        (status, Json(body)).into_response()
    }
}

type ApiResult = Result<Json<Value>, ApiError>;

/// Parses an optional JSON body (empty = `{}`).
fn json_body(body: Result<Bytes, BytesRejection>) -> Result<Value, ApiError> {
    let bytes = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::TooLarge
        } else {
            ApiError::BadRequest(FieldError::general(format!("could not read the body: {e}")))
        }
    })?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Ok(json!({}));
    }
    serde_json::from_slice(&bytes)
        .map_err(|e| ApiError::BadRequest(FieldError::general(format!("malformed JSON: {e}"))))
}

async fn ask<T>(
    app: &AppState,
    make: impl FnOnce(oneshot::Sender<T>) -> Command,
) -> Result<T, ApiError> {
    let (tx, rx) = oneshot::channel();
    app.commands
        .try_send(make(tx))
        .map_err(|_| ApiError::Unavailable("the loop is busy; try again"))?;
    tokio::time::timeout(Duration::from_secs(2), rx)
        .await
        .map_err(|_| ApiError::Unavailable("the loop did not answer"))?
        .map_err(|_| ApiError::Unavailable("the loop has stopped"))
}

/// The router, with all middleware.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .route("/health", get(health))
        .route("/gains", get(get_gains).put(put_gains).patch(patch_gains))
        .route("/config", get(get_config).patch(patch_config))
        .route("/limits", get(get_limits))
        .route("/motion", post(motion))
        .route("/reset", post(reset))
        .route("/pause", post(pause))
        .route("/resume", post(resume))
        .route("/step", post(step))
        .route("/kick", post(kick))
        .route("/state", get(get_state))
        .route("/metrics", get(get_metrics))
        .route("/loop", get(get_loop))
        .route("/history", get(history))
        .route("/rerun", get(get_rerun))
        .route("/openapi.json", get(openapi))
        .route("/stream", get(stream))
        .fallback(api_not_found);
    Router::new()
        .nest("/api", api)
        .fallback(static_file)
        .layer(middleware::from_fn_with_state(state.clone(), guard))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(RequestBodyLimitLayer::new(BODY_LIMIT))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            REQUEST_TIMEOUT,
        ))
        .layer(middleware::from_fn(json_errors))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

/// Gives the middleware's bare 413/408 answers the API's JSON error shape.
async fn json_errors(req: Request, next: Next) -> Response {
    let res = next.run(req).await;
    let status = res.status();
    let is_json = res
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !is_json
        && (status == StatusCode::PAYLOAD_TOO_LARGE || status == StatusCode::REQUEST_TIMEOUT)
    {
        if status == StatusCode::PAYLOAD_TOO_LARGE {
            return ApiError::TooLarge.into_response();
        }
        return (status, Json(FieldError::general("the request timed out"))).into_response();
    }
    res
}

/// Same-origin and token checks for mutating requests.
async fn guard(State(app): State<AppState>, req: Request, next: Next) -> Response {
    let mutating = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    if mutating {
        if !same_origin(req.headers()) {
            return ApiError::Forbidden.into_response();
        }
        if let Some(token) = &app.token {
            let ok = req
                .headers()
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .is_some_and(|t| constant_time_eq(t.as_bytes(), token.as_bytes()));
            if !ok {
                return ApiError::Unauthorized.into_response();
            }
        }
    }
    next.run(req).await
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// A browser's cross-site request carries an Origin that differs from Host; scripts and curl
/// send none. Without CORS headers a preflighted request fails anyway; this also stops the
/// "simple" (form-like) POSTs that skip the preflight.
fn same_origin(h: &HeaderMap) -> bool {
    let Some(origin) = h.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = h
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let origin_host = origin.split_once("://").map_or(origin, |(_, rest)| rest);
    origin_host == host
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "active-damping",
        description = "Live tuning API of the Lew & Moon (2001) compliant-base arm simulation. Units are SI; see docs/protocol.md."
    ),
    paths(
        health,
        get_gains,
        put_gains,
        patch_gains,
        get_config,
        patch_config,
        get_limits,
        motion,
        reset,
        pause,
        resume,
        step,
        kick,
        get_state,
        get_metrics,
        get_loop,
        history,
        get_rerun,
        stream
    ),
    components(schemas(
        GainsDto,
        ConfigDto,
        FieldError,
        LoopHealth,
        protocol::MotionBody,
        protocol::StepBody,
        protocol::KickBody
    ))
)]
struct ApiDoc;

async fn openapi() -> Json<utoipa::openapi::OpenApi> {
    Json(ApiDoc::openapi())
}

async fn api_not_found(uri: Uri) -> ApiError {
    ApiError::BadRequest(FieldError::general(format!(
        "no such endpoint: {}",
        uri.path()
    )))
}

/// Server status.
#[utoipa::path(get, path = "/api/health", responses((status = 200, description = "ok")))]
async fn health(State(app): State<AppState>) -> Json<Value> {
    Json(
        json!({"status": "ok", "version": env!("CARGO_PKG_VERSION"), "seq": app.shared.seq.load(Ordering::Relaxed)}),
    )
}

fn gains_json(g: &Gains, seq: Option<u64>) -> Value {
    let mut v = serde_json::to_value(GainsDto::from(*g)).unwrap_or(Value::Null);
    if let Some(seq) = seq {
        v["seq"] = json!(seq);
    }
    v
}

/// Current gains.
#[utoipa::path(get, path = "/api/gains", responses((status = 200, body = GainsDto)))]
async fn get_gains(State(app): State<AppState>) -> Json<Value> {
    let g = app.settings.borrow().gains;
    Json(gains_json(&g, None))
}

fn change_gains(app: &AppState, body: &Value, whole: bool) -> ApiResult {
    let mut err = None;
    let mut accepted = Gains::default();
    let seq = app.shared.seq.load(Ordering::Relaxed);
    app.settings.send_if_modified(|s| {
        let mut g = s.gains;
        match protocol::apply_gains(&mut g, body, whole) {
            Ok(()) => {
                accepted = g;
                let changed = g != s.gains;
                s.gains = g;
                changed
            }
            Err(e) => {
                err = Some(e);
                false
            }
        }
    });
    match err {
        Some(e) => Err(ApiError::Unprocessable(e)),
        None => Ok(Json(gains_json(&accepted, Some(seq)))),
    }
}

/// Replace all gains. `seq` in the answer is the sample number when the change was handed to the loop.
#[utoipa::path(put, path = "/api/gains", request_body = GainsDto, responses((status = 200, body = GainsDto), (status = 422, body = FieldError), (status = 400, body = FieldError)))]
async fn put_gains(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    let v = json_body(body)?;
    change_gains(&app, &v, true)
}

/// Change some gains.
#[utoipa::path(patch, path = "/api/gains", request_body = GainsDto, responses((status = 200, body = GainsDto), (status = 422, body = FieldError), (status = 400, body = FieldError)))]
async fn patch_gains(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult {
    let v = json_body(body)?;
    change_gains(&app, &v, false)
}

/// Current configuration.
#[utoipa::path(get, path = "/api/config", responses((status = 200, body = ConfigDto)))]
async fn get_config(State(app): State<AppState>) -> Json<ConfigDto> {
    Json(app.settings.borrow().config)
}

/// Change some configuration fields; `reset` says whether the run was reset for it.
#[utoipa::path(patch, path = "/api/config", request_body = ConfigDto, responses((status = 200, description = "{config, reset}"), (status = 422, body = FieldError)))]
async fn patch_config(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult {
    let v = json_body(body)?;
    let mut err = None;
    let mut out = (ConfigDto::default(), false);
    app.settings.send_if_modified(|s| {
        let mut c = s.config;
        match protocol::apply_config(&mut c, &v) {
            Ok(()) => {
                out = (c, s.config.needs_reset(&c));
                let changed = c != s.config;
                s.config = c;
                changed
            }
            Err(e) => {
                err = Some(e);
                false
            }
        }
    });
    match err {
        Some(e) => Err(ApiError::Unprocessable(e)),
        None => Ok(Json(json!({"config": out.0, "reset": out.1}))),
    }
}

/// Allowed range of every field.
#[utoipa::path(get, path = "/api/limits", responses((status = 200, description = "ranges")))]
async fn get_limits() -> Json<Value> {
    Json(protocol::limits_json())
}

/// Start a motion (`cubic` or `circle`) from the current hold.
#[utoipa::path(post, path = "/api/motion", request_body = protocol::MotionBody, responses((status = 200, description = "{motion, start_seq}"), (status = 409, body = FieldError), (status = 422, body = FieldError)))]
async fn motion(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    let kind = protocol::parse_motion(&json_body(body)?).map_err(ApiError::Unprocessable)?;
    match ask(&app, |tx| Command::Motion(kind, tx)).await? {
        Ok(seq) => Ok(Json(json!({"motion": kind, "start_seq": seq}))),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

fn no_body(body: Result<Bytes, BytesRejection>) -> Result<(), ApiError> {
    let v = json_body(body)?;
    match protocol::object(&v) {
        Ok(o) if o.is_empty() => Ok(()),
        Ok(o) => {
            let k = o.keys().next().cloned().unwrap_or_default();
            Err(ApiError::Unprocessable(FieldError::new(
                &k,
                format!("unknown field {k:?}"),
                "no body",
            )))
        }
        Err(e) => Err(ApiError::Unprocessable(e)),
    }
}

/// Back to rest at the home position; clears a fault.
#[utoipa::path(post, path = "/api/reset", responses((status = 200, description = "ok")))]
async fn reset(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    no_body(body)?;
    ask(&app, Command::Reset).await?;
    Ok(Json(json!({"ok": true})))
}

/// Pause the simulation clock.
#[utoipa::path(post, path = "/api/pause", responses((status = 200, description = "{paused}")))]
async fn pause(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    no_body(body)?;
    ask(&app, Command::Pause).await?;
    Ok(Json(json!({"paused": true})))
}

/// Resume.
#[utoipa::path(post, path = "/api/resume", responses((status = 200, description = "{paused}")))]
async fn resume(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    no_body(body)?;
    ask(&app, Command::Resume).await?;
    Ok(Json(json!({"paused": false})))
}

/// Advance `ticks` samples while paused (1 ≤ ticks ≤ 5000).
#[utoipa::path(post, path = "/api/step", request_body = protocol::StepBody, responses((status = 200, description = "{ticks}"), (status = 409, body = FieldError)))]
async fn step(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    let n = protocol::parse_single(&json_body(body)?, limits::STEP_TICKS)
        .map_err(ApiError::Unprocessable)?;
    if n.fract() != 0.0 {
        return Err(ApiError::Unprocessable(FieldError::new(
            "ticks",
            "ticks must be an integer",
            limits::STEP_TICKS.allowed(),
        )));
    }
    match ask(&app, |tx| Command::Step(n as u32, tx)).await? {
        Ok(()) => Ok(Json(json!({"ticks": n as u32}))),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

/// Give the base a velocity step of impulse / M_yy (−5 ≤ impulse_ns ≤ 5 N s).
#[utoipa::path(post, path = "/api/kick", request_body = protocol::KickBody, responses((status = 200, description = "ok"), (status = 422, body = FieldError)))]
async fn kick(State(app): State<AppState>, body: Result<Bytes, BytesRejection>) -> ApiResult {
    let x = protocol::parse_single(&json_body(body)?, limits::IMPULSE)
        .map_err(ApiError::Unprocessable)?;
    ask(&app, |tx| Command::Kick(x, tx)).await?;
    Ok(Json(json!({"ok": true, "impulse_ns": x})))
}

/// The latest sample and the fault, if any.
#[utoipa::path(get, path = "/api/state", responses((status = 200, description = "latest sample")))]
async fn get_state(State(app): State<AppState>) -> Json<Value> {
    let (latest, fault, paused) = {
        let s = app.hub.lock();
        (s.latest, s.fault, s.paused)
    };
    let mut v = match latest {
        Some(s) => json!({
            "seq": s.seq, "tick": s.seq, "t": s.t, "y_b": s.y_b, "y_b_dot": s.y_b_dot,
            "q": s.q, "q_dot": s.q_dot, "q_d": s.q_d, "tau": s.tau, "tip": s.tip,
            "y_b_twin": s.y_b_twin, "sigma_h12": s.sigma_h12, "clipped": s.clipped,
        }),
        None => json!({"seq": null}),
    };
    v["fault"] = serde_json::to_value(fault).unwrap_or(Value::Null);
    v["paused"] = json!(paused);
    Json(v)
}

/// Running metrics of the live loop and the damping-off twin, with the improvement.
#[utoipa::path(get, path = "/api/metrics", responses((status = 200, description = "metrics report")))]
async fn get_metrics(State(app): State<AppState>) -> Json<Value> {
    let m = app.hub.lock().metrics;
    Json(serde_json::to_value(m).unwrap_or(Value::Null))
}

/// Loop health: rate, ticks, overruns, jitter, drops.
#[utoipa::path(get, path = "/api/loop", responses((status = 200, body = LoopHealth)))]
async fn get_loop(State(app): State<AppState>) -> Json<LoopHealth> {
    Json(app.hub.health(&app.shared))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HistoryQuery {
    seconds: Option<f64>,
    format: Option<String>,
}

/// The last `seconds` (≤ 90) of samples as CSV (spec §9 columns + y_b_twin), or as columnar JSON.
#[utoipa::path(get, path = "/api/history", params(("seconds" = Option<f64>, Query, description = "0 < seconds ≤ 90, default 60"), ("format" = Option<String>, Query, description = "csv (default) or json (the stream's columnar samples shape)")), responses((status = 200, description = "text/csv")))]
async fn history(
    State(app): State<AppState>,
    q: Result<Query<HistoryQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let allowed = format!("0 < seconds ≤ {HISTORY_SECONDS}");
    let Query(q) = q.map_err(|e| {
        ApiError::BadRequest(FieldError::new("seconds", e.body_text(), allowed.clone()))
    })?;
    let secs = q.seconds.unwrap_or(60.0);
    if !(secs.is_finite() && secs > 0.0 && secs <= HISTORY_SECONDS as f64) {
        return Err(ApiError::BadRequest(FieldError::new(
            "seconds",
            format!("seconds = {secs} is out of range"),
            allowed,
        )));
    }
    let n = (secs * 500.0).round() as usize;
    let rows: Vec<_> = {
        let s = app.hub.lock();
        let skip = s.history.len().saturating_sub(n);
        s.history.iter().skip(skip).copied().collect()
    };
    match q.format.as_deref() {
        None | Some("csv") => {}
        // The stream's columnar shape, so a client that connects mid-run can fill its charts.
        Some("json") => {
            let mut cols = String::with_capacity(rows.len() * 300 + 64);
            protocol::samples_columns(&rows, &mut cols);
            let seq0 = rows.first().map_or(Value::Null, |r| json!(r.seq));
            let body = format!("{{\"seq0\":{seq0},\"n\":{},\"cols\":{cols}}}", rows.len());
            return Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response());
        }
        Some(other) => {
            return Err(ApiError::BadRequest(FieldError::new(
                "format",
                format!("format = {other:?} is not one of the options"),
                "csv | json",
            )));
        }
    }
    let mut out = String::with_capacity(rows.len() * 200 + 128);
    out.push_str(HISTORY_HEADER);
    out.push('\n');
    for r in &rows {
        protocol::history_row(r, &mut out);
    }
    Ok((
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"active-damping-history.csv\"",
            ),
        ],
        out,
    )
        .into_response())
}

/// Rerun mode and viewer URL.
#[utoipa::path(get, path = "/api/rerun", responses((status = 200, description = "{mode, viewer_url}")))]
async fn get_rerun(State(app): State<AppState>) -> Json<RerunInfo> {
    Json((*app.rerun).clone())
}

/// WebSocket stream of samples (~50 frames/s), events, metrics and loop health.
#[utoipa::path(get, path = "/api/stream", responses((status = 101, description = "WebSocket upgrade")))]
async fn stream(State(app): State<AppState>, ws: WebSocketUpgrade) -> Response {
    ws.max_message_size(64 * 1024)
        .on_upgrade(move |socket| client(app, socket))
}

async fn client(app: AppState, mut socket: WebSocket) {
    let mut rx = app.hub.frames.subscribe();
    app.hub.clients.fetch_add(1, Ordering::Relaxed);
    let hello = {
        let s = app.hub.lock();
        let settings = *app.settings.borrow();
        json!({
            "type": "hello",
            "gains": GainsDto::from(settings.gains),
            "config": settings.config,
            "limits": protocol::limits_json(),
            "paused": s.paused,
            "motion": s.metrics.and_then(|m| m.motion),
            "motion_start_t": s.metrics.and_then(|m| m.motion_start_t),
            "fault": s.fault,
            "rerun_url": app.rerun.viewer_url,
            "seq": s.latest.map(|l| l.seq),
        })
    };
    let mut shutdown = app.shutdown.clone();
    let mut expected: Option<u64> = None;
    if socket
        .send(Message::Text(hello.to_string().into()))
        .await
        .is_ok()
    {
        loop {
            tokio::select! {
                frame = rx.recv() => {
                    let text = match frame {
                        Ok(Frame::Samples { seq0, n, tail }) => {
                            let missed = expected.map_or(0, |e| seq0.saturating_sub(e));
                            expected = Some(seq0 + n);
                            format!("{{\"type\":\"samples\",\"missed\":{missed},{tail}")
                        }
                        Ok(Frame::Text(t)) => t.to_string(),
                        // Fell behind: skip ahead; the next samples frame reports the gap.
                        Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                        Err(tokio::sync::broadcast::error::RecvError::Closed) => break,
                    };
                    if socket.send(Message::Text(text.into())).await.is_err() {
                        break;
                    }
                }
                msg = socket.recv() => match msg {
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    Some(Ok(_)) => {}
                },
                _ = shutdown.changed() => {
                    let _ = socket.send(Message::Close(None)).await;
                    break;
                }
            }
        }
    }
    app.hub.clients.fetch_sub(1, Ordering::Relaxed);
}

async fn static_file(method: Method, uri: Uri) -> Response {
    if method != Method::GET && method != Method::HEAD {
        return StatusCode::METHOD_NOT_ALLOWED.into_response();
    }
    let path = uri.path().trim_start_matches('/');
    let path = if path.is_empty() { "index.html" } else { path };
    // Only files embedded from web/ exist here; there is no file system access at all.
    match WEB.get_file(path) {
        Some(f) => {
            let mime = match path.rsplit('.').next() {
                Some("html") => "text/html; charset=utf-8",
                Some("js") => "text/javascript; charset=utf-8",
                Some("css") => "text/css; charset=utf-8",
                Some("svg") => "image/svg+xml",
                Some("png") => "image/png",
                Some("json") => "application/json",
                _ => "application/octet-stream",
            };
            (
                [
                    (header::CONTENT_TYPE, mime),
                    (header::CACHE_CONTROL, "no-cache"),
                ],
                Body::from(f.contents()),
            )
                .into_response()
        }
        None => (StatusCode::NOT_FOUND, "not found").into_response(),
    }
}
