//! HTTP answers: the small command replies, `GET /api/state` and `GET /api/metrics`.

use serde::Serialize;
use serde_json::Value;

use crate::control::TrajectoryKind;
use crate::live::{Fault, LiveSample, MetricsReport};

/// `PATCH /api/config` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfigChanged {
    /// The configuration view after the change.
    pub config: Value,
    /// Whether the run was reset for it (filter or plant change).
    pub reset: bool,
}

/// `GET /api/health` body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Health {
    /// Always `"ok"`.
    pub status: &'static str,
    /// Server version.
    pub version: &'static str,
    /// Next sample's sequence number.
    pub seq: u64,
}

/// `POST /api/motion` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionStarted {
    /// Which.
    pub motion: TrajectoryKind,
    /// Sequence number of the motion's first sample.
    pub start_seq: u64,
}

/// The answer of commands with nothing to report (`reset`, `kick`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Done {
    /// Always true.
    pub ok: bool,
    /// The impulse applied [N s] (`kick` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impulse_ns: Option<f64>,
}

/// `POST /api/pause` and `/api/resume` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Paused {
    /// Paused now.
    pub paused: bool,
}

/// `POST /api/step` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stepped {
    /// Ticks queued.
    pub ticks: u32,
}

/// `GET /api/state` body: the newest sample (absent before the first; pairs as arrays, the
/// twin's y_b, no jitter), the fault, paused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct State {
    /// The newest sample's seq, `null` before the first.
    pub seq: Option<u64>,
    /// Same as `seq` (kept for clients of the first API); absent before the first sample.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick: Option<u64>,
    /// The newest sample (its `seq` is above).
    #[serde(flatten)]
    pub latest: Option<LiveSample>,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
}

impl State {
    /// The state body.
    pub fn new(latest: Option<LiveSample>, fault: Option<Fault>, paused: bool) -> Self {
        Self {
            seq: latest.map(|s| s.seq),
            tick: latest.map(|s| s.seq),
            latest,
            fault,
            paused,
        }
    }
}

/// `GET /api/metrics` body: the running report, `null` before the loop's first one.
pub type MetricsBody = Option<MetricsReport>;
