//! The live server: owns the threads, channels and I/O around the pure closed loop. Entry
//! point `run(listener, options, shutdown)` (mini-redis style); the binary sets up tracing,
//! the token and the runtime. Nothing here parses the command line or calls Rerun directly.
//!
//! Files: `rt` (the 500 Hz loop thread), `hub` (drains the loop's rings, fans out),
//! `api` (router, middleware, handlers), `ws` (the stream), `protocol` (every wire message),
//! `error` (`ApiError`), `assets` (the embedded dashboard), `schema` (OpenAPI schemas of the
//! settings views, generated from the settings table).
//!
//! | channel | from → to | kind | when full |
//! |---|---|---|---|
//! | settings (`watch<Settings>`) | HTTP handlers → loop thread | last value wins | n/a: slider spam collapses |
//! | commands (`mpsc`, 64) | HTTP handlers → loop thread | bounded, `try_recv` in the loop | handler answers 503 |
//! | command replies (`oneshot`) | loop thread → handler | one value | n/a |
//! | samples (`rtrb`, 8192 ≈ 16 s) | loop thread → hub task | lock-free SPSC ring | sample dropped and counted |
//! | events (`rtrb`, 1024) | loop thread → hub task | lock-free SPSC ring | event dropped and counted |
//! | frames (`broadcast`, 256 ≈ 4.6 s) | hub task → WebSocket clients | serialised once, fan-out | a lagging client skips ahead and is told how many samples it missed |
//! | batches (`sync_channel`, 64) | hub task → Rerun thread | bounded, `try_send` | batch dropped and counted |
//! | shutdown (`watch<bool>`) | main → hub, clients | flag | n/a |
//!
//! The loop thread touches only its own receivers/producers and the atomics in
//! [`rt::Shared`]; the hub's mutex is shared by async tasks only, and is never held across I/O.

pub mod api;
pub mod assets;
pub mod error;
pub mod hub;
pub mod protocol;
pub mod rt;
pub mod schema;
pub mod ws;

use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::Context;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

use crate::settings::Settings;
use crate::telemetry::{self, RerunInfo};
use api::AppState;

/// Server options beyond the listener.
#[derive(Debug, Clone, Default)]
pub struct ServerOptions {
    /// Bearer token for mutating requests.
    pub token: Option<String>,
    /// Rerun configuration (default: off).
    pub rerun: telemetry::RerunOptions,
    /// Initial settings (default: the spec's).
    pub settings: Settings,
}

/// A started server core: the loop thread, the hub task and the Rerun sink behind a router.
/// Tests drive `app` with `tower::ServiceExt::oneshot`; [`run`] serves it on a socket.
pub struct Running {
    /// The router with all middleware.
    pub app: axum::Router,
    stop: watch::Sender<bool>,
    shared: Arc<rt::Shared>,
    loop_thread: std::thread::JoinHandle<()>,
    hub_task: tokio::task::JoinHandle<()>,
    sink: Option<telemetry::Sink>,
}

/// Starts the loop thread, the hub and the Rerun sink (inside a tokio runtime).
pub fn start(opts: ServerOptions) -> anyhow::Result<Running> {
    let (settings_tx, settings_rx) = watch::channel(opts.settings);
    let (cmd_tx, cmd_rx) = mpsc::channel(rt::COMMAND_QUEUE);
    let (sample_tx, sample_rx) = rtrb::RingBuffer::new(rt::SAMPLE_RING);
    let (event_tx, event_rx) = rtrb::RingBuffer::new(rt::EVENT_RING);
    let (stop_tx, stop_rx) = watch::channel(false);
    let shared = Arc::new(rt::Shared::default());
    let hub = hub::Hub::new();

    let sink = telemetry::start(&opts.rerun).context("starting the Rerun sink")?;
    let rerun_info = sink.as_ref().map_or_else(
        || RerunInfo {
            mode: "off".into(),
            ..Default::default()
        },
        |s| s.info.clone(),
    );
    let loop_thread = rt::spawn(rt::Parts {
        settings: settings_rx,
        commands: cmd_rx,
        samples: sample_tx,
        events: event_tx,
        shared: shared.clone(),
    })
    .context("starting the loop thread")?;
    let hub_task = tokio::spawn(hub::run(
        hub.clone(),
        shared.clone(),
        sample_rx,
        event_rx,
        sink.as_ref().map(|s| s.batches.clone()),
        stop_rx.clone(),
    ));
    let state = AppState {
        settings: settings_tx,
        commands: cmd_tx,
        hub,
        shared: shared.clone(),
        token: opts.token.map(Into::into),
        shutdown: stop_rx,
        rerun: Arc::new(rerun_info),
    };
    Ok(Running {
        app: api::app(state),
        stop: stop_tx,
        shared,
        loop_thread,
        hub_task,
        sink,
    })
}

impl Running {
    /// Orderly stop: close the streams, stop and join the loop, drain the hub, flush Rerun.
    pub async fn stop(self) -> anyhow::Result<()> {
        let _ = self.stop.send(true);
        self.shared.stop.store(true, Ordering::Relaxed);
        let _ = tokio::task::spawn_blocking(move || self.loop_thread.join()).await;
        let _ = self.hub_task.await;
        if let Some(s) = self.sink {
            tokio::task::spawn_blocking(move || s.finish())
                .await
                .context("joining the Rerun sink")?;
        }
        Ok(())
    }
}

/// Runs the server on `listener` until `shutdown` resolves: stop accepting, close the streams,
/// stop and join the loop thread, flush the Rerun sink, return.
pub async fn run(
    listener: TcpListener,
    opts: ServerOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let addr = listener.local_addr()?;
    let shown: IpAddr = if addr.ip().is_unspecified() {
        IpAddr::from([127, 0, 0, 1])
    } else {
        addr.ip()
    };
    let query = opts
        .token
        .as_ref()
        .map_or(String::new(), |t| format!("?token={t}"));
    let running = start(opts)?;
    // Last start-up line, after any Rerun lines: the one URL a user needs.
    println!(
        "Dashboard: http://{}/{query}",
        SocketAddr::new(shown, addr.port())
    );
    let stop = running.stop.clone();
    let listener = axum::serve::ListenerExt::tap_io(listener, tune_socket);
    let served = axum::serve(
        listener,
        running
            .app
            .clone()
            .into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(async move {
        shutdown.await;
        // Close the WebSocket streams too, or graceful shutdown would wait for them.
        let _ = stop.send(true);
    })
    .await;
    running.stop().await?;
    served.context("serving HTTP")
}

/// Kernel send buffer per connection [bytes]: ~1.5 s of stream. A client that stops reading
/// fills it quickly, so the broadcast queue (not the kernel) absorbs the backlog and the
/// client is skipped ahead and told; it also bounds the memory a stalled client pins.
pub const SEND_BUFFER: usize = 256 * 1024;

/// Per-connection socket options: no Nagle delay (frames are already batched at 50 Hz), and a
/// bounded send buffer.
pub fn tune_socket(tcp: &mut tokio::net::TcpStream) {
    let _ = tcp.set_nodelay(true);
    let _ = socket2::SockRef::from(&*tcp).set_send_buffer_size(SEND_BUFFER);
}
