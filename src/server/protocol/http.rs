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

/// `GET /api/state` body: the newest sample (absent before the first), the fault, paused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct State {
    /// The newest sample's seq, `null` before the first.
    pub seq: Option<u64>,
    /// The newest sample.
    #[serde(flatten)]
    pub latest: Option<StateSample>,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
}

/// The newest sample in `GET /api/state` (arrays per joint, unlike the columns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StateSample {
    /// Same as `seq` (kept for clients of the first API).
    pub tick: u64,
    /// Run time [s].
    pub t: f64,
    /// Base displacement [m].
    pub y_b: f64,
    /// Base velocity [m/s].
    pub y_b_dot: f64,
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub q_dot: [f64; 2],
    /// Desired joint angles [rad].
    pub q_d: [f64; 2],
    /// Torques [N m].
    pub tau: [f64; 2],
    /// World-frame tip [m].
    pub tip: [f64; 2],
    /// Twin base displacement [m].
    pub y_b_twin: f64,
    /// ‖H12‖ [1/(kg m)].
    pub sigma_h12: f64,
    /// Torque limit clipped.
    pub clipped: bool,
}

impl State {
    /// The state body.
    pub fn new(latest: Option<LiveSample>, fault: Option<Fault>, paused: bool) -> Self {
        Self {
            seq: latest.map(|s| s.seq),
            latest: latest.map(|s| StateSample {
                tick: s.seq,
                t: s.t,
                y_b: s.y_b,
                y_b_dot: s.y_b_dot,
                q: s.q,
                q_dot: s.q_dot,
                q_d: s.q_d,
                tau: s.tau,
                tip: s.tip,
                y_b_twin: s.y_b_twin,
                sigma_h12: s.sigma_h12,
                clipped: s.clipped,
            }),
            fault,
            paused,
        }
    }
}

/// `GET /api/metrics` body: the running report, `null` before the loop's first one.
pub type MetricsBody = Option<MetricsReport>;
