//! The telemetry hub: one task drains the loop's rings every 20 ms, keeps the latest state,
//! metrics and a bounded history, serialises each batch once and fans it out to WebSocket
//! clients (`broadcast`: a lagging client skips ahead) and to the Rerun sink thread (a bounded
//! queue: a slow sink loses batches, counted, never backs up into the loop).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{Value, json};
use tokio::sync::broadcast;

use crate::server::protocol::{
    Fault, GainsDto, LoopHealth, MetricsReport, WireSample, samples_columns,
};
use crate::server::rt::{Event, Shared};

/// Drain period of the rings (≈ 50 frames/s).
pub const FRAME_PERIOD: Duration = Duration::from_millis(20);
/// History kept for `GET /api/history` [s].
pub const HISTORY_SECONDS: usize = 90;
/// Frames the broadcast buffers before a client that does not read lags (≈ 4–5 s at ~55 frames/s;
/// the 256 KiB kernel send buffer adds ~1.5 s).
const BROADCAST_FRAMES: usize = 256;

/// One frame for the WebSocket clients, serialised once.
#[derive(Debug, Clone)]
pub enum Frame {
    /// A samples batch: the client prefixes `{"type":"samples","missed":M,` to `tail`.
    Samples {
        /// Sequence number of the first sample.
        seq0: u64,
        /// Number of samples.
        n: u64,
        /// `"seq0":…,"n":…,"cols":{…}}`.
        tail: Arc<str>,
    },
    /// Any other complete JSON message.
    Text(Arc<str>),
}

/// What the telemetry sink (Rerun) receives per frame.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Samples in order.
    pub samples: Vec<WireSample>,
    /// Events in order.
    pub events: Vec<Event>,
}

/// The latest of everything, for the HTTP handlers and new WebSocket clients.
#[derive(Debug, Default)]
pub struct Snapshot {
    /// Latest sample.
    pub latest: Option<WireSample>,
    /// Latest metrics.
    pub metrics: Option<MetricsReport>,
    /// Latest loop health.
    pub health: LoopHealth,
    /// Latched fault, until a reset.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
    /// Bounded history.
    pub history: VecDeque<WireSample>,
}

/// Shared between the hub task and the handlers. The loop thread never touches it.
pub struct Hub {
    /// Guarded state; held only for copies, never across I/O or `.await`.
    pub snapshot: Mutex<Snapshot>,
    /// Frames to WebSocket clients.
    pub frames: broadcast::Sender<Frame>,
    /// Connected WebSocket clients.
    pub clients: AtomicU64,
    /// Batches the telemetry sink could not take.
    pub sink_dropped: AtomicU64,
}

impl Hub {
    /// A hub with an empty snapshot.
    pub fn new() -> Arc<Self> {
        let (frames, _) = broadcast::channel(BROADCAST_FRAMES);
        Arc::new(Self {
            snapshot: Mutex::new(Snapshot {
                history: VecDeque::with_capacity(HISTORY_SECONDS * 500),
                ..Default::default()
            }),
            frames,
            clients: AtomicU64::new(0),
            sink_dropped: AtomicU64::new(0),
        })
    }

    /// Locks the snapshot (a poisoned lock still holds valid data: every writer only copies).
    pub fn lock(&self) -> std::sync::MutexGuard<'_, Snapshot> {
        self.snapshot.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Loop health with the hub's own counters filled in.
    pub fn health(&self, shared: &Shared) -> LoopHealth {
        let mut h = self.lock().health;
        h.clients = self.clients.load(Ordering::Relaxed);
        h.dropped =
            shared.dropped.load(Ordering::Relaxed) + self.sink_dropped.load(Ordering::Relaxed);
        h
    }
}

/// The JSON message of a loop event.
pub fn event_json(e: &Event) -> Value {
    match e {
        Event::Gains { gains, seq, t } => {
            json!({"type": "event", "kind": "gains", "gains": GainsDto::from(*gains), "seq": seq, "t": t})
        }
        Event::Config {
            config,
            reset,
            seq,
            t,
        } => {
            json!({"type": "event", "kind": "config", "config": config, "reset": reset, "seq": seq, "t": t})
        }
        Event::MotionStart {
            motion,
            seq,
            t,
            duration,
        } => {
            json!({"type": "event", "kind": "motion_start", "motion": motion, "seq": seq, "t": t, "duration": duration})
        }
        Event::MotionEnd { motion, t } => {
            json!({"type": "event", "kind": "motion_end", "motion": motion, "t": t})
        }
        Event::Reset { seq } => json!({"type": "event", "kind": "reset", "seq": seq, "t": 0.0}),
        Event::Paused { paused, t } => {
            json!({"type": "event", "kind": if *paused { "paused" } else { "resumed" }, "t": t})
        }
        Event::Kick { impulse_ns, t } => {
            json!({"type": "event", "kind": "kick", "impulse_ns": impulse_ns, "t": t})
        }
        Event::Fault(f) => json!({"type": "event", "kind": "fault", "fault": f}),
        Event::Metrics(m) => {
            let mut v = serde_json::to_value(m).unwrap_or(Value::Null);
            v["type"] = json!("metrics");
            v
        }
        Event::Health(h) => {
            let mut v = serde_json::to_value(h).unwrap_or(Value::Null);
            v["type"] = json!("loop");
            v
        }
    }
}

/// Drains the rings until `stop` resolves, then drains once more.
pub async fn run(
    hub: Arc<Hub>,
    shared: Arc<Shared>,
    mut samples: rtrb::Consumer<WireSample>,
    mut events: rtrb::Consumer<Event>,
    sink: Option<SyncSender<Batch>>,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    let mut interval = tokio::time::interval(FRAME_PERIOD);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut cols = String::with_capacity(64 * 1024);
    loop {
        let stopping = tokio::select! {
            _ = interval.tick() => false,
            _ = stop.changed() => true,
        };
        let mut batch = Batch::default();
        while let Ok(s) = samples.pop() {
            batch.samples.push(s);
        }
        while let Ok(e) = events.pop() {
            batch.events.push(e);
        }
        publish(&hub, &shared, &batch, &mut cols);
        if let Some(tx) = &sink
            && (!batch.samples.is_empty() || !batch.events.is_empty())
            && let Err(TrySendError::Full(_)) = tx.try_send(batch)
        {
            hub.sink_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if stopping || *stop.borrow() {
            break;
        }
    }
}

fn publish(hub: &Hub, shared: &Shared, batch: &Batch, cols: &mut String) {
    {
        let mut snap = hub.lock();
        let cap = HISTORY_SECONDS * 500;
        for s in &batch.samples {
            if snap.history.len() == cap {
                snap.history.pop_front();
            }
            snap.history.push_back(*s);
        }
        if let Some(s) = batch.samples.last() {
            snap.latest = Some(*s);
        }
        for e in &batch.events {
            match e {
                Event::Metrics(m) => snap.metrics = Some(*m),
                Event::Health(h) => snap.health = *h,
                Event::Fault(f) => snap.fault = Some(*f),
                Event::Reset { .. } => {
                    snap.fault = None;
                    snap.metrics = None;
                }
                Event::Paused { paused, .. } => snap.paused = *paused,
                _ => {}
            }
        }
    }
    // Nobody listening is fine: `send` only fails when there are no receivers.
    if let (Some(first), n) = (batch.samples.first(), batch.samples.len())
        && hub.frames.receiver_count() > 0
    {
        cols.clear();
        samples_columns(&batch.samples, cols);
        let tail = format!("\"seq0\":{},\"n\":{},\"cols\":{}}}", first.seq, n, cols);
        let _ = hub.frames.send(Frame::Samples {
            seq0: first.seq,
            n: n as u64,
            tail: tail.into(),
        });
    }
    for e in &batch.events {
        let mut v = event_json(e);
        if let Event::Health(_) = e {
            let h = hub.health(shared);
            v["clients"] = json!(h.clients);
            v["dropped"] = json!(h.dropped);
        }
        let _ = hub.frames.send(Frame::Text(v.to_string().into()));
    }
}
