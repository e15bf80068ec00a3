//! Live control of the running simulation: gains, configuration, limits, motions, reset,
//! pause/resume/step, kicks, and the reads of its state, metrics, loop health, history and
//! Rerun link. Handlers, their router and their OpenAPI paths; the wire types are in `wire`.

pub(crate) mod limits;
pub(crate) mod wire;

use std::sync::atomic::Ordering;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::OpenApi;

use crate::closed_loop::SAMPLE_HZ;
use crate::live::{Fault, LoopHealth, MetricsReport};
use crate::server::http::body::{ApiResult, NoBody, json_body, no_body};
use crate::server::http::error::{ApiError, FieldError};
use crate::server::http::large;
use crate::server::http::settings_schema as schema;
use crate::server::http::state::{AppState, ask};
use crate::server::realtime::frames::{HISTORY_HEADER, SampleColumns, history_row};
use crate::server::realtime::hub::HISTORY_SECONDS;
use crate::server::realtime::rt::Command;
use crate::settings::{Group, Settings, SettingsPatch};
use crate::telemetry::RerunInfo;
use limits::Limits;
use wire::{ConfigChanged, MetricsBody, State as StateBody};

/// The live-control routes (under `/api`).
pub(crate) fn routes() -> Router<AppState> {
    Router::new()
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
}

#[derive(OpenApi)]
#[openapi(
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
        get_rerun
    ),
    components(schemas(
        schema::GainsSchema,
        schema::GainsPatchSchema,
        schema::GainsAcceptedSchema,
        schema::ConfigSchema,
        schema::ConfigPatchSchema,
        Settings,
        LoopHealth,
        Fault,
        RerunInfo,
        wire::MotionBody,
        wire::StepBody,
        wire::KickBody,
        NoBody,
        wire::Health,
        wire::ConfigChanged,
        wire::MotionStarted,
        wire::Done,
        wire::Paused,
        wire::Stepped,
        wire::HealthStatus,
        Limits,
        StateBody,
        MetricsReport
    ))
)]
pub(crate) struct LiveDoc;

/// Server status.
#[utoipa::path(get, path = "/api/health", responses((status = 200, body = wire::Health), (status = 503, body = wire::Health, description = "the loop thread has stopped")))]
async fn health(State(app): State<AppState>) -> (StatusCode, Json<wire::Health>) {
    let dead = app.shared.dead.load(Ordering::Relaxed);
    let status = if dead {
        StatusCode::SERVICE_UNAVAILABLE
    } else {
        StatusCode::OK
    };
    (
        status,
        Json(wire::Health {
            status: if dead {
                wire::HealthStatus::LoopThreadStopped
            } else {
                wire::HealthStatus::Ok
            },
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

/// Applies `patch` to the loop's settings (validated on a copy; see `handoff`), built on the
/// blocking pool; returns (before, after) once the loop has been handed them.
async fn change(app: &AppState, patch: &SettingsPatch) -> Result<(Settings, Settings), ApiError> {
    Ok(app.settings.change_blocking(patch).await?)
}

async fn change_gains(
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
    let (_, next) = change(app, &patch).await?;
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
    change_gains(&app, &v, true).await
}

/// Change some gains.
#[utoipa::path(patch, path = "/api/gains", request_body = schema::GainsPatchSchema, responses((status = 200, body = schema::GainsAcceptedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "No field given, or a field is unknown, of the wrong type or out of range; nothing changed.", body = FieldError)))]
async fn patch_gains(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<GainsAccepted>, ApiError> {
    let v = json_body(body)?;
    change_gains(&app, &v, false).await
}

/// Current configuration (every setting but the gains).
#[utoipa::path(get, path = "/api/config", responses((status = 200, body = schema::ConfigSchema)))]
async fn get_config(State(app): State<AppState>) -> Json<Value> {
    let s = app.settings.get();
    Json(s.view(Group::Config))
}

/// Change some configuration fields; `reset` says whether the run was reset for it.
#[utoipa::path(patch, path = "/api/config", request_body = schema::ConfigPatchSchema, responses((status = 200, body = wire::ConfigChanged), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "No field given, or a field is unknown, of the wrong type or out of range; nothing changed.", body = FieldError)))]
async fn patch_config(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<ConfigChanged>, ApiError> {
    let v = json_body(body)?;
    let patch = SettingsPatch::from_json(&v, Some(Group::Config))?;
    not_empty(&patch, Group::Config)?;
    let (before, after) = change(&app, &patch).await?;
    Ok(Json(ConfigChanged {
        config: after.view(Group::Config),
        reset: after.needs_reset(&before),
    }))
}

/// Allowed range of every field.
#[utoipa::path(get, path = "/api/limits", responses((status = 200, body = Limits)))]
async fn get_limits() -> Json<Limits> {
    Json(Limits::new())
}

/// Start a motion (`cubic` or `circle`) from the current hold.
#[utoipa::path(post, path = "/api/motion", request_body = wire::MotionBody, responses((status = 200, body = wire::MotionStarted), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 409, description = "A fault is latched (reset first).", body = FieldError), (status = 422, description = "Missing or unknown trajectory, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn motion(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::MotionStarted> {
    let kind = wire::parse_motion(&json_body(body)?).map_err(ApiError::Unprocessable)?;
    match ask(&app, |tx| Command::Motion(kind, tx)).await? {
        Ok(seq) => Ok(Json(wire::MotionStarted {
            motion: kind,
            start_seq: seq,
        })),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

/// Back to rest at the home position; clears a fault.
#[utoipa::path(post, path = "/api/reset", request_body = Option<NoBody>, responses((status = 200, body = wire::Done), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn reset(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::Done> {
    no_body(body)?;
    ask(&app, Command::Reset).await?;
    Ok(Json(wire::Done {
        ok: true,
        impulse_ns: None,
    }))
}

/// Pause the simulation clock.
#[utoipa::path(post, path = "/api/pause", request_body = Option<NoBody>, responses((status = 200, body = wire::Paused), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn pause(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::Paused> {
    no_body(body)?;
    ask(&app, Command::Pause).await?;
    Ok(Json(wire::Paused { paused: true }))
}

/// Resume.
#[utoipa::path(post, path = "/api/resume", request_body = Option<NoBody>, responses((status = 200, body = wire::Paused), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn resume(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::Paused> {
    no_body(body)?;
    ask(&app, Command::Resume).await?;
    Ok(Json(wire::Paused { paused: false }))
}

/// Advance `ticks` samples while paused (1 ≤ ticks ≤ 5000).
#[utoipa::path(post, path = "/api/step", request_body = wire::StepBody, responses((status = 200, body = wire::Stepped), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 409, description = "The simulation is running (pause first) or a fault is latched.", body = FieldError), (status = 422, description = "ticks missing, not an integer or out of range, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn step(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::Stepped> {
    let n = wire::parse_single(&json_body(body)?, crate::limits::STEP_TICKS)
        .map_err(ApiError::Unprocessable)?;
    if n.fract() != 0.0 {
        return Err(ApiError::Unprocessable(FieldError::new(
            "ticks",
            "ticks must be an integer",
            crate::limits::STEP_TICKS.allowed(),
        )));
    }
    match ask(&app, |tx| Command::Step(n as u32, tx)).await? {
        Ok(()) => Ok(Json(wire::Stepped { ticks: n as u32 })),
        Err(why) => Err(ApiError::Conflict(FieldError::general(why))),
    }
}

/// Give the base a velocity step of impulse / M_yy (−5 ≤ impulse_ns ≤ 5 N s).
#[utoipa::path(post, path = "/api/kick", request_body = wire::KickBody, responses((status = 200, body = wire::Done), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "impulse_ns missing, not a number or out of range, or an unknown field.", body = FieldError), (status = 503, description = "The loop is busy or did not answer; try again.", body = FieldError), (status = 500, description = "The loop thread is gone (a bug; logged).", body = FieldError)))]
async fn kick(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<wire::Done> {
    let x = wire::parse_single(&json_body(body)?, crate::limits::IMPULSE)
        .map_err(ApiError::Unprocessable)?;
    ask(&app, |tx| Command::Kick(x, tx)).await?;
    Ok(Json(wire::Done {
        ok: true,
        impulse_ns: Some(x),
    }))
}

/// The latest sample and the fault, if any.
#[utoipa::path(get, path = "/api/state", responses((status = 200, body = StateBody)))]
async fn get_state(State(app): State<AppState>) -> Json<StateBody> {
    let s = app.hub.lock();
    Json(StateBody::new(s.latest, s.fault, s.paused))
}

/// Running metrics of the live loop and the damping-off twin, with the improvement.
#[utoipa::path(get, path = "/api/metrics", responses((status = 200, body = Option<MetricsReport>, description = "The running report, `null` before the loop's first one")))]
async fn get_metrics(State(app): State<AppState>) -> Json<MetricsBody> {
    let m = app.hub.lock().metrics;
    Json(m)
}

/// Loop health: rate, ticks, overruns, jitter, drops.
#[utoipa::path(get, path = "/api/loop", responses((status = 200, body = LoopHealth)))]
async fn get_loop(State(app): State<AppState>) -> Json<LoopHealth> {
    Json(app.hub.health(&app.shared))
}

/// The query of `GET /api/history`; other parameters are answered 400.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
struct HistoryQuery {
    /// How far back [s]: 0 < seconds ≤ 90, default 60.
    #[param(exclusive_minimum = 0.0, maximum = 90.0, default = 60.0)]
    seconds: Option<f64>,
    /// csv (default) or json (the stream's columnar samples shape).
    #[param(schema_with = history_format)]
    format: Option<String>,
    /// The token, for a download link (checked by the access guard, documented as the
    /// bearer security scheme).
    #[allow(dead_code)]
    #[param(ignore)]
    token: Option<String>,
}

/// The formats of `GET /api/history`, inline (a query parameter's enum).
fn history_format() -> utoipa::openapi::schema::Object {
    utoipa::openapi::schema::ObjectBuilder::new()
        .schema_type(utoipa::openapi::schema::Type::String)
        .enum_values(Some(["csv", "json"]))
        .default(Some("csv".into()))
        .description(Some(
            "csv (default) or json (the stream's columnar samples shape)",
        ))
        .build()
}

// The schema above writes the 90 s limit as a literal; this keeps it the hub's.
const _: () = assert!(HISTORY_SECONDS == 90);

/// The last `seconds` (≤ 90) of samples as CSV (seq, server time, run, spec §9 columns + y_b_twin, each header with its unit), or as columnar JSON.
#[utoipa::path(get, path = "/api/history", params(HistoryQuery), responses((status = 429, description = "Too many history downloads, or large answers, at once; see Retry-After.", body = FieldError), (status = 200, description = "CSV (seq, server time, run, spec §9 columns + y_b_twin, each header with its unit), or with format=json the columnar samples", content(("text/csv"), ("application/json"))), (status = 400, description = "seconds out of range or not a number, format not one of the options, or an unknown parameter.", body = FieldError)))]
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
    let large_permit = app.large.admit()?;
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
            history_row(r, &mut out);
        }
        Ok(out.into_bytes())
    })
    .await
    .map_err(|e| ApiError::Internal(format!("history task: {e}")))?
    .map_err(ApiError::Internal)?;
    // Sent as a large answer: the permits go with the body, so a client that reads slowly
    // holds one of the few and the next asks get 429 instead of pinning another ~10 MB each.
    let (content_type, disposition) = if json {
        ("application/json", None)
    } else {
        (
            "text/csv; charset=utf-8",
            Some("attachment; filename=\"active-damping-history.csv\"".to_string()),
        )
    };
    large::respond(
        large_permit,
        content_type,
        disposition,
        History {
            bytes: large::Slices(Bytes::from(body)),
            _built: permit,
        },
    )
}

/// A history body and the permit it was built under.
struct History {
    bytes: large::Slices,
    _built: tokio::sync::OwnedSemaphorePermit,
}

impl large::Producer for History {
    fn fill(&mut self, out: &mut Vec<u8>) -> Result<bool, String> {
        self.bytes.fill(out)
    }
}

/// Rerun mode and viewer URL.
#[utoipa::path(get, path = "/api/rerun", responses((status = 200, body = RerunInfo)))]
async fn get_rerun(State(app): State<AppState>) -> Json<RerunInfo> {
    Json((*app.rerun).clone())
}
