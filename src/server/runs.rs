//! The `/api/runs` handlers: list (filter, sort, page), one run with its trace, note and tags,
//! delete, CSV, the experiment card, and `apply` (a run's settings back onto the live loop,
//! through the same hand-off as the settings PATCH handlers). The database work runs on a
//! blocking thread (`server::notebook`); with `--db none` every route answers 404 naming `db`.

use std::collections::BTreeMap;
use std::sync::{Arc, LazyLock};

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::Value;
use utoipa::OpenApi;

use crate::notebook::{self, ListQuery, StoreError, StoredRun, card};
use crate::server::http::body::json_body;
use crate::server::http::error::ApiError;
use crate::server::http::state::AppState;
use crate::server::notebook::Notebook;
use crate::server::protocol::{
    FieldError, NotebookInfo, RunApplied, RunBody, RunDeleted, RunList, TRAJECTORIES,
    trajectory_names,
};
use crate::server::schema::{self, Statuses};
use crate::settings::SettingsPatch;

/// Largest `offset` of a list [runs].
pub const MAX_OFFSET: u64 = 1_000_000_000;

/// The keys a list sorts by (see [`notebook::sort_keys`]).
pub static SORT_KEYS: LazyLock<Vec<String>> = LazyLock::new(notebook::sort_keys);

/// The `/api/runs` routes (merged into the API router).
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/notebook", get(info))
        .route("/runs", get(list))
        .route("/runs/{id}", get(one).patch(annotate).delete(remove))
        .route("/runs/{id}/csv", get(csv))
        .route("/runs/{id}/card", get(card_html))
        .route("/runs/{id}/apply", post(apply))
}

/// The OpenAPI document of these routes (merged into the API's).
#[derive(OpenApi)]
#[openapi(
    paths(info, list, one, annotate, remove, csv, card_html, apply),
    components(schemas(
        schema::NotebookInfoSchema,
        schema::RunSchema,
        schema::RunListSchema,
        schema::RunPatchSchema,
        schema::RunAppliedSchema,
        schema::RunDeletedSchema
    )),
    modifiers(&Statuses)
)]
pub struct RunsDoc;

const OFF: &str = "the run notebook is off (the server was started with --db none)";

fn notebook(app: &AppState) -> Result<&Arc<Notebook>, ApiError> {
    app.notebook.as_ref().ok_or_else(|| {
        ApiError::NotFound(FieldError::new(
            "db",
            OFF,
            "start the server with --db PATH (or the default notebook) to record runs",
        ))
    })
}

fn not_found(id: &str) -> ApiError {
    ApiError::NotFound(FieldError::new(
        "id",
        format!("no run {id:?} in the notebook"),
        "the id of a recorded run (GET /api/runs)",
    ))
}

fn run_id(id: &str) -> Result<i64, ApiError> {
    id.parse::<i64>()
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| not_found(id))
}

fn store_error(e: StoreError) -> ApiError {
    ApiError::Internal(e.to_string())
}

async fn run_store<T: Send + 'static>(
    nb: &Notebook,
    f: impl FnOnce(&mut notebook::Store) -> Result<T, StoreError> + Send + 'static,
) -> Result<T, ApiError> {
    nb.with_store(f)
        .await
        .ok_or(ApiError::Unavailable("the run notebook is busy; try again"))?
        .map_err(store_error)
}

async fn fetch(app: &AppState, id: &str, trace: bool) -> Result<StoredRun, ApiError> {
    let nb = notebook(app)?;
    let n = run_id(id)?;
    run_store(nb, move |s| s.get(n, trace))
        .await?
        .ok_or_else(|| not_found(id))
}

fn bad_query(field: &str, error: String, allowed: impl Into<String>) -> ApiError {
    ApiError::BadRequest(FieldError::new(field, error, allowed))
}

/// The list query from the URL's parameters.
fn list_query(q: &BTreeMap<String, String>) -> Result<(ListQuery, String), ApiError> {
    let mut out = ListQuery::default();
    let mut sort = "started_at".to_string();
    let mut descending = true;
    for (k, v) in q {
        match k.as_str() {
            "trajectory" => {
                let names = trajectory_names();
                let i = names.iter().position(|n| n == v).ok_or_else(|| {
                    bad_query(
                        "trajectory",
                        format!("trajectory = {v:?} is not one of the options"),
                        names.join(" | "),
                    )
                })?;
                out.trajectory = Some(TRAJECTORIES[i]);
            }
            "tag" => {
                notebook::validate_tags(&Value::from(vec![v.clone()]))
                    .map_err(|e| bad_query("tag", e.message, e.allowed))?;
                out.tag = Some(v.clone());
            }
            "sort" => {
                if !SORT_KEYS.iter().any(|s| s == v) {
                    return Err(bad_query(
                        "sort",
                        format!("sort = {v:?} is not a sort key"),
                        SORT_KEYS.join(" | "),
                    ));
                }
                sort = v.clone();
            }
            "order" => {
                descending = match v.as_str() {
                    "asc" => false,
                    "desc" => true,
                    _ => {
                        return Err(bad_query(
                            "order",
                            format!("order = {v:?} is not one of the options"),
                            "asc | desc",
                        ));
                    }
                }
            }
            "limit" => {
                let allowed = format!("1 ≤ limit ≤ {} (integer)", notebook::store::MAX_PAGE);
                out.limit = v
                    .parse::<u32>()
                    .ok()
                    .filter(|n| (1..=notebook::store::MAX_PAGE).contains(n))
                    .ok_or_else(|| {
                        bad_query("limit", format!("limit = {v:?} is out of range"), allowed)
                    })?;
            }
            "offset" => {
                let allowed = format!("0 ≤ offset ≤ {MAX_OFFSET} (integer)");
                out.offset = v
                    .parse::<u64>()
                    .ok()
                    .filter(|n| *n <= MAX_OFFSET)
                    .ok_or_else(|| {
                        bad_query("offset", format!("offset = {v:?} is out of range"), allowed)
                    })?;
            }
            // Checked by the access guard (download links carry it).
            "token" => {}
            other => {
                return Err(bad_query(
                    other,
                    format!("unknown parameter {other:?}"),
                    "trajectory, tag, sort, order, limit, offset",
                ));
            }
        }
    }
    out.sort = notebook::sort_of(&sort, descending).expect("a listed key");
    Ok((out, sort))
}

/// Whether the server records runs (`--db`), the file, and what went wrong lately (always 200).
#[utoipa::path(get, path = "/api/notebook", responses((status = 200, body = schema::NotebookInfoSchema)))]
async fn info(State(app): State<AppState>) -> Json<NotebookInfo> {
    Json(NotebookInfo {
        enabled: app.notebook.is_some(),
        status: app.notebook.as_ref().map(|n| n.status()),
    })
}

/// Recorded runs, newest first (or sorted by any metric), with filters and pages.
#[utoipa::path(get, path = "/api/runs", params(schema::RunListParams), responses((status = 200, body = schema::RunListSchema), (status = 400, description = "A parameter is unknown, out of range or not one of the options.", body = FieldError), (status = 404, description = "The notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn list(
    State(app): State<AppState>,
    q: Result<Query<BTreeMap<String, String>>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<RunList>, ApiError> {
    let Query(q) = q.map_err(|e| ApiError::BadRequest(FieldError::general(e.body_text())))?;
    let nb = notebook(&app)?;
    let (query, sort) = list_query(&q)?;
    let (limit, offset, descending) = (query.limit, query.offset, query.sort.descending);
    let page = run_store(nb, move |s| s.list(&query)).await?;
    Ok(Json(RunList {
        runs: page.runs.into_iter().map(RunBody::from).collect(),
        total: page.total,
        limit,
        offset,
        sort,
        order: if descending { "desc" } else { "asc" },
        notebook: nb.status(),
    }))
}

/// One run with its 50 Hz trace.
#[utoipa::path(get, path = "/api/runs/{id}", params(schema::RunIdParam), responses((status = 200, body = schema::RunSchema), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn one(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<RunBody>, ApiError> {
    Ok(Json(fetch(&app, &id, true).await?.into()))
}

/// Set a run's note and/or tags (`{"note": "…", "tags": ["…"]}`).
#[utoipa::path(patch, path = "/api/runs/{id}", params(schema::RunIdParam), request_body = schema::RunPatchSchema, responses((status = 200, body = schema::RunSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 422, description = "No field, an unknown field, or a note or tag that is too long or has characters that are not allowed.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn annotate(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunBody>, ApiError> {
    let nb = notebook(&app)?;
    let n = run_id(&id)?;
    let v = json_body(body)?;
    let obj = crate::server::http::body::object(&v).map_err(ApiError::Unprocessable)?;
    let unprocessable = |e: notebook::AnnotationError| {
        ApiError::Unprocessable(FieldError::new(&e.field, e.message, e.allowed))
    };
    if let Some(k) = obj.keys().find(|k| *k != "note" && *k != "tags") {
        return Err(ApiError::Unprocessable(FieldError::new(
            k,
            format!("unknown field {k:?}"),
            "note, tags",
        )));
    }
    if obj.is_empty() {
        return Err(ApiError::Unprocessable(FieldError::new(
            "",
            "the body must name at least one field",
            "note, tags",
        )));
    }
    let note = obj
        .get("note")
        .map(notebook::validate_note)
        .transpose()
        .map_err(unprocessable)?;
    let tags = obj
        .get("tags")
        .map(notebook::validate_tags)
        .transpose()
        .map_err(unprocessable)?;
    let run = run_store(nb, move |s| s.annotate(n, note.as_deref(), tags.as_deref()))
        .await?
        .ok_or_else(|| not_found(&id))?;
    Ok(Json(run.into()))
}

/// Delete a run with its trace.
#[utoipa::path(delete, path = "/api/runs/{id}", params(schema::RunIdParam), request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::RunDeletedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn remove(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunDeleted>, ApiError> {
    crate::server::http::body::no_body(body)?;
    let nb = notebook(&app)?;
    let n = run_id(&id)?;
    if !run_store(nb, move |s| s.delete(n)).await? {
        return Err(not_found(&id));
    }
    Ok(Json(RunDeleted {
        id: n,
        deleted: true,
    }))
}

fn with_headers(
    body: String,
    kind: &'static str,
    disposition: String,
) -> Result<Response, ApiError> {
    let mut res = body.into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(
        header::CONTENT_DISPOSITION,
        HeaderValue::from_str(&disposition).map_err(|e| ApiError::Internal(e.to_string()))?,
    );
    Ok(res)
}

/// The run's 50 Hz trace as CSV (`t,y_b,y_b_twin,q1,q2,q1_d,q2_d,tau1,tau2,tip_x,tip_y`).
#[utoipa::path(get, path = "/api/runs/{id}/csv", params(schema::RunIdParam), responses((status = 200, description = "CSV: t [s since the motion start], y_b, y_b_twin [m], q1, q2, q1_d, q2_d [rad], tau1, tau2 [N m], tip_x, tip_y [m] at 50 Hz", content_type = "text/csv"), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn csv(State(app): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let run = fetch(&app, &id, true).await?;
    let body = run.trace.unwrap_or_default().csv();
    with_headers(
        body,
        "text/csv; charset=utf-8",
        format!("attachment; filename=\"active-damping-run-{}.csv\"", run.id),
    )
}

/// Content-Security-Policy of a card: its own inline styles, nothing else (no scripts at all).
const CARD_CSP: &str =
    "default-src 'none'; style-src 'unsafe-inline'; frame-ancestors 'none'; sandbox";

/// The run's experiment card: one self-contained HTML file (settings, metrics, inline SVG
/// plots, the headless command that reproduces it).
#[utoipa::path(get, path = "/api/runs/{id}/card", params(schema::RunIdParam), responses((status = 200, description = "A self-contained HTML page", content_type = "text/html"), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn card_html(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let run = fetch(&app, &id, true).await?;
    let html = tokio::task::spawn_blocking(move || (run.id, card::render(&run)))
        .await
        .map_err(|e| ApiError::Internal(format!("card task: {e}")))?;
    let mut res = with_headers(
        html.1,
        "text/html; charset=utf-8",
        format!("inline; filename=\"active-damping-run-{}.html\"", html.0),
    )?;
    res.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CARD_CSP),
    );
    Ok(res)
}

/// Restore the run's settings on the live loop (every setting; a filter or plant change resets the run).
#[utoipa::path(post, path = "/api/runs/{id}/apply", params(schema::RunIdParam), request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::RunAppliedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn apply(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunApplied>, ApiError> {
    crate::server::http::body::no_body(body)?;
    let run = fetch(&app, &id, false).await?;
    let patch = SettingsPatch::from_json(&run.record.settings.to_json(), None)?;
    let (before, after) = app.settings.change(&patch)?;
    Ok(Json(RunApplied {
        id: run.id,
        settings: after,
        reset: after.needs_reset(&before),
    }))
}
