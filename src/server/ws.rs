//! The WebSocket stream `/api/stream`: a `hello`, then the hub's frames as they come. A client
//! that lags skips ahead (its next samples frame says how many it missed); it is never waited
//! for, and it is closed at shutdown.

use std::sync::atomic::Ordering;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use tokio::sync::broadcast::error::RecvError;

use crate::server::api::AppState;
use crate::server::hub::Frame;
use crate::server::protocol::{Hello, Limits, StreamMsg, samples_frame};
use crate::settings::Group;

/// Largest message a client may send [bytes] (clients send nothing but pings and close).
const MAX_CLIENT_MESSAGE: usize = 64 * 1024;

/// WebSocket stream of samples (~50 frames/s), events, metrics and loop health.
#[utoipa::path(get, path = "/api/stream", responses((status = 101, description = "WebSocket upgrade")))]
pub async fn stream(State(app): State<AppState>, ws: WebSocketUpgrade) -> Response {
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| client(app, socket))
}

fn hello(app: &AppState) -> String {
    let s = app.hub.lock();
    let settings = *app.settings.borrow();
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

async fn client(app: AppState, mut socket: WebSocket) {
    let mut rx = app.hub.frames.subscribe();
    app.hub.clients.fetch_add(1, Ordering::Relaxed);
    let hello = hello(&app);
    let mut shutdown = app.shutdown.clone();
    let mut expected: Option<u64> = None;
    if socket.send(Message::Text(hello.into())).await.is_ok() {
        loop {
            tokio::select! {
                frame = rx.recv() => {
                    let text = match frame {
                        Ok(Frame::Samples { seq0, n, columns }) => {
                            let missed = expected.map_or(0, |e| seq0.saturating_sub(e));
                            expected = Some(seq0 + n);
                            samples_frame(missed, &columns)
                        }
                        Ok(Frame::Text(t)) => t.to_string(),
                        // Fell behind: skip ahead; the next samples frame reports the gap.
                        Err(RecvError::Lagged(_)) => continue,
                        Err(RecvError::Closed) => break,
                    };
                    if socket.send(Message::Text(text.into())).await.is_err() {
                        break;
                    }
                }
                msg = socket.recv() => match msg {
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    Some(Ok(_)) => {}
                },
                _ = shutdown.changed() => {
                    let _ = socket.send(Message::Close(None)).await;
                    break;
                }
            }
        }
    }
    app.hub.clients.fetch_sub(1, Ordering::Relaxed);
}
