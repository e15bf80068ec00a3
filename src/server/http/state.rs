//! What the handlers share (`AppState`), and how a handler asks the loop thread for something
//! (a bounded, deadline-stamped command and its one-shot reply).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};

use crate::server::http::access::Access;
use crate::server::http::error::ApiError;
use crate::server::realtime::handoff::SettingsIn;
use crate::server::realtime::hub::Hub;
use crate::server::realtime::rt::{Command, Envelope, Shared};
use crate::telemetry::RerunInfo;

/// What the handlers share.
#[derive(Clone)]
pub struct AppState {
    /// The simulated Kbd edges of the dashboard's motions.
    pub edges: Arc<crate::server::analysis::edges::EdgeWatch>,
    /// The live stability analysis.
    pub analyst: Arc<crate::server::analysis::cache::Analyst>,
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
    /// At most this many large answers are sent at once (`http::large`).
    pub large: Arc<crate::server::http::large::Large>,
    /// The studies being sent (`GET /api/studies/{id}`'s bytes), shared by their readers.
    pub study_snapshots: Arc<Snapshots<i64>>,
    /// The runs being sent (`GET /api/runs/{id}` and its CSV: id, is-CSV), shared likewise.
    pub run_snapshots: Arc<Snapshots<(i64, bool)>>,
    /// Tells WebSocket tasks to close at shutdown.
    pub shutdown: watch::Receiver<bool>,
    /// Rerun mode and viewer URL, for `GET /api/rerun`.
    pub rerun: Arc<RerunInfo>,
    /// The run notebook (`None`: `--db none`).
    pub notebook: Option<Arc<crate::server::runs::notebook::Notebook>>,
    /// Sweep and tune jobs.
    pub jobs: Arc<crate::server::sweeps::jobs::Jobs>,
}

/// Answers by key as their readers share them while they are sent (`None`: no such thing).
pub type Snapshots<K> = crate::server::http::large::Shared<K, Option<axum::body::Bytes>>;

pub(crate) async fn ask<T>(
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
