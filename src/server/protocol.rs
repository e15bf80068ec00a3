//! The wire format of the HTTP API and the WebSocket stream: every JSON message is a
//! `Serialize` type here (documented in `docs/protocol.md`, mirrored in `web/js/protocol.js`,
//! pinned by golden tests below). Handlers and the hub build these; none writes JSON by hand.

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::{Map, Value};
use utoipa::ToSchema;

use crate::closed_loop::DT;
use crate::control::TrajectoryKind;
use crate::limits::{self, Limit};
use crate::live::{Event, Fault, LiveSample, LoopHealth, MetricsReport};
use crate::metrics::SETTLED_HOLD_S;
use crate::settings::{Domain, FIELDS, Group, Settings, SettingsError};

/// A rejected request: 4xx with a JSON body naming the field and its allowed range.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FieldError {
    /// What is wrong.
    pub error: String,
    /// The offending field, if the error concerns one.
    pub field: Option<String>,
    /// The allowed values.
    pub allowed: Option<String>,
}

impl FieldError {
    /// An error about `field` with its allowed values.
    pub fn new(field: &str, error: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: Some(field.to_string()),
            allowed: Some(allowed.into()),
        }
    }

    /// An error that concerns no single field.
    pub fn general(error: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: None,
            allowed: None,
        }
    }
}

impl From<SettingsError> for FieldError {
    fn from(e: SettingsError) -> Self {
        Self {
            error: e.message,
            field: (!e.field.is_empty()).then_some(e.field),
            allowed: (!e.allowed.is_empty()).then_some(e.allowed),
        }
    }
}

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

/// `POST /api/motion` body (schema for the OpenAPI document).
#[derive(Debug, ToSchema)]
pub struct MotionBody {
    /// `cubic` or `circle`.
    pub trajectory: String,
}

/// `POST /api/step` body.
#[derive(Debug, ToSchema)]
pub struct StepBody {
    /// Ticks to advance, 1 ≤ ticks ≤ 5000.
    pub ticks: u32,
}

/// `POST /api/kick` body.
#[derive(Debug, ToSchema)]
pub struct KickBody {
    /// Impulse along y [N s], −5 ≤ impulse_ns ≤ 5.
    pub impulse_ns: f64,
}

/// The body as a JSON object.
pub fn object(body: &Value) -> Result<&Map<String, Value>, FieldError> {
    body.as_object()
        .ok_or_else(|| FieldError::general("the body must be a JSON object"))
}

/// `POST /api/motion` body.
pub fn parse_motion(body: &Value) -> Result<TrajectoryKind, FieldError> {
    let obj = object(body)?;
    let allowed = "cubic | circle";
    if let Some(k) = obj.keys().find(|k| *k != "trajectory") {
        return Err(FieldError::new(
            k,
            format!("unknown field {k:?}"),
            "trajectory",
        ));
    }
    let v = obj
        .get("trajectory")
        .ok_or_else(|| FieldError::new("trajectory", "trajectory is required", allowed))?;
    serde_json::from_value(v.clone()).map_err(|_| {
        FieldError::new(
            "trajectory",
            format!("trajectory = {v} is not one of the options"),
            allowed,
        )
    })
}

/// A one-number body `{"<field>": x}` checked against `l`.
pub fn parse_single(body: &Value, l: Limit) -> Result<f64, FieldError> {
    let obj = object(body)?;
    if let Some(k) = obj.keys().find(|k| *k != l.name) {
        return Err(FieldError::new(k, format!("unknown field {k:?}"), l.name));
    }
    let v = obj
        .get(l.name)
        .ok_or_else(|| FieldError::new(l.name, format!("{} is required", l.name), l.allowed()))?;
    match v.as_f64() {
        Some(x) if l.contains(x) => Ok(x),
        Some(x) => Err(FieldError::new(
            l.name,
            format!("{} = {x} is out of range", l.name),
            l.allowed(),
        )),
        None => Err(FieldError::new(
            l.name,
            format!("{} must be a number", l.name),
            l.allowed(),
        )),
    }
}

/// One column of a samples frame.
type Column = (&'static str, fn(&LiveSample) -> f64);

/// Every column of a samples frame, in order (every sample key but `seq`).
pub const COLUMNS: [Column; 17] = [
    ("t", |s| s.t),
    ("y_b", |s| s.y_b),
    ("y_b_dot", |s| s.y_b_dot),
    ("q1", |s| s.q[0]),
    ("q2", |s| s.q[1]),
    ("q1_dot", |s| s.q_dot[0]),
    ("q2_dot", |s| s.q_dot[1]),
    ("q1_d", |s| s.q_d[0]),
    ("q2_d", |s| s.q_d[1]),
    ("tau1", |s| s.tau[0]),
    ("tau2", |s| s.tau[1]),
    ("tip_x", |s| s.tip[0]),
    ("tip_y", |s| s.tip[1]),
    ("y_b_twin", |s| s.y_b_twin),
    ("sigma_h12", |s| s.sigma_h12),
    ("clipped", |s| if s.clipped { 1.0 } else { 0.0 }),
    ("jitter_us", |s| s.jitter_us as f64),
];

/// Samples as columns: `{"t": [...], "y_b": [...], ...}`; non-finite values are `null`.
#[derive(Debug, Clone, Copy)]
pub struct Columns<'a>(pub &'a [LiveSample]);

struct ColumnValues<'a>(&'a [LiveSample], fn(&LiveSample) -> f64);

impl Serialize for ColumnValues<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for x in self.0 {
            let v = (self.1)(x);
            // serde_json writes non-finite floats as null; say so explicitly for other formats.
            if v.is_finite() {
                seq.serialize_element(&v)?;
            } else {
                seq.serialize_element(&Option::<f64>::None)?;
            }
        }
        seq.end()
    }
}

impl Serialize for Columns<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(COLUMNS.len()))?;
        for (name, get) in COLUMNS {
            map.serialize_entry(name, &ColumnValues(self.0, get))?;
        }
        map.end()
    }
}

/// A run of samples in columns: the `GET /api/history?format=json` body, and the part of a
/// `samples` frame that is the same for every client.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SampleColumns<'a> {
    /// Sequence number of the first sample (`null` when empty).
    pub seq0: Option<u64>,
    /// Number of samples.
    pub n: usize,
    /// The columns.
    pub cols: Columns<'a>,
}

impl<'a> SampleColumns<'a> {
    /// The columns of `samples`.
    pub fn of(samples: &'a [LiveSample]) -> Self {
        Self {
            seq0: samples.first().map(|s| s.seq),
            n: samples.len(),
            cols: Columns(samples),
        }
    }
}

/// A `samples` frame as one client receives it. The hub serialises [`SampleColumns`] once per
/// batch and [`samples_frame`] splices each client's `missed` in; a test checks the splice
/// equals this type's JSON.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SamplesFrame<'a> {
    /// Always `"samples"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Samples this client missed since its previous frame (it lagged).
    pub missed: u64,
    /// The samples.
    #[serde(flatten)]
    pub samples: SampleColumns<'a>,
}

/// The text of a `samples` frame for a client that missed `missed` samples, from the JSON of
/// the batch's [`SampleColumns`] (`{"seq0":…}`).
pub fn samples_frame(missed: u64, columns_json: &str) -> String {
    let rest = columns_json.strip_prefix('{').unwrap_or(columns_json);
    format!("{{\"type\":\"samples\",\"missed\":{missed},{rest}")
}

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
            } => ev(EventMsg::MotionStart {
                motion,
                seq,
                t,
                duration,
            }),
            Event::MotionEnd { motion, t } => ev(EventMsg::MotionEnd { motion, t }),
            Event::Reset { seq } => ev(EventMsg::Reset { seq, t: 0.0 }),
            Event::Paused { paused: true, t } => ev(EventMsg::Paused { t }),
            Event::Paused { paused: false, t } => ev(EventMsg::Resumed { t }),
            Event::Kick { impulse_ns, t } => ev(EventMsg::Kick { impulse_ns, t }),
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

/// One numeric setting's range in `GET /api/limits`, with its default (`paper`, the name the
/// first API gave it: the paper's value, or the spec's where the paper's is unusable).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitEntry {
    /// The range.
    #[serde(flatten)]
    pub limit: Limit,
    /// The default (`Settings::default()`): a number, a per-joint pair, or `null` (off).
    pub paper: Value,
}

/// Facts from the paper and the spec next to the ranges.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperFacts {
    /// Default M̂ [kg m²].
    pub mhat: [f64; 2],
    /// Default Kp [N m/rad].
    pub kp: [f64; 2],
    /// Default Kd [N m s/rad].
    pub kd: [f64; 2],
    /// The paper's Kbd [1/s] (past the limit).
    pub kbd_paper_literal: f64,
    /// Approximate Kbd stability limit of the nominal loop [1/s].
    pub kbd_stability_limit_approx: f64,
}

/// `GET /api/limits` body (also `limits` in `hello`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Limits {
    /// Ranges of the numeric gains.
    pub gains: BTreeMap<&'static str, LimitEntry>,
    /// Ranges of the numeric configuration fields.
    pub config: BTreeMap<&'static str, LimitEntry>,
    /// Kick impulse range.
    pub impulse_ns: Limit,
    /// Step ticks range.
    pub step_ticks: Limit,
    /// The options of every choice.
    pub enums: BTreeMap<&'static str, Vec<&'static str>>,
    /// Paper facts.
    pub paper: PaperFacts,
    /// Every default setting (flat).
    pub defaults: Settings,
    /// Sample period [s].
    pub dt: f64,
    /// How long a run stays in its band after the motion before it counts as settled [s].
    pub settled_hold_s: f64,
}

impl Limits {
    /// The limits, all derived from `settings::FIELDS`, `limits` and `Settings::default()`.
    pub fn new() -> Self {
        let d = Settings::default();
        let dv = d.to_json();
        let mut gains = BTreeMap::new();
        let mut config = BTreeMap::new();
        let mut enums = BTreeMap::new();
        for f in &FIELDS {
            if let Domain::Choice(options) = f.domain {
                enums.insert(f.name, options.to_vec());
            }
            if let Some(limit) = f.domain.limit() {
                let e = LimitEntry {
                    limit,
                    paper: dv[f.name].clone(),
                };
                match f.group {
                    Group::Gains => gains.insert(f.name, e),
                    Group::Config => config.insert(f.name, e),
                };
            }
        }
        enums.insert("trajectory", vec!["cubic", "circle"]);
        Self {
            gains,
            config,
            impulse_ns: limits::IMPULSE,
            step_ticks: limits::STEP_TICKS,
            enums,
            paper: PaperFacts {
                mhat: d.mhat,
                kp: d.kp,
                kd: d.kd,
                kbd_paper_literal: limits::KBD_PAPER_LITERAL,
                kbd_stability_limit_approx: limits::KBD_STABILITY_LIMIT_APPROX,
            },
            defaults: d,
            dt: DT,
            settled_hold_s: SETTLED_HOLD_S,
        }
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self::new()
    }
}

/// The CSV header of `GET /api/history`: spec §9's columns plus the twin.
pub const HISTORY_HEADER: &str =
    "t,y_b,y_b_dot,q1,q2,q1_dot,q2_dot,tau1,tau2,q1_d,q2_d,tip_x,tip_y,y_b_twin";

/// One CSV row of `GET /api/history` (with its newline).
pub fn history_row(s: &LiveSample, out: &mut String) {
    let spec = [
        s.t, s.y_b, s.y_b_dot, s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], s.tau[0], s.tau[1],
        s.q_d[0], s.q_d[1], s.tip[0], s.tip[1], s.y_b_twin,
    ];
    crate::experiment::write_csv(&spec, out);
    out.push('\n');
}

#[cfg(test)]
mod tests {
    //! Golden JSON: one test per message type, so a change of the wire format is deliberate.
    use super::*;
    use crate::live::{Improvement, Jitter};
    use crate::metrics::MetricsTracker;
    use serde_json::json;

    fn sample(seq: u64) -> LiveSample {
        LiveSample {
            seq,
            t: 0.5,
            y_b: 0.001,
            y_b_dot: -0.25,
            q: [0.1, 0.2],
            q_dot: [1.0, 2.0],
            q_d: [0.15, 0.25],
            tau: [0.5, -0.5],
            tip: [0.4, 0.3],
            y_b_twin: f64::NAN,
            sigma_h12: 1.25,
            clipped: true,
            jitter_us: 12.5,
        }
    }

    fn fault() -> Fault {
        Fault {
            t: 0.1,
            reason: "|τ| exceeded 50 N m",
            settings: Settings::default(),
        }
    }

    fn default_settings_json() -> Value {
        json!({"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true,
               "tde": "filtered", "damping_sign": "flipped", "h12_arg": "qd", "filter_hz": 4.0,
               "filter_order": 3, "mhat": [0.028, 0.005], "torque_limit": null, "quantize": true,
               "base_stiffness": 38.67, "base_mass": 4.0, "base_damping": 1.35,
               "friction_scale": 1.0})
    }

    fn hello(rerun_url: Option<&str>) -> StreamMsg {
        let s = Settings::default();
        StreamMsg::Hello(Hello {
            gains: s.view(Group::Gains),
            config: s.view(Group::Config),
            limits: Limits::new(),
            paused: false,
            motion: None,
            motion_start_t: None,
            fault: None,
            rerun_url: rerun_url.map(String::from),
            seq: Some(3),
        })
    }

    fn msg(e: &Event) -> Value {
        serde_json::from_str(&StreamMsg::of_event(e, |h| h).to_text()).unwrap()
    }

    #[test]
    fn history_csv_is_the_spec_csv_plus_the_twin() {
        assert_eq!(
            HISTORY_HEADER,
            format!("{},y_b_twin", crate::experiment::CSV_HEADER)
        );
        let mut out = String::new();
        history_row(&sample(1), &mut out);
        assert_eq!(
            out,
            "0.5,0.001,-0.25,0.1,0.2,1,2,0.5,-0.5,0.15,0.25,0.4,0.3,NaN\n"
        );
    }

    #[test]
    fn samples_frame_golden() {
        let batch = [sample(7), sample(8)];
        let cols = serde_json::to_string(&SampleColumns::of(&batch)).unwrap();
        let text = samples_frame(3, &cols);
        let v: Value = serde_json::from_str(&text).unwrap();
        let typed = serde_json::to_value(SamplesFrame {
            kind: "samples",
            missed: 3,
            samples: SampleColumns::of(&batch),
        })
        .unwrap();
        assert_eq!(v, typed);
        assert_eq!(v["type"], "samples");
        assert_eq!(v["missed"], 3);
        assert_eq!(v["seq0"], 7);
        assert_eq!(v["n"], 2);
        assert_eq!(v["cols"]["t"], json!([0.5, 0.5]));
        assert_eq!(v["cols"]["q2_d"], json!([0.25, 0.25]));
        assert_eq!(v["cols"]["y_b_twin"], json!([null, null]));
        assert_eq!(v["cols"]["clipped"], json!([1.0, 1.0]));
        let keys: Vec<&str> = v["cols"]
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut want: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
        want.sort();
        assert_eq!(keys, want);
        let empty = serde_json::to_value(SampleColumns::of(&[])).unwrap();
        assert_eq!(empty["seq0"], Value::Null);
        assert_eq!(empty["n"], 0);
    }

    #[test]
    fn event_frames_golden() {
        let s = Settings::default();
        assert_eq!(
            msg(&Event::Gains {
                settings: s,
                seq: 5,
                t: 0.01
            }),
            json!({"type": "event", "kind": "gains", "seq": 5, "t": 0.01,
                   "gains": {"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true}})
        );
        let mut config = default_settings_json();
        for k in ["kp", "kd", "kbd", "damping"] {
            config.as_object_mut().unwrap().remove(k);
        }
        assert_eq!(
            msg(&Event::Config {
                settings: s,
                reset: true,
                seq: 6,
                t: 0.0
            }),
            json!({"type": "event", "kind": "config", "config": config, "reset": true, "seq": 6, "t": 0.0})
        );
        assert_eq!(
            msg(&Event::MotionStart {
                motion: TrajectoryKind::Cubic,
                seq: 9,
                t: 1.0,
                duration: 2.0
            }),
            json!({"type": "event", "kind": "motion_start", "motion": "cubic", "seq": 9, "t": 1.0, "duration": 2.0})
        );
        assert_eq!(
            msg(&Event::MotionEnd {
                motion: TrajectoryKind::Circle,
                t: 3.0
            }),
            json!({"type": "event", "kind": "motion_end", "motion": "circle", "t": 3.0})
        );
        assert_eq!(
            msg(&Event::Reset { seq: 11 }),
            json!({"type": "event", "kind": "reset", "seq": 11, "t": 0.0})
        );
        assert_eq!(
            msg(&Event::Paused {
                paused: true,
                t: 2.0
            }),
            json!({"type": "event", "kind": "paused", "t": 2.0})
        );
        assert_eq!(
            msg(&Event::Paused {
                paused: false,
                t: 2.0
            }),
            json!({"type": "event", "kind": "resumed", "t": 2.0})
        );
        assert_eq!(
            msg(&Event::Kick {
                impulse_ns: 0.05,
                t: 4.0
            }),
            json!({"type": "event", "kind": "kick", "impulse_ns": 0.05, "t": 4.0})
        );
        assert_eq!(
            msg(&Event::Fault(fault())),
            json!({"type": "event", "kind": "fault",
                   "fault": {"t": 0.1, "reason": "|τ| exceeded 50 N m", "settings": default_settings_json()}})
        );
    }

    #[test]
    fn metrics_and_loop_golden() {
        let live = MetricsTracker::new(2.0, None, DT).report(false);
        let report = MetricsReport {
            motion: Some(TrajectoryKind::Cubic),
            motion_start_t: Some(1.0),
            t_motion_s: 0.5,
            live,
            twin: live,
            improvement_pct: Improvement {
                settling_time: None,
                rms_base: Some(10.0),
                peak: None,
            },
        };
        let v = msg(&Event::Metrics(report));
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "improvement_pct",
                "live",
                "motion",
                "motion_start_t",
                "t_motion_s",
                "twin",
                "type"
            ]
        );
        assert_eq!(v["type"], "metrics");
        assert_eq!(v["live"], serde_json::to_value(live).unwrap());
        assert_eq!(
            v["improvement_pct"],
            json!({"settling_time": null, "rms_base": 10.0, "peak": null})
        );

        let h = LoopHealth {
            rate_hz: 500.0,
            ticks: 10,
            overruns: 1,
            sim_time_s: 0.02,
            realtime_factor: 1.0,
            jitter_us: Jitter {
                p50: 1.0,
                p99: 2.0,
                max: 3.0,
            },
            dropped: 0,
            clients: 0,
            paused: false,
        };
        let v: Value = serde_json::from_str(
            &StreamMsg::of_event(&Event::Health(h), |h| LoopHealth {
                clients: 2,
                dropped: 4,
                ..h
            })
            .to_text(),
        )
        .unwrap();
        assert_eq!(
            v,
            json!({"type": "loop", "rate_hz": 500.0, "ticks": 10, "overruns": 1, "sim_time_s": 0.02,
                   "realtime_factor": 1.0, "jitter_us": {"p50": 1.0, "p99": 2.0, "max": 3.0},
                   "dropped": 4, "clients": 2, "paused": false})
        );
    }

    #[test]
    fn hello_state_and_limits_golden() {
        let hello = hello(Some("http://127.0.0.1:9090/"));
        let v: Value = serde_json::from_str(&hello.to_text()).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "config",
                "fault",
                "gains",
                "limits",
                "motion",
                "motion_start_t",
                "paused",
                "rerun_url",
                "seq",
                "type"
            ]
        );
        assert_eq!(v["type"], "hello");

        let l = serde_json::to_value(Limits::new()).unwrap();
        assert_eq!(
            l["gains"]["kbd"],
            json!({"name": "kbd", "min": 0.0, "max": 1000.0, "unit": "1/s", "step": 1.0, "paper": 40.0})
        );
        assert_eq!(l["gains"]["kp"]["paper"], json!([30.0, 30.0]));
        assert_eq!(l["config"]["torque_limit"]["paper"], Value::Null);
        assert_eq!(l["config"]["filter_order"]["paper"], json!(3));
        assert_eq!(l["config"].as_object().unwrap().len(), 8);
        assert_eq!(l["enums"]["tde"], json!(["filtered", "raw"]));
        assert_eq!(l["enums"]["trajectory"], json!(["cubic", "circle"]));
        assert_eq!(l["paper"]["kbd_paper_literal"], 300.0);
        assert_eq!(l["defaults"], default_settings_json());
        assert_eq!(l["dt"], 0.002);
        assert_eq!(l["impulse_ns"]["max"], 5.0);

        let st = serde_json::to_value(State::new(Some(sample(4)), None, true)).unwrap();
        assert_eq!(
            st,
            json!({"seq": 4, "tick": 4, "t": 0.5, "y_b": 0.001, "y_b_dot": -0.25, "q": [0.1, 0.2],
                   "q_dot": [1.0, 2.0], "q_d": [0.15, 0.25], "tau": [0.5, -0.5], "tip": [0.4, 0.3],
                   "y_b_twin": null, "sigma_h12": 1.25, "clipped": true, "fault": null, "paused": true})
        );
        let st = serde_json::to_value(State::new(None, Some(fault()), false)).unwrap();
        assert_eq!(st["seq"], Value::Null);
        assert_eq!(st["fault"]["settings"], default_settings_json());
        assert_eq!(st.as_object().unwrap().len(), 3);
    }

    /// `export const NAME = Object.freeze([...])` or `({...})` in web/js/protocol.js: the
    /// quoted strings inside (the values, for an object).
    fn js_list(js: &str, name: &str) -> Vec<String> {
        let start = js
            .find(&format!("export const {name} = Object.freeze("))
            .unwrap_or_else(|| panic!("web/js/protocol.js has no {name}"));
        let body = &js[start..];
        let end = body.find(");").expect("closing );");
        let body = &body[..end];
        let body = &body[body.find(['[', '{']).unwrap()..];
        let mut out = Vec::new();
        let mut rest = body;
        while let Some(a) = rest.find('"') {
            let b = rest[a + 1..].find('"').unwrap() + a + 1;
            let before = rest[..a].trim_end();
            // In an object, a key is followed by ':'; keep only the values.
            let after = rest[b + 1..].trim_start();
            if !after.starts_with(':') || before.ends_with(':') {
                out.push(rest[a + 1..b].to_string());
            }
            rest = &rest[b + 1..];
        }
        out
    }

    fn keys(v: &Value) -> Vec<String> {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    }

    fn sorted(mut v: Vec<String>) -> Vec<String> {
        v.sort();
        v
    }

    #[test]
    fn web_protocol_js_keys_match_the_server() {
        let js =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/js/protocol.js"))
                .unwrap();
        let cols: Vec<String> = COLUMNS.iter().map(|c| c.0.to_string()).collect();
        assert_eq!(js_list(&js, "SAMPLE_KEYS"), cols, "SAMPLE_KEYS");
        let group = |g| -> Vec<String> {
            FIELDS
                .iter()
                .filter(|f| f.group == g)
                .map(|f| f.name.to_string())
                .collect()
        };
        assert_eq!(
            js_list(&js, "GAINS_KEYS"),
            group(Group::Gains),
            "GAINS_KEYS"
        );
        assert_eq!(
            js_list(&js, "CONFIG_KEYS"),
            group(Group::Config),
            "CONFIG_KEYS"
        );

        let s = Settings::default();
        let hello = hello(None);
        let hello: Value = serde_json::from_str(&hello.to_text()).unwrap();
        assert_eq!(
            sorted(js_list(&js, "HELLO_KEYS")),
            keys(&hello),
            "HELLO_KEYS"
        );
        let live = MetricsTracker::new(2.0, None, DT).report(false);
        let metrics = msg(&Event::Metrics(MetricsReport {
            motion: None,
            motion_start_t: None,
            t_motion_s: 0.0,
            live,
            twin: live,
            improvement_pct: Improvement {
                settling_time: None,
                rms_base: None,
                peak: None,
            },
        }));
        assert_eq!(
            sorted(js_list(&js, "METRICS_KEYS")),
            keys(&metrics),
            "METRICS_KEYS"
        );
        let health = msg(&Event::Health(LoopHealth::default()));
        assert_eq!(
            sorted(js_list(&js, "LOOP_KEYS")),
            keys(&health),
            "LOOP_KEYS"
        );

        let types = [
            hello["type"].clone(),
            metrics["type"].clone(),
            health["type"].clone(),
            msg(&Event::Reset { seq: 0 })["type"].clone(),
            json!("samples"),
        ];
        let mut types: Vec<String> = types
            .iter()
            .map(|t| t.as_str().unwrap().to_string())
            .collect();
        types.sort();
        assert_eq!(sorted(js_list(&js, "MSG")), types, "MSG");

        let events = [
            Event::Gains {
                settings: s,
                seq: 0,
                t: 0.0,
            },
            Event::Config {
                settings: s,
                reset: false,
                seq: 0,
                t: 0.0,
            },
            Event::MotionStart {
                motion: TrajectoryKind::Cubic,
                seq: 0,
                t: 0.0,
                duration: 1.0,
            },
            Event::MotionEnd {
                motion: TrajectoryKind::Cubic,
                t: 0.0,
            },
            Event::Reset { seq: 0 },
            Event::Paused {
                paused: true,
                t: 0.0,
            },
            Event::Paused {
                paused: false,
                t: 0.0,
            },
            Event::Kick {
                impulse_ns: 0.0,
                t: 0.0,
            },
            Event::Fault(fault()),
        ];
        let kinds: Vec<String> = events
            .iter()
            .map(|e| msg(e)["kind"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(sorted(js_list(&js, "EVENT")), sorted(kinds), "EVENT");
    }
}
