//! The sweeps area: the `/api/sweeps` handlers (post a grid, Monte Carlo, tune or compare job,
//! list the jobs, read one with its results as they arrive, cancel), `/api/studies` (the
//! finished jobs the run notebook recorded, also from the CLI), their router and OpenAPI
//! document. The jobs run in [`jobs`]; the body is read in [`request`], the answers are in
//! [`wire`].

pub mod jobs;
pub mod request;
pub mod wire;

use std::collections::BTreeMap;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::routing::get;
use axum::{Json, Router};
use utoipa::openapi::Required;
use utoipa::openapi::path::{Parameter, ParameterBuilder, ParameterIn};
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::{IntoParams, OpenApi};

use crate::notebook::{StoreError, StoredStudy, store::MAX_PAGE};
use crate::server::http::body::NoBody as NoBodySchema;
use crate::server::http::body::json_body;
use crate::server::http::error::{ApiError, FieldError};
use crate::server::http::large::{self, LARGE_429};
use crate::server::http::openapi::Statuses;
use crate::server::http::state::AppState;
use jobs::{MAX_QUEUED, Refused};
use request::SweepRequest;
use wire::{StudyDeleted, StudyList, SweepCreated, SweepJobBody, SweepList};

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
        SweepRequest,
        SweepCreated,
        SweepJobBody,
        crate::study::compare::CompareResult,
        SweepList,
        StudyList,
        StoredStudy,
        StudyDetail,
        StudyDeleted
    )),
    modifiers(&Statuses)
)]
pub struct SweepsDoc;

/// `GET /api/studies/{id}`'s answer: a [`StoredStudy`] that always carries its runs (the
/// list's entries share the type but leave them out).
struct StudyDetail;

impl utoipa::PartialSchema for StudyDetail {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{AllOfBuilder, ObjectBuilder};
        AllOfBuilder::new()
            .item(utoipa::openapi::Ref::from_schema_name("Study"))
            .item(ObjectBuilder::new().required("results"))
            .description(Some("A recorded study with its runs."))
            .into()
    }
}

impl utoipa::ToSchema for StudyDetail {}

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

/// Queues a grid, Monte Carlo, tune or compare job over the current settings (plus a patch); 202
/// with its id. Runs below the loop's priority, one job at a time.
#[utoipa::path(post, path = "/api/sweeps", operation_id = "create_sweep", request_body = SweepRequest, responses((status = 202, body = SweepCreated), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "An unknown field, a setting or range out of bounds, or a job over the server's budget; nothing queued.", body = FieldError), (status = 429, description = "The job queue is full; retry when a job finishes.", body = FieldError), (status = 503, description = "The server is stopping, or the run notebook cannot store the job.", body = FieldError)))]
async fn create(
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, Json<SweepCreated>), ApiError> {
    let v = json_body(body)?;
    let spec = SweepRequest::from_json(&v)
        .and_then(|r| r.job(&app.settings.get()))
        .map_err(ApiError::Unprocessable)?;
    // Off the async workers: accepting a job writes its notebook row.
    let jobs = app.jobs.clone();
    let job = tokio::task::spawn_blocking(move || jobs.submit(spec))
        .await
        .map_err(|e| ApiError::Internal(format!("job submission failed: {e}")))?
        .map_err(|r| match r {
            Refused::QueueFull => ApiError::TooMany(5),
            Refused::Stopping => ApiError::Unavailable("the server is stopping"),
            Refused::Notebook => ApiError::Unavailable(
                "the run notebook cannot store the job (full disk or read-only file; see the server's log); nothing queued",
            ),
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
#[utoipa::path(get, path = "/api/sweeps", operation_id = "list_sweeps", responses((status = 200, body = SweepList)))]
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
/// answer once done), streamed as a large answer.
#[utoipa::path(get, path = "/api/sweeps/{id}", operation_id = "get_sweep", params(JobIdParam, SinceParam), responses((status = 200, body = SweepJobBody), (status = 400, description = "A bad query parameter.", body = FieldError), (status = 404, description = "No such job.", body = FieldError), (status = 429, description = LARGE_429, body = FieldError)))]
async fn one(
    State(app): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<BTreeMap<String, String>>,
) -> Result<Response, ApiError> {
    let from = since(&q)?;
    let job = app.jobs.get(job_id(&id)?).ok_or_else(|| no_job(&id))?;
    let permit = app.large.admit()?;
    let (head, range) = job.head(from);
    let first = range.start;
    let rows = large::json_with_rows(&head, "results", range, move |r, out| {
        job.with_results(r.clone(), |rows| {
            rows.iter()
                .zip(r)
                .try_for_each(|(row, i)| large::json_element(row, i == first, out))
        })
    })?;
    large::respond(permit, "application/json", None, rows)
}

/// Cancels a job (queued: at once; running: within one lock-step batch); answers the job as
/// it is then, without results.
#[utoipa::path(delete, path = "/api/sweeps/{id}", operation_id = "cancel_sweep", params(JobIdParam), request_body = Option<NoBodySchema>, responses((status = 200, body = SweepJobBody), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such job.", body = FieldError)))]
async fn cancel(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<SweepJobBody>, ApiError> {
    crate::server::http::body::no_body(body)?;
    let n = job_id(&id)?;
    // Off the async workers: a cancelled job's row is written.
    let jobs = app.jobs.clone();
    let job = tokio::task::spawn_blocking(move || jobs.cancel(n))
        .await
        .map_err(|e| ApiError::Internal(format!("job cancel failed: {e}")))?
        .ok_or_else(|| no_job(&id))?;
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
#[utoipa::path(get, path = "/api/studies", operation_id = "list_studies", params(StudyListParams), responses((status = 200, body = StudyList), (status = 400, description = "A bad query parameter.", body = FieldError), (status = 404, description = "The notebook is off.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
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

/// One recorded study with its runs, streamed as a large answer (its readers share one copy).
#[utoipa::path(get, path = "/api/studies/{id}", operation_id = "get_study", params(StudyIdParam), responses((status = 200, body = StudyDetail), (status = 404, description = "No such study, or the notebook is off.", body = FieldError), (status = 429, description = LARGE_429, body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn study(State(app): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    notebook(&app)?;
    let n = study_id(&id)?;
    let permit = app.large.admit()?;
    let bytes = app
        .study_snapshots
        .get(n, || async {
            let Some(study) = on_store(&app, move |s| s.get_study(n)).await? else {
                return Ok(None);
            };
            // Tens of ms for a 10,000-run study: off the async workers.
            let bytes = tokio::task::spawn_blocking(move || serde_json::to_vec(&study))
                .await
                .map_err(|e| ApiError::Internal(format!("study task: {e}")))?
                .map_err(|e| ApiError::Internal(e.to_string()))?;
            Ok::<_, ApiError>(Some(Bytes::from(bytes)))
        })
        .await?;
    let bytes = bytes
        .get()
        .cloned()
        .flatten()
        .ok_or_else(|| no_study(&id))?;
    large::respond(permit, "application/json", None, large::Slices(bytes))
}

/// Deletes a recorded study.
#[utoipa::path(delete, path = "/api/studies/{id}", operation_id = "delete_study", params(StudyIdParam), request_body = Option<NoBodySchema>, responses((status = 200, body = StudyDeleted), (status = 400, description = "Malformed JSON or an unreadable body.", body = FieldError), (status = 422, description = "The body is not empty, `{}` or `null`.", body = FieldError), (status = 404, description = "No such study, or the notebook is off.", body = FieldError), (status = 503, description = "The notebook is busy; try again.", body = FieldError), (status = 500, description = "The database failed (logged).", body = FieldError)))]
async fn delete_study(
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<StudyDeleted>, ApiError> {
    crate::server::http::body::no_body(body)?;
    notebook(&app)?;
    let n = study_id(&id)?;
    if on_store(&app, move |s| s.delete_study(n)).await? {
        app.study_snapshots.forget(&n);
        Ok(Json(StudyDeleted {
            id: n,
            deleted: true,
        }))
    } else {
        Err(no_study(&id))
    }
}

/// An integer parameter `name` in `at`, from `min` (to `max`, if given).
fn integer_param(
    name: &str,
    at: ParameterIn,
    description: &str,
    min: u64,
    max: Option<u64>,
) -> Parameter {
    ParameterBuilder::new()
        .name(name)
        .parameter_in(at.clone())
        .required(if matches!(at, ParameterIn::Path) {
            Required::True
        } else {
            Required::False
        })
        .description(Some(description))
        .schema(Some(
            ObjectBuilder::new()
                .schema_type(Type::Integer)
                .minimum(Some(min as f64))
                .maximum(max.map(|m| m as f64)),
        ))
        .build()
}

/// The `{id}` of `/api/sweeps/{id}`.
struct JobIdParam;

impl IntoParams for JobIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![integer_param(
            "id",
            ParameterIn::Path,
            "Job id (GET /api/sweeps); an unknown one is answered 404",
            1,
            None,
        )]
    }
}

/// `?since=N` of `GET /api/sweeps/{id}`.
struct SinceParam;

impl IntoParams for SinceParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![integer_param(
            "since",
            ParameterIn::Query,
            "Results you already have: the answer lists the results from this index on (default 0)",
            0,
            None,
        )]
    }
}

/// The `{id}` of `/api/studies/{id}`.
struct StudyIdParam;

impl IntoParams for StudyIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![integer_param(
            "id",
            ParameterIn::Path,
            "Study id (GET /api/studies); an unknown one is answered 404",
            1,
            None,
        )]
    }
}

/// The query of `GET /api/studies`.
struct StudyListParams;

impl IntoParams for StudyListParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![
            integer_param(
                "limit",
                ParameterIn::Query,
                "Page size (default 100)",
                1,
                Some(MAX_PAGE as u64),
            ),
            integer_param(
                "offset",
                ParameterIn::Query,
                "Studies skipped (default 0)",
                0,
                Some(crate::notebook::store::MAX_OFFSET),
            ),
        ]
    }
}
