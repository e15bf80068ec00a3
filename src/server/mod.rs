//! The live server: owns the threads, channels and I/O around the pure closed loop. Entry
//! point `run(listener, options, shutdown)` (mini-redis style); the binary sets up tracing,
//! the token and the runtime. Nothing here parses the command line or calls Rerun directly.
//!
//! Layout, by what changes together: `realtime` (the 500 Hz loop thread, the settings
//! hand-off, the hub that fans its samples out, the frames), `http` (shared state, body
//! readers, errors, access rules, the embedded dashboard, the OpenAPI document's shared
//! parts), `app` (the router: every area's routes and the middleware), and one module per API
//! area holding its handlers, wire types and schemas together: `live` (gains, config,
//! motions, commands, state, metrics, history), `stream` (the WebSocket), `analysis`,
//! `runs` (the notebook) and `sweeps` (sweep, tune and study jobs). `protocol` re-exports
//! every area's wire types for the one-place view.
//!
//! | channel | from → to | kind | when full |
//! |---|---|---|---|
//! | settings (`handoff`: triple buffer) | HTTP handlers → loop thread | last value wins, wait-free for the loop | n/a: slider spam collapses |
//! | commands (`mpsc`, 64, with a deadline) | HTTP handlers → loop thread | bounded, `try_recv` in the loop; past its deadline a command is dropped | handler answers 503 |
//! | command replies (`oneshot`) | loop thread → handler | one value | n/a |
//! | samples (`rtrb`, 8192 ≈ 16 s) | loop thread → hub task | lock-free SPSC ring | sample dropped and counted |
//! | events (`rtrb`, 1024) | loop thread → hub task | lock-free SPSC ring | event dropped and counted (latched state restores the ones that matter) |
//! | latched state (triple buffer) | loop thread → hub task | fault, paused, resets; newest wins | n/a |
//! | frames (`broadcast`, 256 ≈ 4.6 s) | hub task → WebSocket clients | serialised once, fan-out | a lagging client skips ahead, is told how many samples it missed, and gets a fresh `hello` |
//! | batches (`sync_channel`, 64) | hub task → Rerun thread | bounded, `try_send` | batch dropped and counted |
//! | analysis (`Mutex` cache + hub frames) | analysis task (blocking pool) → handlers, WebSocket clients | latest only; recomputed when settings or hold posture change | n/a |
//! | finished runs (`sync_channel`, 16) | hub task (recorder) → notebook thread | bounded, `try_send` | run dropped, counted and announced |
//! | close (`watch<bool>`) | `run` → WebSocket clients, analysis task | flag | n/a |
//! | hub stop (`watch<bool>`) | `Running::stop` → hub, after the loop is joined | flag | n/a |
//!
//! The loop thread touches only its own receivers/producers and the atomics in
//! [`rt::Shared`]; the hub's mutex is shared by async tasks only, and is never held across I/O.
//!
//! Connections (`run`): HTTP/1.1 only, at most [`MAX_CONNECTIONS`] (beyond: a canned 503);
//! request headers within [`HEADER_TIMEOUT`] (also the keep-alive idle limit); a socket that
//! neither reads nor writes for [`IO_TIMEOUT`] is closed (a client that stops reading a body,
//! a dead peer); graceful shutdown waits at most [`SHUTDOWN_GRACE`] for in-flight requests.

mod analysis;
mod app;
mod http;
mod live;
pub mod protocol;
mod realtime;
mod runs;
mod stream;
mod sweeps;

/// Threads of the sweep-job pool when `--sweep-threads` is not given.
pub use sweeps::jobs::default_threads as default_sweep_threads;

use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, mpsc, watch};

use crate::settings::Settings;
use crate::telemetry::{self, RerunInfo};
use http::state::AppState;
use realtime::{handoff, hub, rt};

/// Most simultaneous connections; more get a canned 503 and are closed.
pub const MAX_CONNECTIONS: usize = 256;
/// Most WebSocket clients; more get 503.
pub const MAX_STREAM_CLIENTS: u64 = 64;
/// Time a client has to send a request's headers; also how long an idle keep-alive
/// connection stays open.
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(10);
/// A socket that makes no read or write progress for this long is closed.
pub const IO_TIMEOUT: Duration = Duration::from_secs(30);
/// How long shutdown waits for in-flight requests.
pub const SHUTDOWN_GRACE: Duration = Duration::from_millis(500);
/// `/api/history` bodies built at once; more get 429.
pub const HISTORY_CONCURRENCY: usize = 2;
/// Large answers (job results, studies, runs, CSV, history) sent at once; more get 429.
pub use http::large::LARGE_ANSWERS;

/// Server options beyond the listener.
#[derive(Debug, Clone, Default)]
pub struct ServerOptions {
    /// Bearer token required on every `/api` request, if set.
    pub token: Option<String>,
    /// Host names to answer for besides IP literals and `localhost` (`--allow-host`).
    pub allow_hosts: Vec<String>,
    /// Rerun configuration (default: off).
    pub rerun: telemetry::RerunOptions,
    /// Initial settings (default: the spec's).
    pub settings: Settings,
    /// The run notebook's file (default: none, no notebook; the binary's `--db` defaults to
    /// the user's data directory).
    pub db: Option<std::path::PathBuf>,
    /// Threads of the sweep-job pool (`None`: every core but one, at least one).
    pub sweep_threads: Option<usize>,
    /// Scan the simulated Kbd edges of the dashboard's motions after each settings change
    /// (default: off here; the binary's `serve --edges` defaults to on).
    pub edges: bool,
}

/// A started server core: the loop thread, the hub task and the Rerun sink behind a router.
/// Tests drive `app` with `tower::ServiceExt::oneshot`; [`run`] serves it on a socket.
pub struct Running {
    /// The router with all middleware.
    pub app: axum::Router,
    close: watch::Sender<bool>,
    hub_stop: watch::Sender<bool>,
    shared: Arc<rt::Shared>,
    loop_thread: std::thread::JoinHandle<()>,
    hub_task: tokio::task::JoinHandle<()>,
    sink: Option<telemetry::Sink>,
    notebook_thread: Option<std::thread::JoinHandle<()>>,
    jobs: Arc<sweeps::jobs::Jobs>,
}

/// Starts the loop thread, the hub and the Rerun sink (inside a tokio runtime).
pub fn start(opts: ServerOptions) -> anyhow::Result<Running> {
    let (settings_in, settings_out) = handoff::channel(opts.settings);
    let settings_in = Arc::new(settings_in);
    let (cmd_tx, cmd_rx) = mpsc::channel(rt::COMMAND_QUEUE);
    let (sample_tx, sample_rx) = rtrb::RingBuffer::new(rt::SAMPLE_RING);
    let (event_tx, event_rx) = rtrb::RingBuffer::new(rt::EVENT_RING);
    let (latched_in, latched_out) = triple_buffer::triple_buffer(&rt::Latched::default());
    let (close_tx, close_rx) = watch::channel(false);
    let (hub_stop_tx, hub_stop_rx) = watch::channel(false);
    let shared = Arc::new(rt::Shared::default());
    let hub = hub::Hub::new();
    let notebook = match &opts.db {
        Some(path) => Some(runs::notebook::start(
            path,
            opts.settings,
            hub.frames.clone(),
        )?),
        None => None,
    };
    let (notebook, notebook_tap, notebook_thread) = match notebook {
        Some(n) => (Some(n.notebook), Some(n.tap), Some(n.thread)),
        None => (None, None, None),
    };

    let sink = telemetry::start(&opts.rerun).context("starting the Rerun sink")?;
    let rerun_info = sink.as_ref().map_or_else(
        || RerunInfo {
            mode: "off".into(),
            ..Default::default()
        },
        |s| s.info.clone(),
    );
    let loop_thread = rt::spawn(rt::Parts {
        settings: settings_out,
        commands: cmd_rx,
        latched: latched_in,
        samples: sample_tx,
        events: event_tx,
        shared: shared.clone(),
    })
    .context("starting the loop thread")?;
    let hub_task = tokio::spawn(hub::run(
        hub.clone(),
        hub::Inputs {
            shared: shared.clone(),
            samples: sample_rx,
            events: event_rx,
            latched: latched_out,
            settings: settings_in.clone(),
            sink: sink.as_ref().map(|s| s.batches.clone()),
            notebook: notebook_tap,
        },
        hub_stop_rx,
    ));
    let analyst = analysis::cache::Analyst::new();
    tokio::spawn(analysis::cache::run(
        analyst.clone(),
        settings_in.clone(),
        hub.clone(),
        close_rx.clone(),
    ));
    let jobs = sweeps::jobs::Jobs::new(
        opts.sweep_threads
            .unwrap_or_else(sweeps::jobs::default_threads),
        hub.frames.clone(),
        notebook.clone(),
    );
    jobs.start_worker()
        .context("starting the sweep-job worker")?;
    let edges_stop = close_rx.clone();
    let edges = if !opts.edges {
        Arc::default()
    } else {
        analysis::edges::start(
            settings_in.clone(),
            hub.clone(),
            opts.sweep_threads
                .unwrap_or_else(sweeps::jobs::default_threads),
            move || *edges_stop.borrow(),
        )
        .context("starting the simulated-edge watcher")?
    };
    let state = AppState {
        jobs: jobs.clone(),
        edges,
        analyst,
        settings: settings_in,
        commands: cmd_tx,
        hub,
        shared: shared.clone(),
        access: Arc::new(http::access::Access::new(&opts.allow_hosts, opts.token)),
        history_permits: Arc::new(Semaphore::new(HISTORY_CONCURRENCY)),
        large: Arc::new(http::large::Large::new(LARGE_ANSWERS)),
        study_snapshots: Arc::default(),
        run_snapshots: Arc::default(),
        shutdown: close_rx,
        rerun: Arc::new(rerun_info),
        notebook,
    };
    Ok(Running {
        app: app::app(state),
        close: close_tx,
        hub_stop: hub_stop_tx,
        shared,
        loop_thread,
        hub_task,
        sink,
        notebook_thread,
        jobs,
    })
}

impl Running {
    /// Orderly stop: close the streams, stop and join the loop, then let the hub drain what
    /// the loop produced, then flush Rerun (its own time budget inside). An error means the
    /// Rerun stream or file could not be completed.
    pub async fn stop(self) -> anyhow::Result<()> {
        let _ = self.close.send(true);
        // A running job stops within one lock-step batch; its thread is not waited for.
        self.jobs.stop();
        self.shared.stop.store(true, Ordering::Relaxed);
        let _ = tokio::task::spawn_blocking(move || self.loop_thread.join()).await;
        let _ = self.hub_stop.send(true);
        let _ = self.hub_task.await;
        // The hub has queued the run still going; the notebook thread writes it and ends.
        if let Some(t) = self.notebook_thread {
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
        if let Some(s) = self.sink {
            tokio::task::spawn_blocking(move || s.finish())
                .await
                .context("joining the Rerun sink")??;
        }
        Ok(())
    }
}

/// Runs the server on `listener` until `shutdown` resolves: stop accepting, close the streams,
/// give in-flight requests [`SHUTDOWN_GRACE`], stop and join the loop thread, drain the hub,
/// flush the Rerun sink, return.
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
    let query = opts.token.as_ref().map_or(String::new(), |t| {
        // Percent-encoded, so a token with `+`, `/`, `=` or a space survives the browser's
        // query parsing (`+` would read as a space).
        let t = percent_encoding::utf8_percent_encode(t, percent_encoding::NON_ALPHANUMERIC);
        format!("?token={t}")
    });
    let db = opts.db.clone();
    let running = start(opts)?;
    if let Some(db) = db {
        println!("Run notebook: {}", db.display());
    }
    // Last start-up line, after any Rerun lines: the one URL a user needs.
    println!(
        "Dashboard: http://{}/{query}",
        SocketAddr::new(shown, addr.port())
    );
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let permits = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let mut http = hyper_util::server::conn::auto::Builder::new(TokioExecutor::new()).http1_only();
    http.http1()
        .timer(TokioTimer::new())
        .header_read_timeout(HEADER_TIMEOUT)
        .max_buf_size(64 * 1024);
    tokio::pin!(shutdown);
    loop {
        let (tcp, _peer) = tokio::select! {
            r = listener.accept() => match r {
                Ok(c) => c,
                Err(e) => {
                    // Out of file descriptors and the like: back off instead of spinning.
                    tracing::warn!("accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut shutdown => break,
        };
        tune_socket(&tcp);
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            tokio::spawn(refuse(tcp));
            continue;
        };
        let mut io = tokio_io_timeout::TimeoutStream::new(tcp);
        io.set_read_timeout(Some(IO_TIMEOUT));
        io.set_write_timeout(Some(IO_TIMEOUT));
        let service = TowerToHyperService::new(running.app.clone().layer(
            tower::util::MapRequestLayer::new(|mut req: axum::extract::Request| {
                req.extensions_mut().insert(http::access::FromSocket);
                req
            }),
        ));
        let conn = http
            .serve_connection_with_upgrades(TokioIo::new(Box::pin(io)), service)
            .into_owned();
        let conn = graceful.watch(conn);
        tokio::spawn(async move {
            let _ = conn.await;
            drop(permit);
        });
    }
    drop(listener);
    // Close the WebSocket streams, or they would hold the graceful shutdown.
    let _ = running.close.send(true);
    let started = Instant::now();
    if tokio::time::timeout(SHUTDOWN_GRACE, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::info!(
            "in-flight requests still open after {:?}; closing them",
            started.elapsed()
        );
    }
    running.stop().await
}

/// The answer to a connection over [`MAX_CONNECTIONS`].
async fn refuse(mut tcp: tokio::net::TcpStream) {
    let body = r#"{"error":"too many connections; try again later","field":null,"allowed":null}"#;
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nContent-Length: {}\r\nRetry-After: 1\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(2), async {
        tcp.write_all(head.as_bytes()).await?;
        tcp.write_all(body.as_bytes()).await?;
        tcp.shutdown().await
    })
    .await;
}

/// Kernel send buffer per connection [bytes]: ~1.5 s of stream. A client that stops reading
/// fills it quickly, so the broadcast queue (not the kernel) absorbs the backlog and the
/// client is skipped ahead and told; it also bounds the memory a stalled client pins.
pub const SEND_BUFFER: usize = 256 * 1024;

/// Per-connection socket options: no Nagle delay (frames are already batched at 50 Hz), and a
/// bounded send buffer.
pub fn tune_socket(tcp: &tokio::net::TcpStream) {
    let _ = tcp.set_nodelay(true);
    let _ = socket2::SockRef::from(tcp).set_send_buffer_size(SEND_BUFFER);
}
