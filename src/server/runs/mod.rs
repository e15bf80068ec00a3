//! The run notebook's API area: the `/api/notebook` and `/api/runs` handlers (list: filter,
//! sort, page; one run with its trace; note and tags; delete; CSV; the experiment card; `apply`,
//! a run's settings back onto the live loop through the same hand-off as the settings PATCH
//! handlers), their router and their OpenAPI document. `wire`: the messages and their derived
//! schemas; `notebook`: the database thread and the handle the handlers use off the async
//! workers. With `--db none` every route but `/api/notebook` answers 404 naming `db`.

pub mod notebook;
pub mod wire;

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use utoipa::OpenApi;

use self::notebook::Notebook;
use self::wire::{
    NotebookInfo, RunApplied, RunBody, RunDeleted, RunIdParam, RunList, RunListParams, RunPatch,
    SortOrder, UtoipaGaps,
};
use crate::notebook::record::TRACE_COLUMNS;
use crate::notebook::{ListQuery, Store, StoreError, StoredRun, card, sort_of};
use crate::server::http::body::NoBody;
use crate::server::http::body::{json_body, no_body};
use crate::server::http::error::{ApiError, FieldError};
use crate::server::http::large::{self, LARGE_429};
use crate::server::http::openapi::Statuses;
use crate::server::http::state::AppState;
use crate::server::realtime::frames::HISTORY_HEADER;
use crate::settings::SettingsPatch;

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
    components(schemas(NotebookInfo, RunBody, RunList, RunPatch, RunApplied, RunDeleted)),
    modifiers(&Statuses, &UtoipaGaps)
)]
pub struct RunsDoc;

const OFF: &str = "the run notebook is off (the server was started with --db none)";

fn notebook_of(app: &AppState) -> Result<&Arc<Notebook>, ApiError> {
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
    f: impl FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
) -> Result<T, ApiError> {
    nb.with_store(f)
        .await
        .ok_or(ApiError::Unavailable("the run notebook is busy; try again"))?
        .map_err(store_error)
}

async fn fetch(app: &AppState, id: &str, trace: bool) -> Result<StoredRun, ApiError> {
    let nb = notebook_of(app)?;
    let n = run_id(id)?;
    run_store(nb, move |s| s.get(n, trace))
        .await?
        .ok_or_else(|| not_found(id))
}

/// The list query from the URL's parameters, and the sort key it names.
fn list_query(q: &BTreeMap<String, String>) -> Result<(ListQuery, String), ApiError> {
    let p = RunListParams::from_query(q).map_err(ApiError::BadRequest)?;
    let mut out = ListQuery {
        trajectory: p.trajectory,
        tag: p.tag,
        ..ListQuery::default()
    };
    out.limit = p.limit.unwrap_or(out.limit);
    out.offset = p.offset.unwrap_or(out.offset);
    let sort = p.sort.unwrap_or_else(|| "started_at".to_string());
    let descending = p.order.unwrap_or_default() == SortOrder::Desc;
    out.sort = sort_of(&sort, descending).expect("a listed key");
    Ok((out, sort))
}

/// Whether the server records runs (`--db`), the file, and what went wrong lately (always 200).
#[utoipa::path(get, path = "/api/notebook", operation_id = "notebook_info", responses((status = 200, body = NotebookInfo)))]
async fn info(State(app): State<AppState>) -> Json<NotebookInfo> {
    Json(NotebookInfo {
        enabled: app.notebook.is_some(),
        status: app.notebook.as_ref().map(|n| n.status()),
    })
}

/// Recorded runs, newest first (or sorted by any metric), with filters and pages.
#[utoipa::path(get, path = "/api/runs", operation_id = "list_runs", params(RunListParams), responses((status = 200, body = RunList), (status = 400, description = "A parameter is unknown, out of range or not one of the options.", body = FieldError), (status = 404, description = "The notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn list(
    State(app): State<AppState>,
    q: Result<Query<BTreeMap<String, String>>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<RunList>, ApiError> {
    let Query(q) = q.map_err(|e| ApiError::BadRequest(FieldError::general(e.body_text())))?;
    let nb = notebook_of(&app)?;
    let (query, sort) = list_query(&q)?;
    let (limit, offset, descending) = (query.limit, query.offset, query.sort.descending);
    let page = run_store(nb, move |s| s.list(&query)).await?;
    Ok(Json(RunList {
        runs: page.runs.into_iter().map(RunBody::from).collect(),
        total: page.total,
        limit,
        offset,
        sort,
        order: if descending {
            SortOrder::Desc
        } else {
            SortOrder::Asc
        },
        notebook: nb.status(),
    }))
}

/// One run with its 50 Hz trace, streamed as a large answer (its readers share one copy).
#[utoipa::path(get, path = "/api/runs/{id}", operation_id = "get_run", params(RunIdParam), responses((status = 200, body = RunBody), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 429, description = LARGE_429, body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn one(State(app): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let (permit, bytes) = snapshot(&app, &id, false).await?;
    large::respond(permit, "application/json", None, large::Slices(bytes))
}

/// A place among the large answers and the run's bytes (JSON, or with `csv` its CSV), shared
/// with the other readers of the same run.
async fn snapshot(app: &AppState, id: &str, csv: bool) -> Result<(large::Permit, Bytes), ApiError> {
    notebook_of(app)?;
    let n = run_id(id)?;
    let permit = app.large.admit()?;
    let cell = app
        .run_snapshots
        .get((n, csv), || async {
            let nb = notebook_of(app)?;
            let Some(run) = run_store(nb, move |s| s.get(n, true)).await? else {
                return Ok(None);
            };
            let bytes = tokio::task::spawn_blocking(move || {
                if csv {
                    Ok(run_csv(&run).into_bytes())
                } else {
                    serde_json::to_vec(&RunBody::from(run)).map_err(|e| e.to_string())
                }
            })
            .await
            .map_err(|e| ApiError::Internal(format!("run task: {e}")))?
            .map_err(ApiError::Internal)?;
            Ok::<_, ApiError>(Some(Bytes::from(bytes)))
        })
        .await?;
    let bytes = cell.get().cloned().flatten().ok_or_else(|| not_found(id))?;
    Ok((permit, bytes))
}

/// The run's CSV: its `#` comment line, then its trace with a header giving each column its
/// unit the way `GET /api/history`'s does.
fn run_csv(run: &StoredRun) -> String {
    let trace = run.trace.clone().unwrap_or_default().csv();
    let rows = trace.split_once('\n').map_or("", |(_, rows)| rows);
    format!(
        "{}{}\n{rows}",
        run.record.csv_comment(run.id),
        trace_header()
    )
}

/// The trace's CSV header: each of [`TRACE_COLUMNS`] with the unit the history header
/// ([`HISTORY_HEADER`], the one declaration of the columns' units) gives it.
pub(crate) fn trace_header() -> String {
    TRACE_COLUMNS
        .iter()
        .map(|&c| {
            HISTORY_HEADER
                .split(',')
                .find(|h| h.split(" [").next() == Some(c))
                .unwrap_or(c)
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Set a run's note and/or tags (`{"note": "…", "tags": ["…"]}`).
#[utoipa::path(patch, path = "/api/runs/{id}", operation_id = "annotate_run", params(RunIdParam), request_body = RunPatch, responses((status = 200, body = RunBody), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 422, description = "No field, an unknown field, or a note or tag that is too long or has characters that are not allowed.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn annotate(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunBody>, ApiError> {
    let nb = notebook_of(&app)?;
    let n = run_id(&id)?;
    let patch = RunPatch::from_json(&json_body(body)?).map_err(ApiError::Unprocessable)?;
    let (note, tags) = (patch.note, patch.tags);
    let run = run_store(nb, move |s| s.annotate(n, note.as_deref(), tags.as_deref()))
        .await?
        .ok_or_else(|| not_found(&id))?;
    forget(&app, n);
    Ok(Json(run.into()))
}

/// Delete a run with its trace.
#[utoipa::path(delete, path = "/api/runs/{id}", operation_id = "delete_run", params(RunIdParam), request_body = Option<NoBody>, responses((status = 200, body = RunDeleted), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn remove(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunDeleted>, ApiError> {
    no_body(body)?;
    let nb = notebook_of(&app)?;
    let n = run_id(&id)?;
    let deleted = run_store(nb, move |s| s.delete(n)).await?;
    forget(&app, n);
    if !deleted {
        return Err(not_found(&id));
    }
    Ok(Json(RunDeleted {
        id: n,
        deleted: true,
    }))
}

/// The next reader of run `n` reads it afresh (after a change or a delete).
fn forget(app: &AppState, n: i64) {
    app.run_snapshots.forget(&(n, false));
    app.run_snapshots.forget(&(n, true));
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

/// The run's 50 Hz trace as CSV: one `#` comment line (run id, direction, start_q, Kbd,
/// settling), then `t [s],y_b [m],y_b_twin [m],q1 [rad],…,tip_y [m]`; streamed as a large answer.
#[utoipa::path(get, path = "/api/runs/{id}/csv", operation_id = "run_csv", params(RunIdParam), responses((status = 200, description = "CSV: one `#` comment line (run id, direction such as `cubic (1,1) → (0,0)`, start_q, Kbd, settling or `did not settle`), then a header with each column's unit as in GET /api/history (`t [s],y_b [m],y_b_twin [m],q1 [rad],q2 [rad],q1_d [rad],q2_d [rad],tau1 [N m],tau2 [N m],tip_x [m],tip_y [m]`; t is the time since the motion start) and one row per 20 ms", content_type = "text/csv"), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 429, description = LARGE_429, body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn csv(State(app): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let (permit, bytes) = snapshot(&app, &id, true).await?;
    large::respond(
        permit,
        "text/csv; charset=utf-8",
        Some(format!(
            "attachment; filename=\"active-damping-run-{}.csv\"",
            run_id(&id)?
        )),
        large::Slices(bytes),
    )
}

/// Content-Security-Policy of a card: its own inline styles, nothing else (no scripts at all).
const CARD_CSP: &str =
    "default-src 'none'; style-src 'unsafe-inline'; frame-ancestors 'none'; sandbox";

/// The run's experiment card: one self-contained HTML file (settings, metrics, inline SVG
/// plots, the headless command that reproduces it).
#[utoipa::path(get, path = "/api/runs/{id}/card", operation_id = "run_card", params(RunIdParam), responses((status = 200, description = "A self-contained HTML page", content_type = "text/html"), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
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
#[utoipa::path(post, path = "/api/runs/{id}/apply", operation_id = "apply_run", params(RunIdParam), request_body = Option<NoBody>, responses((status = 200, body = RunApplied), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 404, description = "No such run, or the notebook is off (--db none; `field` is `db`).", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn apply(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<RunApplied>, ApiError> {
    no_body(body)?;
    let run = fetch(&app, &id, false).await?;
    let patch = SettingsPatch::from_json(&run.record.settings.to_json(), None)?;
    let (before, after) = app.settings.change_blocking(&patch).await?;
    Ok(Json(RunApplied {
        id: run.id,
        settings: after,
        reset: after.needs_reset(&before),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every operation has its own id (a generated client gets one function per route), and
    /// every `$ref` of the document names a schema it carries.
    #[test]
    fn operations_have_unique_ids_and_refs_resolve() {
        let doc = serde_json::to_value(RunsDoc::openapi()).unwrap();
        if let Ok(path) = std::env::var("RUNS_OPENAPI_OUT") {
            std::fs::write(path, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
        }
        let mut ids = Vec::new();
        for item in doc["paths"].as_object().unwrap().values() {
            for op in item.as_object().unwrap().values() {
                ids.push(op["operationId"].as_str().unwrap().to_string());
                for p in op["parameters"].as_array().into_iter().flatten() {
                    assert!(p["description"].is_string(), "{p}");
                }
            }
        }
        ids.sort();
        assert_eq!(
            ids,
            [
                "annotate_run",
                "apply_run",
                "delete_run",
                "get_run",
                "list_runs",
                "notebook_info",
                "run_card",
                "run_csv"
            ]
        );
        let text = doc.to_string();
        let schemas = doc["components"]["schemas"].as_object().unwrap();
        for r in text.split("\"#/components/schemas/").skip(1) {
            let name = &r[..r.find('"').unwrap()];
            assert!(schemas.contains_key(name), "no schema {name}");
        }
        for name in [
            "Run",
            "RunList",
            "RunPatch",
            "RunApplied",
            "RunDeleted",
            "NotebookInfo",
        ] {
            assert!(schemas.contains_key(name), "{name}");
        }
    }
}
