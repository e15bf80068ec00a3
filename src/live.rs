//! What the live loop reports: one sample of the live loop and its damping-off twin per tick,
//! the events between samples, and the batches both travel in. Plain `Copy` data, no I/O:
//! the server's loop thread produces them, the server's hub and the `telemetry` sink consume
//! them, and `server::protocol` turns them into wire messages.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::closed_loop::Sample;
use crate::control::TrajectoryKind;
use crate::metrics::Metrics;
use crate::settings::Settings;

/// One tick of the live loop with its twin's base displacement (`Copy`, so it fits a lock-free
/// ring). Its JSON (`GET /api/state`) leaves out `seq` (the body has its own) and the jitter.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, ToSchema)]
pub struct LiveSample {
    /// Contiguous sequence number since the server started.
    #[serde(skip)]
    pub seq: u64,
    /// Simulation time of the current run [s].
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
    /// Applied torques [N m].
    pub tau: [f64; 2],
    /// World-frame tip [m].
    pub tip: [f64; 2],
    /// Twin (damping off) base displacement [m]; NaN (`null` on the wire) where there is no
    /// twin (headless runs).
    #[schema(value_type = Option<f64>)]
    pub y_b_twin: f64,
    /// ‖H12‖ [1/(kg m)].
    pub sigma_h12: f64,
    /// Torque limit clipped this tick.
    pub clipped: bool,
    /// Start-time lateness of this tick [µs] (period jitter).
    #[serde(skip)]
    pub jitter_us: f32,
    /// Which run since the server started this sample belongs to: counts the restarts of `t`
    /// (resets, resetting config changes, the restart at rest after a fault).
    #[serde(skip)]
    pub run: u64,
}

impl LiveSample {
    /// The live sample of closed-loop row `live` with the twin's row `twin` (if any).
    pub fn new(seq: u64, live: &Sample, twin: Option<&Sample>, jitter_us: f32) -> Self {
        Self {
            seq,
            t: live.t,
            y_b: live.y,
            y_b_dot: live.y_dot,
            q: live.q,
            q_dot: live.q_dot,
            q_d: live.q_d,
            tau: live.tau,
            tip: live.tip,
            y_b_twin: twin.map_or(f64::NAN, |t| t.y),
            sigma_h12: live.sigma_h12,
            clipped: live.clipped,
            jitter_us,
            run: 0,
        }
    }
}

/// A fault: the live run diverged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct Fault {
    /// Simulation time of the divergence [s].
    pub t: f64,
    /// Why (the divergence rule that fired).
    pub reason: &'static str,
    /// Every setting at the time.
    pub settings: Settings,
}

/// What started the comparison of the live loop with its twin: a motion or a base kick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RunKind {
    /// The joint cubic.
    Cubic,
    /// The tip circle.
    Circle,
    /// A base kick (the arm holding or moving).
    Kick,
}

impl From<TrajectoryKind> for RunKind {
    fn from(k: TrajectoryKind) -> Self {
        match k {
            TrajectoryKind::Cubic => Self::Cubic,
            TrajectoryKind::Circle => Self::Circle,
        }
    }
}

/// Running metrics of the live loop and the twin, and the improvement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct MetricsReport {
    /// The current motion, if any has started since the last reset.
    pub motion: Option<TrajectoryKind>,
    /// Simulation time the motion started at [s].
    pub motion_start_t: Option<f64>,
    /// Time since the motion started [s].
    pub t_motion_s: f64,
    /// What started the comparison these metrics measure (the latest motion or kick), if any
    /// since the last reset. Every time in `live` and `twin` counts from its start.
    pub run: Option<RunKind>,
    /// Simulation time the comparison started at [s].
    pub run_start_t: Option<f64>,
    /// Time since the comparison started [s].
    pub t_run_s: f64,
    /// Live loop (damping as set).
    pub live: Metrics,
    /// Twin (damping off).
    pub twin: Metrics,
    /// 100·(twin − live)/twin per metric.
    pub improvement_pct: Improvement,
}

/// Improvements of the live loop over the twin [%].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Improvement {
    /// Settling time.
    pub settling_time: Option<f64>,
    /// RMS base displacement after motion.
    pub rms_base: Option<f64>,
    /// Peak base excursion.
    pub peak: Option<f64>,
}

impl Improvement {
    /// The improvement of `live` over `twin` (the same figures the live loop reports).
    pub fn of(live: &Metrics, twin: &Metrics) -> Self {
        use crate::metrics::improvement_pct;
        Self {
            settling_time: improvement_pct(live.settling_time_s, twin.settling_time_s),
            rms_base: improvement_pct(live.rms_base_after_motion_m, twin.rms_base_after_motion_m),
            peak: improvement_pct(
                Some(live.peak_base_excursion_m),
                Some(twin.peak_base_excursion_m),
            ),
        }
    }
}

/// Loop health.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, ToSchema)]
pub struct LoopHealth {
    /// Achieved tick rate over the last second [Hz].
    pub rate_hz: f64,
    /// Ticks since start.
    pub ticks: u64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Simulation time of the current run [s].
    pub sim_time_s: f64,
    /// Simulated seconds per wall second over the last second (1.0 = real time).
    pub realtime_factor: f64,
    /// Period jitter percentiles since start [µs].
    pub jitter_us: Jitter,
    /// Samples dropped because a consumer was slow.
    pub dropped: u64,
    /// Connected stream clients.
    pub clients: u64,
    /// Stream clients refused since start (the server's cap was reached; a warning is logged at
    /// the 1st, 2nd, 4th, 8th … refusal, not a line per client).
    pub refused_clients: u64,
    /// Loop paused.
    pub paused: bool,
}

/// Jitter percentiles [µs].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, ToSchema)]
pub struct Jitter {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Something the loop reports besides samples.
// Metrics make this ~700 bytes; boxing them would allocate on the loop thread, and the ring is
// only 1024 entries.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// New gains took effect at sample `seq`; `settings` is all of them after the change.
    Gains {
        /// Every setting after the change.
        settings: Settings,
        /// First sample with the new gains.
        seq: u64,
        /// Its simulation time [s].
        t: f64,
    },
    /// New controller options or plant took effect at `seq`; `reset` if the run was reset.
    Config {
        /// Every setting after the change.
        settings: Settings,
        /// The run was rebuilt (filter or plant change).
        reset: bool,
        /// First sample with the new configuration.
        seq: u64,
        /// Its simulation time [s].
        t: f64,
    },
    /// A motion started.
    MotionStart {
        /// Which.
        motion: TrajectoryKind,
        /// First sample of the motion.
        seq: u64,
        /// Its simulation time [s].
        t: f64,
        /// Length of the moving part [s].
        duration: f64,
        /// The posture the motion started from: the previous hold [rad].
        from: [f64; 2],
        /// The posture the motion ends in and holds [rad].
        hold: [f64; 2],
    },
    /// The moving part of the motion ended.
    MotionEnd {
        /// Which.
        motion: TrajectoryKind,
        /// Simulation time [s].
        t: f64,
    },
    /// The run was reset.
    Reset {
        /// First sample after the reset.
        seq: u64,
    },
    /// Paused / resumed.
    Paused {
        /// True when paused.
        paused: bool,
        /// Simulation time [s].
        t: f64,
    },
    /// The base was kicked.
    Kick {
        /// Impulse along y [N s].
        impulse_ns: f64,
        /// First sample after the kick.
        seq: u64,
        /// Simulation time [s].
        t: f64,
    },
    /// The live run diverged; the plant was put back to rest.
    Fault(Fault),
    /// Running metrics.
    Metrics(MetricsReport),
    /// Loop health.
    Health(LoopHealth),
}

/// What the hub hands the telemetry sink per frame: samples and events in order.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Samples in order.
    pub samples: Vec<LiveSample>,
    /// Events in order.
    pub events: Vec<Event>,
}
