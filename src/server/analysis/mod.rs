//! The stability analysis endpoints: the cached analysis of the live settings and the what-if
//! of a patch or another posture. The cache and its task are in `cache`, the wire in `wire`.

pub(crate) mod cache;
pub(crate) mod edges;
pub(crate) mod wire;

use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::routing::get;
use axum::{Json, Router};
use utoipa::OpenApi;

use crate::server::http::body::{ApiResult, json_body};
use crate::server::http::error::{ApiError, FieldError};
use crate::server::http::state::AppState;
use wire::AnalysisBody;

/// The analysis routes (under `/api`).
pub(crate) fn routes() -> Router<AppState> {
    Router::new()
        .route("/analysis", get(get_analysis).post(post_analysis))
        .route("/edges", get(get_edges))
}

#[derive(OpenApi)]
#[openapi(
    paths(get_analysis, post_analysis, get_edges),
    components(schemas(AnalysisBody, wire::AnalysisRequestSchema, wire::EdgesMsg))
)]
pub(crate) struct AnalysisDoc;

/// The stability analysis of the current settings at the current hold posture (cached;
/// recomputed when either changes): modes, base mode, the Kbd limit here and along each
/// trajectory, and the root locus of Kbd.
#[utoipa::path(get, path = "/api/analysis", responses((status = 200, body = AnalysisBody)))]
async fn get_analysis(State(app): State<AppState>) -> Json<AnalysisBody> {
    let r = app.analyst.current(&app.settings, &app.hub).await;
    Json((*r).clone())
}

/// The Kbd edges of the dashboard's three motions for the settings in force (Kbd aside): each
/// motion's linear limit at its end posture, its simulated limit (a limit cycle or growth in a
/// 30 s quantised run) and the lowest of them (`binding`) — the stream's last `edges` message.
/// `computing` while a scan runs (`edges` is then the previous settings'); `edges` is null before
/// the first scan ends and when the scan is off (`serve --edges off`).
#[utoipa::path(get, path = "/api/edges", responses((status = 200, body = wire::EdgesMsg)))]
async fn get_edges(State(app): State<AppState>) -> Json<wire::EdgesMsg> {
    Json(app.edges.latest().unwrap_or(wire::EdgesMsg {
        computing: false,
        edges: None,
    }))
}

/// A what-if: the analysis of the current settings with a patch and/or at another posture,
/// without applying anything.
#[utoipa::path(post, path = "/api/analysis", request_body = Option<wire::AnalysisRequestSchema>, responses((status = 200, body = AnalysisBody), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "An unknown field, or a setting, posture or locus out of range; nothing changed.", body = FieldError), (status = 429, description = "Too many what-ifs at once; retry.", body = FieldError)))]
async fn post_analysis(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<AnalysisBody> {
    let v = json_body(body)?;
    let hold = app.hub.lock().hold;
    let (settings, request) = wire::parse_analysis_request(&v, &app.settings.get(), hold)
        .map_err(ApiError::Unprocessable)?;
    let _permit = app
        .analyst
        .what_ifs
        .try_acquire()
        .map_err(|_| ApiError::TooMany(1))?;
    Ok(Json(
        cache::compute((settings, request.posture), request).await,
    ))
}
