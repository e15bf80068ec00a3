//! The `/api/sweeps` handlers (post a grid, Monte Carlo or tune job, list the jobs, read one
//! with its results as they arrive, cancel) and `/api/studies` (the finished jobs the run
//! notebook recorded, also from the CLI). The jobs themselves run in `server::jobs`.

use std::collections::BTreeMap;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use utoipa::OpenApi;

use crate::notebook::{StoreError, StoredStudy, store::MAX_PAGE};
use crate::server::api::{AppState, json_body};
use crate::server::error::ApiError;
use crate::server::jobs::{MAX_QUEUED, Refused};
use crate::server::protocol::{
    self, FieldError, StudyDeleted, StudyList, SweepCreated, SweepJobBody, SweepList,
};
use crate::server::schema::{self, Statuses};

/// The routes (merged into the API router).
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/sweeps", get(list).post(create))
        .route("/sweeps/{id}", get(one).delete(cancel))
        .route("/studies", get(studies))
        .route("/studies/{id}", get(study).delete(delete_study))
}

/// The OpenAPI document of these routes (merged into the API's).
#[derive(OpenApi)]
#[openapi(
    paths(create, list, one, cancel, studies, study, delete_study),
    components(schemas(
        schema::SweepRequestSchema,
        schema::SweepCreatedSchema,
        schema::SweepJobSchema,
        schema::SweepListSchema,
        schema::StudyListSchema,
        schema::StudySchema,
        schema::StudyDeletedSchema
    )),
    modifiers(&Statuses)
)]
pub struct SweepsDoc;

fn no_job(id: &str) -> ApiError {
    ApiError::NotFound(FieldError::new(
        "id",
        format!("no sweep job {id:?} on this server"),
        "the id of a job the server holds (GET /api/sweeps)",
    ))
}

fn job_id(id: &str) -> Result<u64, ApiError> {
    id.parse::<u64>()
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| no_job(id))
}

/// Queues a grid, Monte Carlo or tune job over the current settings (plus a patch); 202
/// with its id. Runs below the loop's priority, one job at a time.
#[utoipa::path(post, path = "/api/sweeps", request_body = schema::SweepRequestSchema, responses((status = 202, body = schema::SweepCreatedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "An unknown field, a setting or range out of bounds, or a job over the server's budget; nothing queued.", body = FieldError), (status = 429, description = "The job queue is full; retry when a job finishes.", body = FieldError), (status = 503, description = "The server is stopping.", body = FieldError)))]
async fn create(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, Json<SweepCreated>), ApiError> {
    let v = json_body(body)?;
    let spec =
        protocol::parse_sweep_request(&v, &app.settings.get()).map_err(ApiError::Unprocessable)?;
    let job = app.jobs.submit(spec).map_err(|r| match r {
        Refused::QueueFull => ApiError::TooMany(5),
        Refused::Stopping => ApiError::Unavailable("the server is stopping"),
    })?;
    let body = job.body(usize::MAX);
    Ok((
        StatusCode::ACCEPTED,
        Json(SweepCreated {
            id: body.id,
            kind: body.kind,
            status: body.status,
            total: body.progress.total,
        }),
    ))
}

/// The jobs the server holds, newest first.
#[utoipa::path(get, path = "/api/sweeps", responses((status = 200, body = schema::SweepListSchema)))]
async fn list(State(app): State<AppState>) -> Json<SweepList> {
    Json(SweepList {
        jobs: app.jobs.list(),
        max_queued: MAX_QUEUED,
        threads: app.jobs.threads,
    })
}

fn since(q: &BTreeMap<String, String>) -> Result<usize, ApiError> {
    let mut since = 0;
    for (k, v) in q {
        match k.as_str() {
            // Any whole number: past the end (however far) means "nothing new".
            "since" if !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()) => {
                since = v.parse::<usize>().unwrap_or(usize::MAX)
            }
            "since" => {
                return Err(ApiError::BadRequest(FieldError::new(
                    "since",
                    format!("since = {v:?} is not a whole number"),
                    "0 ≤ since (the number of results you already have)",
                )));
            }
            "token" => {}
            other => {
                return Err(ApiError::BadRequest(FieldError::new(
                    other,
                    format!("unknown parameter {other:?}"),
                    "since",
                )));
            }
        }
    }
    Ok(since)
}

/// One job: status, progress and the results from `since` on (the summary or the tuner's
/// answer once done).
#[utoipa::path(get, path = "/api/sweeps/{id}", params(schema::JobIdParam, schema::SinceParam), responses((status = 200, body = schema::SweepJobSchema), (status = 400, description = "A bad query parameter.", body = FieldError), (status = 404, description = "No such job.", body = FieldError)))]
async fn one(
    State(app): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<BTreeMap<String, String>>,
) -> Result<Json<SweepJobBody>, ApiError> {
    let from = since(&q)?;
    let job = app.jobs.get(job_id(&id)?).ok_or_else(|| no_job(&id))?;
    Ok(Json(job.body(from)))
}

/// Cancels a job (queued: at once; running: within one lock-step batch); answers the job as
/// it is then, without results.
#[utoipa::path(delete, path = "/api/sweeps/{id}", params(schema::JobIdParam), request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::SweepJobSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such job.", body = FieldError)))]
async fn cancel(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<SweepJobBody>, ApiError> {
    crate::server::api::no_body(body)?;
    let job = app.jobs.cancel(job_id(&id)?).ok_or_else(|| no_job(&id))?;
    Ok(Json(job.body(usize::MAX)))
}

fn notebook(
    app: &AppState,
) -> Result<&std::sync::Arc<crate::server::runs::notebook::Notebook>, ApiError> {
    app.notebook.as_ref().ok_or_else(|| {
        ApiError::NotFound(FieldError::new(
            "db",
            "the run notebook is off (the server was started with --db none)",
            "start the server with --db PATH (or the default notebook) to record studies",
        ))
    })
}

fn no_study(id: &str) -> ApiError {
    ApiError::NotFound(FieldError::new(
        "id",
        format!("no study {id:?} in the notebook"),
        "the id of a recorded study (GET /api/studies)",
    ))
}

fn study_id(id: &str) -> Result<i64, ApiError> {
    id.parse::<i64>()
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| no_study(id))
}

async fn on_store<T: Send + 'static>(
    app: &AppState,
    f: impl FnOnce(&mut crate::notebook::Store) -> Result<T, StoreError> + Send + 'static,
) -> Result<T, ApiError> {
    notebook(app)?
        .with_store(f)
        .await
        .ok_or(ApiError::Unavailable("the run notebook is busy; try again"))?
        .map_err(|e| ApiError::Internal(e.to_string()))
}

/// The recorded studies (server jobs and `sweep`/`tune --db`), newest first, paginated.
#[utoipa::path(get, path = "/api/studies", params(schema::StudyListParams), responses((status = 200, body = schema::StudyListSchema), (status = 400, description = "A bad query parameter.", body = FieldError), (status = 404, description = "The notebook is off.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn studies(
    State(app): State<AppState>,
    Query(q): Query<BTreeMap<String, String>>,
) -> Result<Json<StudyList>, ApiError> {
    let (mut limit, mut offset) = (100u32, 0u64);
    for (k, v) in &q {
        let bad = |allowed: String| {
            ApiError::BadRequest(FieldError::new(
                k,
                format!("{k} = {v:?} is out of range"),
                allowed,
            ))
        };
        match k.as_str() {
            "limit" => {
                limit = v
                    .parse::<u32>()
                    .ok()
                    .filter(|n| (1..=MAX_PAGE).contains(n))
                    .ok_or_else(|| bad(format!("1 ≤ limit ≤ {MAX_PAGE} (integer)")))?
            }
            "offset" => {
                offset = v
                    .parse::<u64>()
                    .ok()
                    .filter(|n| *n <= crate::notebook::store::MAX_OFFSET)
                    .ok_or_else(|| {
                        bad(format!(
                            "0 ≤ offset ≤ {} (integer)",
                            crate::notebook::store::MAX_OFFSET
                        ))
                    })?
            }
            "token" => {}
            other => {
                return Err(ApiError::BadRequest(FieldError::new(
                    other,
                    format!("unknown parameter {other:?}"),
                    "limit, offset",
                )));
            }
        }
    }
    let (studies, total) = on_store(&app, move |s| s.list_studies(limit, offset)).await?;
    Ok(Json(StudyList { studies, total }))
}

/// One recorded study with its runs.
#[utoipa::path(get, path = "/api/studies/{id}", params(schema::StudyIdParam), responses((status = 200, body = schema::StudySchema), (status = 404, description = "No such study, or the notebook is off.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn study(
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<StoredStudy>, ApiError> {
    notebook(&app)?;
    let n = study_id(&id)?;
    on_store(&app, move |s| s.get_study(n))
        .await?
        .map(Json)
        .ok_or_else(|| no_study(&id))
}

/// Deletes a recorded study.
#[utoipa::path(delete, path = "/api/studies/{id}", params(schema::StudyIdParam), request_body = Option<schema::NoBodySchema>, responses((status = 200, body = schema::StudyDeletedSchema), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such study, or the notebook is off.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn delete_study(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<StudyDeleted>, ApiError> {
    crate::server::api::no_body(body)?;
    notebook(&app)?;
    let n = study_id(&id)?;
    if on_store(&app, move |s| s.delete_study(n)).await? {
        Ok(Json(StudyDeleted {
            id: n,
            deleted: true,
        }))
    } else {
        Err(no_study(&id))
    }
}
