//! The telemetry hub: one task drains the loop's rings every 20 ms, keeps the latest state,
//! metrics and a bounded history, serialises each batch once and fans it out to WebSocket
//! clients (`broadcast`: a lagging client skips ahead) and to the Rerun sink thread (a bounded
//! queue: a slow sink loses batches, counted, never backs up into the loop).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::broadcast;

use crate::closed_loop::TICKS_PER_SECOND;
use crate::live::{Batch, Event, Fault, LiveSample, LoopHealth, MetricsReport};
use crate::server::realtime::frames::{Frame, SampleColumns};
use crate::server::realtime::handoff::SettingsIn;
use crate::server::realtime::rt::{Latched, Shared};
use crate::server::stream::wire::StreamMsg;

/// Drain period of the rings (≈ 50 frames/s).
pub const FRAME_PERIOD: Duration = Duration::from_millis(20);
/// History kept for `GET /api/history` [s].
pub const HISTORY_SECONDS: usize = 90;
/// History capacity [samples].
pub const HISTORY_SAMPLES: usize = HISTORY_SECONDS * TICKS_PER_SECOND as usize;
/// Frames the broadcast buffers before a client that does not read lags (≈ 4–5 s at ~55 frames/s;
/// the 256 KiB kernel send buffer adds ~1.5 s).
const BROADCAST_FRAMES: usize = 256;

/// The latest of everything, for the HTTP handlers and new WebSocket clients.
#[derive(Debug, Default)]
pub struct Snapshot {
    /// Latest sample.
    pub latest: Option<LiveSample>,
    /// Latest metrics.
    pub metrics: Option<MetricsReport>,
    /// Latest loop health.
    pub health: LoopHealth,
    /// Latched fault, until a reset.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
    /// Bounded history.
    pub history: VecDeque<LiveSample>,
    /// The posture the arm holds, or will hold when the current motion ends [rad].
    pub hold: [f64; 2],
}

/// Shared between the hub task and the handlers. The loop thread never touches it.
pub struct Hub {
    /// Guarded state; held only for copies, never across I/O or `.await`.
    pub snapshot: Mutex<Snapshot>,
    /// Frames to WebSocket clients.
    pub frames: broadcast::Sender<Frame>,
    /// Connected WebSocket clients.
    pub clients: Arc<AtomicU64>,
    /// WebSocket clients refused since start (the cap was reached).
    pub refused: AtomicU64,
    /// Batches the telemetry sink could not take.
    pub sink_dropped: AtomicU64,
}

impl Hub {
    /// A hub with an empty snapshot.
    pub fn new() -> Arc<Self> {
        let (frames, _) = broadcast::channel(BROADCAST_FRAMES);
        Arc::new(Self {
            snapshot: Mutex::new(Snapshot {
                history: VecDeque::with_capacity(HISTORY_SAMPLES),
                ..Default::default()
            }),
            frames,
            clients: Arc::new(AtomicU64::new(0)),
            refused: AtomicU64::new(0),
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
        h.refused_clients = self.refused.load(Ordering::Relaxed);
        h.dropped =
            shared.dropped.load(Ordering::Relaxed) + self.sink_dropped.load(Ordering::Relaxed);
        h
    }
}

/// What the hub task reads from.
pub struct Inputs {
    /// Loop atomics.
    pub shared: Arc<Shared>,
    /// Samples from the loop.
    pub samples: rtrb::Consumer<LiveSample>,
    /// Events from the loop.
    pub events: rtrb::Consumer<Event>,
    /// The loop's latched state.
    pub latched: triple_buffer::Output<Latched>,
    /// The current settings (for the fault a dead loop thread cannot report itself).
    pub settings: Arc<SettingsIn>,
    /// Batches to the telemetry sink.
    pub sink: Option<SyncSender<Batch>>,
    /// The run recorder of the notebook, if one is open.
    pub notebook: Option<crate::server::runs::notebook::RecordTap>,
}

/// Drains the rings every frame until `stop` says so, then once more (the loop has been
/// joined by then, so nothing it produced is lost).
pub async fn run(hub: Arc<Hub>, mut inp: Inputs, mut stop: tokio::sync::watch::Receiver<bool>) {
    let mut interval = tokio::time::interval(FRAME_PERIOD);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut seen = Latched::default();
    let mut dead_reported = false;
    loop {
        let stopping = tokio::select! {
            _ = interval.tick() => false,
            _ = stop.changed() => true,
        };
        let mut batch = Batch::default();
        while let Ok(s) = inp.samples.pop() {
            batch.samples.push(s);
        }
        while let Ok(e) = inp.events.pop() {
            batch.events.push(e);
        }
        inp.latched.update();
        let latched = *inp.latched.peek_output_buffer();
        restore_dropped(&mut batch, &seen, &latched, &hub);
        seen = latched;
        if inp.shared.dead.load(Ordering::Relaxed) && !dead_reported {
            dead_reported = true;
            let t = hub.lock().latest.map_or(0.0, |s| s.t);
            let fault = Fault {
                t,
                reason: "the loop thread stopped (a bug: see the server log)",
                settings: inp.settings.get(),
            };
            batch.events.push(Event::Fault(fault));
        }
        for e in &batch.events {
            if let Event::Fault(f) = e {
                tracing::warn!(
                    t = f.t,
                    reason = f.reason,
                    "run diverged; plant reset to rest"
                );
            }
        }
        publish(&hub, &inp.shared, &batch);
        if let Some(tap) = inp.notebook.as_mut() {
            tap.batch(&batch);
        }
        if let Some(tx) = &inp.sink
            && (!batch.samples.is_empty() || !batch.events.is_empty())
            && let Err(TrySendError::Full(_)) = tx.try_send(batch)
        {
            hub.sink_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if stopping || *stop.borrow() {
            break;
        }
    }
    if let Some(tap) = inp.notebook.as_mut() {
        tap.finish();
    }
}

/// Events the loop latched but whose announcement a full ring dropped: made up from the
/// latched state, so the snapshot and every client still learn of them.
fn restore_dropped(batch: &mut Batch, seen: &Latched, now: &Latched, hub: &Hub) {
    if now == seen {
        return;
    }
    let has = |batch: &Batch, f: fn(&Event) -> bool| batch.events.iter().any(f);
    let seq = hub.lock().latest.map_or(0, |s| s.seq + 1);
    let t = batch.samples.last().map_or(0.0, |s| s.t);
    if now.resets != seen.resets && !has(batch, |e| matches!(e, Event::Reset { .. })) {
        batch.events.insert(0, Event::Reset { seq });
    }
    if now.paused != seen.paused && !has(batch, |e| matches!(e, Event::Paused { .. })) {
        batch.events.push(Event::Paused {
            paused: now.paused,
            t,
        });
    }
    if let Some(f) = now.fault
        && now.fault != seen.fault
        && !has(batch, |e| matches!(e, Event::Fault(_)))
    {
        batch.events.push(Event::Fault(f));
    }
}

fn publish(hub: &Hub, shared: &Shared, batch: &Batch) {
    {
        let mut snap = hub.lock();
        for s in &batch.samples {
            if snap.history.len() == HISTORY_SAMPLES {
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
                    snap.hold = crate::server::realtime::rt::HOME;
                }
                Event::MotionStart { hold, .. } => snap.hold = *hold,
                Event::Paused { paused, .. } => snap.paused = *paused,
                _ => {}
            }
        }
    }
    // Nobody listening is fine: `send` only fails when there are no receivers.
    if let Some(first) = batch.samples.first()
        && hub.frames.receiver_count() > 0
    {
        let columns = serde_json::to_string(&SampleColumns::of(&batch.samples))
            .expect("sample columns serialise");
        let _ = hub.frames.send(Frame::Samples {
            seq0: first.seq,
            n: batch.samples.len() as u64,
            columns: columns.into(),
        });
    }
    for e in &batch.events {
        let msg = StreamMsg::of_event(e, |h| {
            let live = hub.health(shared);
            LoopHealth {
                clients: live.clients,
                refused_clients: live.refused_clients,
                dropped: live.dropped,
                ..h
            }
        });
        let _ = hub.frames.send(Frame::Text(msg.to_text().into()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::Settings;

    #[test]
    fn latched_state_restores_events_a_full_ring_dropped() {
        let hub = Hub::new();
        let fault = Fault {
            t: 0.1,
            reason: "|τ| exceeded 50 N m",
            settings: Settings::default(),
        };
        let seen = Latched::default();
        let now = Latched {
            fault: Some(fault),
            paused: true,
            resets: 1,
        };
        let mut batch = Batch::default();
        restore_dropped(&mut batch, &seen, &now, &hub);
        assert!(matches!(batch.events[0], Event::Reset { .. }));
        assert!(batch.events.contains(&Event::Paused {
            paused: true,
            t: 0.0
        }));
        assert!(batch.events.contains(&Event::Fault(fault)));
        // Announced ones are not doubled, and nothing is made up when nothing changed.
        let mut batch = Batch {
            events: vec![Event::Fault(fault)],
            ..Default::default()
        };
        restore_dropped(
            &mut batch,
            &Latched {
                fault: Some(fault),
                ..seen
            },
            &Latched {
                fault: Some(fault),
                ..seen
            },
            &hub,
        );
        assert_eq!(batch.events.len(), 1);
        let mut batch = Batch::default();
        restore_dropped(&mut batch, &now, &now, &hub);
        assert!(batch.events.is_empty());
    }
}
