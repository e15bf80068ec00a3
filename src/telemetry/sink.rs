//! The live Rerun sink: starts the recording stream for a `--rerun` mode (serving gRPC and
//! the web viewer in `web` mode) and a thread that logs the hub's batches. A bounded queue in
//! front of it means a slow viewer loses batches (counted by the hub), never stalls the loop.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use rerun::RecordingStream;

use super::logger::{Logger, LoggerOptions};
use super::mode::{RerunInfo, RerunMode, RerunOptions};
use crate::closed_loop::SAMPLE_HZ;
use crate::live::Batch;
use crate::sim::PlantParams;

/// Batches the sink thread may queue before the hub drops new ones.
pub const SINK_QUEUE: usize = 64;

/// A running sink thread.
pub struct Sink {
    /// Batches in (bounded; the hub uses `try_send`).
    pub batches: SyncSender<Batch>,
    /// What `GET /api/rerun` shows.
    pub info: RerunInfo,
    thread: JoinHandle<anyhow::Result<()>>,
}

impl Sink {
    /// Stops the thread after it has logged what it has, and flushes/closes the stream (within
    /// the logger's flush budget). An error means the stream or file is incomplete.
    pub fn finish(self) -> anyhow::Result<()> {
        drop(self.batches);
        self.thread
            .join()
            .map_err(|_| anyhow::anyhow!("the Rerun sink thread panicked"))?
    }
}

pub(super) fn rec_builder() -> rerun::RecordingStreamBuilder {
    rerun::RecordingStreamBuilder::new("active-damping")
}

/// Starts the sink for `opts`; `None` when Rerun is off. Prints the viewer URLs.
pub fn start(opts: &RerunOptions) -> anyhow::Result<Option<Sink>> {
    let bind = opts.bind.to_string();
    let rate_hz = SAMPLE_HZ / opts.decimation() as f64;
    let info = |mode: &str, viewer_url: Option<String>, target: String| RerunInfo {
        mode: mode.into(),
        viewer_url,
        target: Some(target),
        rate_hz,
    };
    let (rec, info) = match &opts.mode {
        RerunMode::Off => return Ok(None),
        RerunMode::Web {
            grpc_port,
            web_port,
        } => {
            // Probe the port first: the gRPC server only logs a bind failure.
            std::net::TcpListener::bind((opts.bind, *grpc_port))
                .map_err(|e| anyhow::anyhow!("Rerun gRPC port {bind}:{grpc_port} is not free ({e}); use --rerun-grpc-port or --rerun off"))?;
            let server_opts = rerun::ServerOptions {
                memory_limit: rerun::MemoryLimit::from_bytes(opts.memory_limit),
                ..Default::default()
            };
            let rec = rec_builder().serve_grpc_opts(&bind, *grpc_port, server_opts)?;
            let host = if opts.bind.is_unspecified() {
                "127.0.0.1".to_string()
            } else {
                bind.clone()
            };
            let grpc_url = format!("rerun+http://{host}:{grpc_port}/proxy");
            let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
                bind_ip: bind.clone(),
                web_port: (*web_port).into(),
                connect_to: vec![grpc_url.clone()],
                open_browser: false,
                ..Default::default()
            })
            .map_err(|e| anyhow::anyhow!("Rerun web viewer on {bind}:{web_port}: {e}; use --rerun-web-port or --rerun off"))?;
            // Serves until the process exits.
            web.detach();
            let url = format!(
                "http://{host}:{web_port}/?url={}",
                grpc_url.replace('+', "%2B")
            );
            println!("Rerun web viewer: {url}");
            println!(
                "Rerun gRPC: {grpc_url} (native viewer: rerun --connect {grpc_url}); {rate_hz} samples/s"
            );
            (rec, info("web", Some(url), grpc_url))
        }
        RerunMode::Connect(url) => {
            let rec = rec_builder().connect_grpc_opts(url.clone())?;
            println!("Rerun: streaming to {url}");
            (rec, info("connect", None, url.clone()))
        }
        RerunMode::Spawn => {
            let spawn = rerun::SpawnOptions {
                port: 9877,
                memory_limit: "25%".into(),
                ..Default::default()
            };
            match rec_builder().spawn_opts(&spawn) {
                Ok(rec) => {
                    println!("Rerun: spawned the native viewer (port {})", spawn.port);
                    let target = format!("rerun+http://127.0.0.1:{}/proxy", spawn.port);
                    (rec, info("spawn", None, target))
                }
                Err(e) => anyhow::bail!(
                    "could not start the native Rerun viewer: {e}. Install it with `pip install rerun-sdk==0.36.3`, or use --rerun web (built in)"
                ),
            }
        }
        RerunMode::Save(path) => {
            let rec = rec_builder().save(path)?;
            println!("Rerun: recording to {}", path.display());
            (rec, info("save", None, path.display().to_string()))
        }
    };
    let blocking_sink = matches!(opts.mode, RerunMode::Connect(_) | RerunMode::Spawn);
    let p = PlantParams::default();
    let links = [p.l1, p.l2];
    let logger_opts = match opts.mode {
        RerunMode::Save(_) => LoggerOptions::file(true, links),
        _ => LoggerOptions::live(opts.decimation(), links),
    };
    let (tx, rx) = sync_channel(SINK_QUEUE);
    let thread = std::thread::Builder::new()
        .name("rerun-sink".into())
        .spawn(move || sink_thread(rec, rx, logger_opts, blocking_sink))?;
    Ok(Some(Sink {
        batches: tx,
        info,
        thread,
    }))
}

fn sink_thread(
    rec: RecordingStream,
    rx: Receiver<Batch>,
    opts: LoggerOptions,
    blocking_sink: bool,
) -> anyhow::Result<()> {
    let mut logger = Logger::new(rec, opts);
    let g = logger.gains;
    if let Err(e) = logger.log_gains(0.0, &g) {
        tracing::warn!("Rerun: {e}");
    }
    while let Ok(batch) = rx.recv() {
        let seq_now = batch
            .samples
            .last()
            .map_or(logger.last_scene.unwrap_or(0), |s| s.seq);
        logger.log(&batch, seq_now);
    }
    let rec = logger.rec.clone();
    let closed = logger.close("stream");
    if blocking_sink {
        // A gRPC client with nobody listening blocks forever in its Drop; never wait for it.
        std::mem::forget(rec);
    }
    closed
}
