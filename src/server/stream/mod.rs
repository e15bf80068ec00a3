//! The WebSocket stream `/api/stream`: a `hello`, then the hub's frames as they come, its
//! consecutive samples batches joined two by two (`join`). A client that lags skips ahead (its
//! next samples frame says how many it missed); it is never waited for, and it is closed at
//! shutdown.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::{IntoResponse, Response};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::Instant;

use axum::Router;
use axum::routing::get;
use utoipa::OpenApi;

use crate::server::MAX_STREAM_CLIENTS;
use crate::server::http::error::{ApiError, FieldError};
use crate::server::http::state::AppState;
use crate::server::live::limits::Limits;
use crate::server::realtime::frames::Frame;
use crate::settings::Group;
use join::{JOIN_SAMPLES, JOIN_WAIT, Pending};
use wire::{Hello, StreamMsg};

mod join;
pub(crate) mod wire;

/// The stream's route (under `/api`).
pub(crate) fn routes() -> Router<AppState> {
    Router::new().route("/stream", get(stream))
}

#[derive(OpenApi)]
#[openapi(paths(stream))]
pub(crate) struct StreamDoc;

/// Largest message or frame a client may send [bytes] (clients send nothing but pongs and close).
const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
/// A ping this often; the browser answers it without the page's help.
const PING_EVERY: Duration = Duration::from_secs(10);
/// A client silent (no pong, nothing) for this long is gone.
const IDLE_LIMIT: Duration = Duration::from_secs(30);
/// A frame the client does not take within this long: it has stopped reading and is closed.
/// (A client that reads slowly is not: it lags, skips ahead and is told.)
const SEND_TIMEOUT: Duration = crate::server::IO_TIMEOUT;

/// WebSocket stream of samples (~25 frames/s of ~20 samples), events, metrics and loop health.
#[utoipa::path(get, path = "/api/stream", responses((status = 101, description = "WebSocket upgrade"), (status = 503, description = "Too many stream clients; try again later.", body = FieldError)))]
async fn stream(State(app): State<AppState>, ws: WebSocketUpgrade) -> Response {
    // The slot is taken before the upgrade, atomically, so a burst of upgrades cannot all pass
    // a check made before any of them is counted; it is given back when the client (or an
    // upgrade that never completes) is dropped.
    let Some(slot) = Slot::take(&app.hub.clients) else {
        // Counted; a warning at the 1st, 2nd, 4th, 8th … refusal, not a line per client.
        let n = app.hub.refused.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(
                "{n} stream client(s) refused so far: the cap of {MAX_STREAM_CLIENTS} is reached"
            );
        }
        return ApiError::Unavailable("too many stream clients; try again later").into_response();
    };
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| client(app, socket, slot))
}

/// One of the [`MAX_STREAM_CLIENTS`] stream slots, held while a client is connected.
struct Slot(Arc<AtomicU64>);

impl Slot {
    fn take(clients: &Arc<AtomicU64>) -> Option<Self> {
        clients
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < MAX_STREAM_CLIENTS).then_some(n + 1)
            })
            .ok()
            .map(|_| Self(clients.clone()))
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

fn hello(app: &AppState) -> String {
    let s = app.hub.lock();
    let settings = app.settings.get();
    StreamMsg::Hello(Hello {
        gains: settings.view(Group::Gains),
        config: settings.view(Group::Config),
        limits: Limits::new(),
        paused: s.paused,
        motion: s.metrics.and_then(|m| m.motion),
        motion_start_t: s.metrics.and_then(|m| m.motion_start_t),
        fault: s.fault,
        rerun_url: app.rerun.viewer_url.clone(),
        seq: s.latest.map(|l| l.seq),
    })
    .to_text()
}

async fn send(socket: &mut WebSocket, text: String) -> bool {
    matches!(
        tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Text(text.into()))).await,
        Ok(Ok(()))
    )
}

async fn client(app: AppState, mut socket: WebSocket, _slot: Slot) {
    let mut rx = app.hub.frames.subscribe();
    let mut shutdown = app.shutdown.clone();
    let mut expected: Option<u64> = None;
    let mut ping = tokio::time::interval(PING_EVERY);
    ping.reset();
    let mut last_heard = Instant::now();
    let mut pending = Pending::default();
    let flush_at = tokio::time::sleep(JOIN_WAIT);
    tokio::pin!(flush_at);
    let edges = app.edges.latest().map(|m| StreamMsg::Edges(m).to_text());
    if send(&mut socket, hello(&app)).await
        && (edges.is_none() || send(&mut socket, edges.unwrap_or_default()).await)
    {
        loop {
            tokio::select! {
                frame = rx.recv() => {
                    // Consecutive samples batches are held and joined (fewer, larger frames for
                    // the page to take in); anything else sends what is held first.
                    let (earlier, text) = match frame {
                        Ok(Frame::Samples { seq0, n, columns }) => {
                            let missed = expected.map_or(0, |e| seq0.saturating_sub(e));
                            expected = Some(seq0 + n);
                            let was_empty = pending.is_empty();
                            let earlier = pending.push(missed, seq0, n, columns);
                            if was_empty || earlier.is_some() {
                                flush_at.as_mut().reset(Instant::now() + JOIN_WAIT);
                            }
                            let full = (pending.len() >= JOIN_SAMPLES).then(|| pending.take());
                            (earlier, full.flatten())
                        }
                        Ok(Frame::Text(t)) => (pending.take(), Some(t.to_string())),
                        // Fell behind: skip ahead (the next samples frame reports the gap) and
                        // resynchronise with a fresh hello: the events it missed may matter.
                        Err(RecvError::Lagged(_)) => (pending.take(), Some(hello(&app))),
                        Err(RecvError::Closed) => break,
                    };
                    let mut ok = true;
                    for text in [earlier, text].into_iter().flatten() {
                        ok = ok && send(&mut socket, text).await;
                    }
                    if !ok {
                        break;
                    }
                }
                _ = flush_at.as_mut(), if !pending.is_empty() => {
                    if let Some(text) = pending.take()
                        && !send(&mut socket, text).await
                    {
                        break;
                    }
                }
                msg = socket.recv() => match msg {
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    Some(Ok(_)) => last_heard = Instant::now(),
                },
                _ = ping.tick() => {
                    if last_heard.elapsed() > IDLE_LIMIT {
                        break;
                    }
                    let ping = socket.send(Message::Ping(Vec::new().into()));
                    if !matches!(tokio::time::timeout(SEND_TIMEOUT, ping).await, Ok(Ok(()))) {
                        break;
                    }
                }
                _ = shutdown.changed() => {
                    let _ = socket.send(Message::Close(None)).await;
                    break;
                }
            }
        }
    }
}
