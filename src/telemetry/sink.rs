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
const SINK_QUEUE: usize = 64;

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

/// A live stream's builder: the SDK's batcher holds `log` rows (the geometry) for
/// `chunk_seconds`, so each geometry entity goes out as one message per chunk like the series
/// (the gRPC default flushes every 8 ms: one message per frame).
fn live_builder(chunk_seconds: f64) -> rerun::RecordingStreamBuilder {
    rec_builder().batcher_config(live_batcher(chunk_seconds))
}

fn live_batcher(chunk_seconds: f64) -> rerun::log::ChunkBatcherConfig {
    rerun::log::ChunkBatcherConfig {
        flush_tick: std::time::Duration::from_secs_f64(chunk_seconds),
        ..rerun::log::ChunkBatcherConfig::DEFAULT
    }
}

/// The served gRPC server's options: at most `memory_limit` bytes of history, and a viewer that
/// connects late gets the live messages first and the history newest first behind them.
pub(super) fn server_options(memory_limit: u64) -> rerun::ServerOptions {
    rerun::ServerOptions {
        playback_behavior: rerun::PlaybackBehavior::NewestFirst,
        memory_limit: rerun::MemoryLimit::from_bytes(memory_limit),
        ..Default::default()
    }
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
    let p = PlantParams::default();
    let links = [p.l1, p.l2];
    let logger_opts = match opts.mode {
        RerunMode::Save(_) => LoggerOptions::file(true, links),
        _ => LoggerOptions::live(opts.decimation(), links),
    };
    let live_chunk = logger_opts.chunk_seconds;
    let (rec, info) = match &opts.mode {
        RerunMode::Off => return Ok(None),
        RerunMode::Web {
            grpc_port,
            web_port,
        } => {
            // Probe the port first: the gRPC server only logs a bind failure.
            std::net::TcpListener::bind((opts.bind, *grpc_port))
                .map_err(|e| anyhow::anyhow!("Rerun gRPC port {bind}:{grpc_port} is not free ({e}); use --rerun-grpc-port or --rerun off"))?;
            let rec = live_builder(live_chunk).serve_grpc_opts(
                &bind,
                *grpc_port,
                server_options(opts.memory_limit),
            )?;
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
            let rec = live_builder(live_chunk).connect_grpc_opts(url.clone())?;
            println!("Rerun: streaming to {url}");
            (rec, info("connect", None, url.clone()))
        }
        RerunMode::Spawn => {
            let spawn = rerun::SpawnOptions {
                port: 9877,
                memory_limit: "25%".into(),
                ..Default::default()
            };
            match live_builder(live_chunk).spawn_opts(&spawn) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::LiveSample;

    #[test]
    fn a_late_viewer_gets_live_data_first_and_a_bounded_history() {
        let o = server_options(3 << 20);
        assert!(matches!(
            o.playback_behavior,
            rerun::PlaybackBehavior::NewestFirst
        ));
        assert_eq!(o.memory_limit.as_bytes(), 3 << 20);
    }

    #[test]
    fn the_live_batcher_holds_geometry_for_one_chunk() {
        let live = LoggerOptions::live(5, [0.3, 0.3]);
        assert_eq!(live.chunk_seconds, 2.0);
        assert_eq!(
            live_batcher(live.chunk_seconds).flush_tick,
            std::time::Duration::from_secs(2)
        );
    }

    /// The served viewer's ingest is bounded in messages, so the live stream's message rate is
    /// what a late viewer's replay costs: count the series and gains messages of 20 s of data.
    #[test]
    fn the_live_stream_sends_few_messages_per_second() {
        let (rec, storage) = live_builder(2.0).memory().unwrap();
        let mut logger = Logger::new(rec, LoggerOptions::live(5, [0.3, 0.3]));
        let seconds = 20;
        let per_batch = 10; // the hub: 50 batches/s of 500 Hz samples
        for b in 0..seconds * 50 {
            let samples = (0..per_batch)
                .map(|i| {
                    let seq = b * per_batch + i;
                    LiveSample {
                        seq,
                        t: seq as f64 * crate::closed_loop::DT,
                        y_b: 1e-3 * (seq as f64 * 0.01).sin(),
                        ..Default::default()
                    }
                })
                .collect();
            let batch = Batch {
                samples,
                events: Vec::new(),
            };
            logger.log(&batch, (b + 1) * per_batch - 1);
        }
        logger.close("test").unwrap();
        let mut temporal = 0;
        for msg in storage.take() {
            let rerun::log::LogMsg::ArrowMsg(store, arrow) = msg else {
                continue;
            };
            if store.kind() != rerun::StoreKind::Recording {
                continue;
            }
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).unwrap();
            if chunk.is_static() || chunk.entity_path().to_string().starts_with("/scene") {
                continue;
            }
            temporal += 1;
        }
        // 11 series in 2 s chunks (5.5/s) + 5 gains every 5 s (1/s); the first live stream
        // sent 16/s of these (1 s chunks, gains every second).
        let per_s = f64::from(temporal) / seconds as f64;
        assert!(
            (5.0..=7.5).contains(&per_s),
            "{temporal} series/gains messages in {seconds} s ({per_s:.2}/s)"
        );
    }
}
