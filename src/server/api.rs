//! The HTTP API: the router with its middleware (body limit, timeouts, request tracing,
//! same-origin and bearer-token checks), the OpenAPI document and the `/api/*` handlers.
//! Wire types live in `protocol`, errors in `error`, the stream in `ws`, files in `assets`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Query, Request, State};
use axum::http::{StatusCode, Uri, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tokio::sync::{mpsc, oneshot, watch};
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;

use crate::closed_loop::SAMPLE_HZ;
use crate::limits;
use crate::live::{Fault, LoopHealth};
use crate::server::access::{self, Access, Refusal};
use crate::server::assets::static_file;
use crate::server::error::{ApiError, BODY_LIMIT};
use crate::server::handoff::SettingsIn;
use crate::server::hub::{HISTORY_SECONDS, Hub};
use crate::server::protocol::{
    self, ConfigChanged, FieldError, HISTORY_HEADER, Limits, MetricsBody, SampleColumns,
    State as StateBody,
};
use crate::server::rt::{Command, Envelope, Shared};
use crate::server::schema::{self, Statuses};
use crate::server::ws;
use crate::settings::{Group, Settings, SettingsPatch};
use crate::telemetry::RerunInfo;

/// `/api/history` bodies go out in chunks of this size [bytes].
const HISTORY_CHUNK: usize = 64 * 1024;

/// Per-request timeout (the WebSocket upgrade answers at once and is not affected).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);

/// What the handlers share.
#[derive(Clone)]
pub struct AppState {
    /// The live stability analysis.
    pub analyst: Arc<crate::server::analysis::Analyst>,
    /// Settings to the loop (last value wins).
    pub settings: Arc<SettingsIn>,
    /// Commands to the loop (bounded).
    pub commands: mpsc::Sender<Envelope>,
    /// The telemetry hub.
    pub hub: Arc<Hub>,
    /// Loop atomics.
    pub shared: Arc<Shared>,
    /// Host, Origin and token rules.
    pub access: Arc<Access>,
    /// At most this many `/api/history` bodies are built at once.
    pub history_permits: Arc<tokio::sync::Semaphore>,
    /// Tells WebSocket tasks to close at shutdown.
    pub shutdown: watch::Receiver<bool>,
    /// Rerun mode and viewer URL, for `GET /api/rerun`.
    pub rerun: Arc<RerunInfo>,
    /// The run notebook (`None`: `--db none`).
    pub notebook: Option<Arc<crate::server::runs::notebook::Notebook>>,
    /// Sweep and tune jobs.
    pub jobs: Arc<crate::server::jobs::Jobs>,
}

type ApiResult<T> = Result<Json<T>, ApiError>;

/// Parses an optional JSON body (empty = `{}`).
pub(crate) fn json_body(body: Result<Bytes, BytesRejection>) -> Result<Value, ApiError> {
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
    // The loop applies a command only before its deadline, and answers at once when it does;
    // we wait a little longer, so a command we answer 503 for is never applied later.
    let deadline = std::time::Instant::now() + COMMAND_DEADLINE;
    app.commands
        .try_send(Envelope {
            deadline,
            command: make(tx),
        })
        .map_err(|_| ApiError::Unavailable("the loop is busy; try again"))?;
    match tokio::time::timeout(COMMAND_DEADLINE + Duration::from_millis(200), rx).await {
        Ok(Ok(v)) => Ok(v),
        _ if app.shared.dead.load(Ordering::Relaxed) => {
            Err(ApiError::Internal("the loop thread has stopped".into()))
        }
        // Timed out, or the loop dropped it past its deadline: not applied.
        _ => Err(ApiError::Unavailable(
            "the loop did not take the command in time; it was not applied",
        )),
    }
}

/// How long a command may wait in the queue before the loop must not apply it any more.
const COMMAND_DEADLINE: Duration = Duration::from_secs(2);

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
        .route("/analysis", get(get_analysis).post(post_analysis))
        .route("/openapi.json", get(openapi))
        .route("/stream", get(ws::stream))
        .merge(crate::server::runs::routes())
        .merge(crate::server::sweeps::routes())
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
        .layer(middleware::from_fn(security_headers))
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

/// Host, Origin and token checks on every request (page, API and WebSocket upgrade alike).
async fn guard(State(app): State<AppState>, req: Request, next: Next) -> Response {
    match app.access.check(req.uri(), req.headers()) {
        Ok(()) => next.run(req).await,
        Err(Refusal::Host { host, allowed }) => {
            ApiError::MisdirectedHost { host, allowed }.into_response()
        }
        Err(Refusal::Origin) => ApiError::Forbidden.into_response(),
        Err(Refusal::Token) => ApiError::Unauthorized.into_response(),
    }
}

/// The security headers on every answer, errors included.
async fn security_headers(req: Request, next: Next) -> Response {
    let mut res = next.run(req).await;
    access::add_security_headers(res.headers_mut());
    res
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
        get_analysis,
        post_analysis,
        ws::stream
    ),
    components(schemas(
        schema::GainsSchema,
        schema::GainsPatchSchema,
        schema::GainsAcceptedSchema,
        schema::ConfigSchema,
        schema::ConfigPatchSchema,
        Settings,
        FieldError,
        LoopHealth,
        Fault,
        RerunInfo,
        schema::MotionBodySchema,
        schema::StepBodySchema,
        schema::KickBodySchema,
        schema::NoBodySchema,
        schema::HealthSchema,
        schema::ConfigChangedSchema,
        schema::MotionStartedSchema,
        schema::DoneSchema,
        schema::PausedSchema,
        schema::SteppedSchema,
        schema::AnalysisSchema,
        schema::AnalysisRequestSchema
    )),
    modifiers(&Statuses)
)]
struct ApiDoc;

async fn openapi(State(app): State<AppState>) -> Json<utoipa::openapi::OpenApi> {
    let mut doc = ApiDoc::openapi();
    doc.merge(crate::server::runs::RunsDoc::openapi());
    doc.merge(crate::server::sweeps::SweepsDoc::openapi());
    if app.access.token().is_some() {
        schema::require_token(&mut doc);
    }
    Json(doc)
}

async fn api_not_found(uri: Uri) -> ApiError {
    ApiError::BadRequest(FieldError::general(format!(
        "no such endpoint: {}",
        uri.path()
    )))
}

/// Server status.
#[utoipa::path(get, path = "/api/health", responses((status = 200, body = schema::HealthSchema), (status = 503, body = schema::HealthSchema, description = "the loop thread has stopped")))]
async fn health(State(app): State<AppState>) -> (StatusCode, Json<protocol::Health>) {
    let dead = app.shared.dead.load(Ordering::Relaxed);
    let status = if dead {
        StatusCode::SERVICE_UNAVAILABLE
    } else {
        StatusCode::OK
    };
    (
        status,
        Json(protocol::Health {
            status: if dead { "loop thread stopped" } else { "ok" },
            version: env!("CARGO_PKG_VERSION"),
            seq: app.shared.seq.load(Ordering::Relaxed),
        }),
    )
}

/// The gains view with the sample number the change was handed to the loop at.
#[derive(Debug, Serialize)]
struct GainsAccepted {
    #[serde(flatten)]
    gains: Value,
    seq: u64,
}

/// A PATCH must name at least one field of `group` (its schema says `minProperties: 1`).
fn not_empty(patch: &SettingsPatch, group: Group) -> Result<(), ApiError> {
    if patch.is_empty() {
        return Err(ApiError::Unprocessable(FieldError {
            error: "the body must name at least one field".into(),
            field: None,
            allowed: Some(crate::settings::names(Some(group))),
        }));
    }
    Ok(())
}

/// Applies `patch` to the loop's settings (validated on a copy; see `handoff`); returns
/// (before, after).
fn change(app: &AppState, patch: &SettingsPatch) -> Result<(Settings, Settings), ApiError> {
    Ok(app.settings.change(patch)?)
}

fn change_gains(
    app: &AppState,
    body: &Value,
    whole: bool,
) -> Result<Json<GainsAccepted>, ApiError> {
    let patch = SettingsPatch::from_json(body, Some(Group::Gains))?;
    if whole {
        patch.require_all(Group::Gains)?;
    } else {
        not_empty(&patch, Group::Gains)?;
    }
    let seq = app.shared.seq.load(Ordering::Relaxed);
    let (_, next) = change(app, &patch)?;
    Ok(Json(GainsAccepted {
        gains: next.view(Group::Gains),
        seq,
    }))
}

/// Current gains.
#[utoipa::path(get, path = "/api/gains", responses((status = 200, body = schema::GainsSchema)))]
async fn get_gains(State(app): State<AppState>) -> Json<Value> {
    let s = app.settings.get();
    Json(s.view(Group::Gains))
}

/// Replace all gains. `seq` in the answer is the sample number when the change was handed to the loop.
#[utoipa::path(put, path = "/api/gains", request_body = schema::GainsSchema, responses((status = 200, body = schema::GainsAcceptedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "A field is missing, unknown, of the wrong type or out of range; nothing changed.", body = FieldError)))]
async fn put_gains(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<GainsAccepted>, ApiError> {
    let v = json_body(body)?;
    change_gains(&app, &v, true)
}

/// Change some gains.
#[utoipa::path(patch, path = "/api/gains", request_body = schema::GainsPatchSchema, responses((status = 200, body = schema::GainsAcceptedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "No field given, or a field is unknown, of the wrong type or out of range; nothing changed.", body = FieldError)))]
async fn patch_gains(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<GainsAccepted>, ApiError> {
    let v = json_body(body)?;
    change_gains(&app, &v, false)
}

/// Current configuration (every setting but the gains).
#[utoipa::path(get, path = "/api/config", responses((status = 200, body = schema::ConfigSchema)))]
async fn get_config(State(app): State<AppState>) -> Json<Value> {
    let s = app.settings.get();
    Json(s.view(Group::Config))
}

/// Change some configuration fields; `reset` says whether the run was reset for it.
#[utoipa::path(patch, path = "/api/config", request_body = schema::ConfigPatchSchema, responses((status = 200, body = schema::ConfigChangedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "No field given, or a field is unknown, of the wrong type or out of range; nothing changed.", body = FieldError)))]
async fn patch_config(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<ConfigChanged>, ApiError> {
    let v = json_body(body)?;
    let patch = SettingsPatch::from_json(&v, Some(Group::Config))?;
    not_empty(&patch, Group::Config)?;
    let (before, after) = change(&app, &patch)?;
    Ok(Json(ConfigChanged {
        config: after.view(Group::Config),
        reset: after.needs_reset(&before),
    }))
}

/// Allowed range of every field.
#[utoipa::path(get, path = "/api/limits", responses((status = 200, description = "ranges")))]
async fn get_limits() -> Json<Limits> {
    Json(Limits::new())
}

/// Start a motion (`cubic` or `circle`) from the current hold.
#[utoipa::path(post, path = "/api/motion", request_body = schema::MotionBodySchema, responses((status = 200, body = schema::MotionStartedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 409, description = "A fault is latched (reset first).", body = FieldError), (status = 422, description = "Missing or unknown trajectory, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn motion(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::MotionStarted> {
    let kind = protocol::parse_motion(&json_body(body)?).map_err(ApiError::Unprocessable)?;
    match ask(&app, |tx| Command::Motion(kind, tx)).await? {
        Ok(seq) => Ok(Json(protocol::MotionStarted {
            motion: kind,
            start_seq: seq,
        })),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

/// The body of a command without arguments: empty, `{}` or `null`.
pub(crate) fn no_body(body: Result<Bytes, BytesRejection>) -> Result<(), ApiError> {
    let v = json_body(body)?;
    if v.is_null() {
        return Ok(());
    }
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
#[utoipa::path(post, path = "/api/reset", request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::DoneSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn reset(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::Done> {
    no_body(body)?;
    ask(&app, Command::Reset).await?;
    Ok(Json(protocol::Done {
        ok: true,
        impulse_ns: None,
    }))
}

/// Pause the simulation clock.
#[utoipa::path(post, path = "/api/pause", request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::PausedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn pause(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::Paused> {
    no_body(body)?;
    ask(&app, Command::Pause).await?;
    Ok(Json(protocol::Paused { paused: true }))
}

/// Resume.
#[utoipa::path(post, path = "/api/resume", request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::PausedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn resume(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::Paused> {
    no_body(body)?;
    ask(&app, Command::Resume).await?;
    Ok(Json(protocol::Paused { paused: false }))
}

/// Advance `ticks` samples while paused (1 ≤ ticks ≤ 5000).
#[utoipa::path(post, path = "/api/step", request_body = schema::StepBodySchema, responses((status = 200, body = schema::SteppedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 409, description = "The simulation is running (pause first) or a fault is latched.", body = FieldError), (status = 422, description = "ticks missing, not an integer or out of range, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn step(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::Stepped> {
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
        Ok(()) => Ok(Json(protocol::Stepped { ticks: n as u32 })),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

/// Give the base a velocity step of impulse / M_yy (−5 ≤ impulse_ns ≤ 5 N s).
#[utoipa::path(post, path = "/api/kick", request_body = schema::KickBodySchema, responses((status = 200, body = schema::DoneSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "impulse_ns missing, not a number or out of range, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn kick(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::Done> {
    let x = protocol::parse_single(&json_body(body)?, limits::IMPULSE)
        .map_err(ApiError::Unprocessable)?;
    ask(&app, |tx| Command::Kick(x, tx)).await?;
    Ok(Json(protocol::Done {
        ok: true,
        impulse_ns: Some(x),
    }))
}

/// The latest sample and the fault, if any.
#[utoipa::path(get, path = "/api/state", responses((status = 200, description = "latest sample")))]
async fn get_state(State(app): State<AppState>) -> Json<StateBody> {
    let s = app.hub.lock();
    Json(StateBody::new(s.latest, s.fault, s.paused))
}

/// Running metrics of the live loop and the damping-off twin, with the improvement.
#[utoipa::path(get, path = "/api/metrics", responses((status = 200, description = "metrics report")))]
async fn get_metrics(State(app): State<AppState>) -> Json<MetricsBody> {
    let m = app.hub.lock().metrics;
    Json(m)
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
    /// The token, for a download link (checked by the access guard).
    #[allow(dead_code)]
    token: Option<String>,
}

/// The last `seconds` (≤ 90) of samples as CSV (seq, server time, run, spec §9 columns + y_b_twin, each header with its unit), or as columnar JSON.
#[utoipa::path(get, path = "/api/history", params(schema::HistoryParams), responses((status = 429, description = "Too many history downloads at once; see Retry-After.", body = FieldError), (status = 200, description = "CSV (seq, server time, run, spec §9 columns + y_b_twin, each header with its unit), or with format=json the columnar samples", content(("text/csv"), ("application/json"))), (status = 400, description = "seconds out of range or not a number, format not one of the options, or an unknown parameter.", body = FieldError)))]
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
    let json = match q.format.as_deref() {
        None | Some("csv") => false,
        // The stream's columnar shape, so a client that connects mid-run can fill its charts.
        Some("json") => true,
        Some(other) => {
            return Err(ApiError::BadRequest(FieldError::new(
                "format",
                format!("format = {other:?} is not one of the options"),
                "csv | json",
            )));
        }
    };
    // A body is up to ~10 MB: build at most a few at once, off the async workers.
    let permit = app
        .history_permits
        .clone()
        .try_acquire_owned()
        .map_err(|_| ApiError::TooMany(1))?;
    let n = (secs * SAMPLE_HZ).round() as usize;
    let rows: Vec<_> = {
        let s = app.hub.lock();
        let skip = s.history.len().saturating_sub(n);
        s.history.iter().skip(skip).copied().collect()
    };
    let body = tokio::task::spawn_blocking(move || {
        if json {
            return serde_json::to_vec(&SampleColumns::of(&rows)).map_err(|e| e.to_string());
        }
        let mut out = String::with_capacity(rows.len() * 200 + 128);
        out.push_str(HISTORY_HEADER);
        out.push('\n');
        for r in &rows {
            protocol::history_row(r, &mut out);
        }
        Ok(out.into_bytes())
    })
    .await
    .map_err(|e| ApiError::Internal(format!("history task: {e}")))?
    .map_err(ApiError::Internal)?;
    // Sent in chunks; the permit goes with the body, so a client that reads slowly holds one
    // of the few and the next asks get 429 instead of pinning another ~10 MB each.
    let body = Bytes::from(body);
    let chunks = (0..body.len().div_ceil(HISTORY_CHUNK)).map(move |i| {
        let _held = &permit;
        let end = ((i + 1) * HISTORY_CHUNK).min(body.len());
        Ok::<_, std::convert::Infallible>(body.slice(i * HISTORY_CHUNK..end))
    });
    let body = axum::body::Body::from_stream(futures_util::stream::iter(chunks));
    let headers: &[(header::HeaderName, &str)] = if json {
        &[(header::CONTENT_TYPE, "application/json")]
    } else {
        &[
            (header::CONTENT_TYPE, "text/csv; charset=utf-8"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"active-damping-history.csv\"",
            ),
        ]
    };
    let mut res = body.into_response();
    for (k, v) in headers {
        res.headers_mut()
            .insert(k.clone(), header::HeaderValue::from_static(v));
    }
    Ok(res)
}

/// Rerun mode and viewer URL.
#[utoipa::path(get, path = "/api/rerun", responses((status = 200, body = RerunInfo)))]
async fn get_rerun(State(app): State<AppState>) -> Json<RerunInfo> {
    Json((*app.rerun).clone())
}

/// The stability analysis of the current settings at the current hold posture (cached;
/// recomputed when either changes): modes, base mode, the Kbd limit here and along each
/// trajectory, and the root locus of Kbd.
#[utoipa::path(get, path = "/api/analysis", responses((status = 200, body = schema::AnalysisSchema)))]
async fn get_analysis(State(app): State<AppState>) -> Json<protocol::AnalysisBody> {
    let r = app.analyst.current(&app.settings, &app.hub).await;
    Json((*r).clone())
}

/// A what-if: the analysis of the current settings with a patch and/or at another posture,
/// without applying anything.
#[utoipa::path(post, path = "/api/analysis", request_body = Option<schema::AnalysisRequestSchema>, responses((status = 200, body = schema::AnalysisSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "An unknown field, or a setting, posture or locus out of range; nothing changed.", body = FieldError), (status = 429, description = "Too many what-ifs at once; retry.", body = FieldError)))]
async fn post_analysis(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<protocol::AnalysisBody> {
    let v = json_body(body)?;
    let hold = app.hub.lock().hold;
    let (settings, request) = protocol::parse_analysis_request(&v, &app.settings.get(), hold)
        .map_err(ApiError::Unprocessable)?;
    let _permit = app
        .analyst
        .what_ifs
        .try_acquire()
        .map_err(|_| ApiError::TooMany(1))?;
    Ok(Json(
        crate::server::analysis::compute((settings, request.posture), request).await,
    ))
}
