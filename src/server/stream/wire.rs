//! The WebSocket stream's messages other than `samples`: `hello`, `event` (by `kind`),
//! `metrics` and `loop`, built from the loop's events.

use serde::Serialize;
use serde_json::Value;

use crate::control::TrajectoryKind;
use crate::live::{Event, Fault, LoopHealth, MetricsReport};
use crate::server::analysis::wire::AnalysisBody;
use crate::server::analysis::wire::EdgesMsg;
use crate::server::live::limits::Limits;
use crate::server::runs::wire::NotebookMsg;
use crate::server::sweeps::wire::SweepProgress;
use crate::settings::Group;

/// The `event` frames, by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventMsg {
    /// New gains took effect at `seq`.
    Gains {
        /// The gains view.
        gains: Value,
        /// First sample with them.
        seq: u64,
        /// Its run time [s].
        t: f64,
    },
    /// New configuration took effect at `seq`.
    Config {
        /// The configuration view.
        config: Value,
        /// The run was reset for it.
        reset: bool,
        /// First sample with it.
        seq: u64,
        /// Its run time [s].
        t: f64,
    },
    /// A motion started.
    MotionStart {
        /// Which.
        motion: TrajectoryKind,
        /// First sample of the motion.
        seq: u64,
        /// Its run time [s].
        t: f64,
        /// Length of the moving part [s].
        duration: f64,
        /// The posture the motion ends in and holds [rad].
        hold: [f64; 2],
    },
    /// The moving part ended.
    MotionEnd {
        /// Which.
        motion: TrajectoryKind,
        /// Run time [s].
        t: f64,
    },
    /// The run was reset.
    Reset {
        /// First sample after the reset.
        seq: u64,
        /// Run time after the reset (always 0) [s].
        t: f64,
    },
    /// Paused.
    Paused {
        /// Run time [s].
        t: f64,
    },
    /// Resumed.
    Resumed {
        /// Run time [s].
        t: f64,
    },
    /// The base was kicked.
    Kick {
        /// Impulse [N s].
        impulse_ns: f64,
        /// Run time [s].
        t: f64,
    },
    /// The live run diverged.
    Fault {
        /// What and when.
        fault: Fault,
    },
}

/// Every message of the WebSocket stream except `samples`, tagged by `type`. Built on the hub
/// task and serialised at once, so the size difference between variants costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum StreamMsg {
    /// First message on a new connection.
    Hello(Hello),
    /// Something happened.
    Event(EventMsg),
    /// Running metrics (4 Hz).
    Metrics(MetricsReport),
    /// Loop health (1 Hz).
    Loop(LoopHealth),
    /// The stability analysis of the current settings at the current hold posture, after
    /// either changed.
    Analysis(Box<AnalysisBody>),
    /// The run notebook recorded a run, or could not.
    Notebook(NotebookMsg),
    /// A sweep job's progress.
    Sweep(SweepProgress),
    /// The simulated and linear Kbd edges of the dashboard's motions (after a settings change).
    Edges(EdgesMsg),
}

impl StreamMsg {
    /// The message of a loop event; `health` supplies the hub's own counters for `Health`.
    pub fn of_event(e: &Event, health: impl FnOnce(LoopHealth) -> LoopHealth) -> Self {
        let ev = |m| Self::Event(m);
        match *e {
            Event::Gains { settings, seq, t } => ev(EventMsg::Gains {
                gains: settings.view(Group::Gains),
                seq,
                t,
            }),
            Event::Config {
                settings,
                reset,
                seq,
                t,
            } => ev(EventMsg::Config {
                config: settings.view(Group::Config),
                reset,
                seq,
                t,
            }),
            Event::MotionStart {
                motion,
                seq,
                t,
                duration,
                hold,
                ..
            } => ev(EventMsg::MotionStart {
                motion,
                seq,
                t,
                duration,
                hold,
            }),
            Event::MotionEnd { motion, t } => ev(EventMsg::MotionEnd { motion, t }),
            Event::Reset { seq } => ev(EventMsg::Reset { seq, t: 0.0 }),
            Event::Paused { paused: true, t } => ev(EventMsg::Paused { t }),
            Event::Paused { paused: false, t } => ev(EventMsg::Resumed { t }),
            Event::Kick { impulse_ns, t, .. } => ev(EventMsg::Kick { impulse_ns, t }),
            Event::Fault(fault) => ev(EventMsg::Fault { fault }),
            Event::Metrics(m) => Self::Metrics(m),
            Event::Health(h) => Self::Loop(health(h)),
        }
    }

    /// The JSON text.
    pub fn to_text(&self) -> String {
        serde_json::to_string(self)
            .expect("stream messages serialise: no maps with non-string keys")
    }
}

/// The `hello` message: everything a new client needs before the first samples frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hello {
    /// The gains view.
    pub gains: Value,
    /// The configuration view.
    pub config: Value,
    /// The `GET /api/limits` body.
    pub limits: Limits,
    /// Paused.
    pub paused: bool,
    /// The current motion, if any.
    pub motion: Option<TrajectoryKind>,
    /// Run time the motion started at [s].
    pub motion_start_t: Option<f64>,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// The served Rerun viewer, if any.
    pub rerun_url: Option<String>,
    /// The newest sample's seq, if any.
    pub seq: Option<u64>,
}
