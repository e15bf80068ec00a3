//! The router: every area's routes under `/api`, the dashboard's files, the middleware (body
//! limit, timeouts, request tracing, same-origin and bearer-token checks) and the assembly of
//! the OpenAPI document from each area's. The only module that knows every area.

use std::time::Duration;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{StatusCode, Uri, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::{Modify, OpenApi};

use crate::server::http::access::{self, Refusal};
use crate::server::http::assets::static_file;
use crate::server::http::error::{ApiError, BODY_LIMIT, FieldError};
use crate::server::http::openapi::{self, Statuses};
use crate::server::http::state::AppState;
use crate::server::{analysis, live, runs, stream, sweeps};

/// Per-request timeout (the WebSocket upgrade answers at once and is not affected).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);

/// The router, with all middleware.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .route("/openapi.json", get(openapi))
        .merge(live::routes())
        .merge(stream::routes())
        .merge(analysis::routes())
        .merge(runs::routes())
        .merge(sweeps::routes())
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
        .layer(
            TraceLayer::new_for_http()
                // The path only: a query may carry the token, which never reaches the log.
                .make_span_with(|req: &Request| {
                    tracing::debug_span!("request", method = %req.method(), path = %req.uri().path())
                })
                // A 5xx here is an answer the handler chose (busy, full, stopping) and says so
                // in its body; internal faults are logged where they happen (`ApiError`).
                .on_failure(tower_http::trace::DefaultOnFailure::new().level(tracing::Level::DEBUG)),
        )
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
    let host_required = req.version() == axum::http::Version::HTTP_11
        && req.extensions().get::<access::FromSocket>().is_some();
    match app.access.check(req.uri(), req.headers(), host_required) {
        Ok(()) => next.run(req).await,
        Err(Refusal::Host { host, allowed }) => {
            ApiError::MisdirectedHost { host, allowed }.into_response()
        }
        Err(Refusal::BadHost(why)) => ApiError::BadRequest(FieldError::new(
            "Host",
            why,
            "a Host header naming this server: an IP address, localhost or an --allow-host name",
        ))
        .into_response(),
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

/// The document's frame: title, description, the shared error body and the answers every
/// operation can get from the middleware. The operations come from each area's document.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "active-damping",
        description = "Live tuning API of the Lew & Moon (2001) compliant-base arm simulation. Units are SI; see docs/protocol.md."
    ),
    components(schemas(FieldError))
)]
struct ApiDoc;

/// The whole OpenAPI document (without the token requirement of a server started with one).
pub(crate) fn document() -> utoipa::openapi::OpenApi {
    let mut doc = ApiDoc::openapi();
    doc.merge(live::LiveDoc::openapi());
    doc.merge(stream::StreamDoc::openapi());
    doc.merge(analysis::AnalysisDoc::openapi());
    doc.merge(runs::RunsDoc::openapi());
    doc.merge(sweeps::SweepsDoc::openapi());
    // The modifier runs on the frame only; apply the shared answers to every merged operation.
    Statuses.modify(&mut doc);
    doc
}

async fn openapi(State(app): State<AppState>) -> Json<utoipa::openapi::OpenApi> {
    let mut doc = document();
    if app.access.token().is_some() {
        openapi::require_token(&mut doc);
    }
    Json(doc)
}

async fn api_not_found(uri: Uri) -> ApiError {
    ApiError::BadRequest(FieldError::general(format!(
        "no such endpoint: {}",
        uri.path()
    )))
}
