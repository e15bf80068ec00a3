//! What the notebook keeps of one run: [`RunRecord`] (start time, motion, every setting, the
//! live and twin metrics, the improvement, the fault) and its 50 Hz [`Trace`], with the
//! trace's binary (database) and CSV forms. Plain data, no I/O.

use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;
use utoipa::ToSchema;

use crate::closed_loop::{DT, Sample, TICKS_PER_SECOND};
use crate::control::TrajectoryKind;
use crate::live::{Improvement, LiveSample, RunKind};
use crate::metrics::Metrics;
use crate::settings::{Settings, SettingsPatch, field_named};

/// Rate of the recorded traces [Hz].
pub const TRACE_HZ: u64 = 50;
/// Loop samples per trace row (500 Hz / 50 Hz).
pub const TRACE_EVERY: u64 = TICKS_PER_SECOND / TRACE_HZ;
/// Longest run the notebook records [s of motion time]; a run still going then is recorded
/// with `end = "time_limit"` (bounds the memory a never-settling run can pin: ≤ 530 kB).
pub const MAX_RUN_S: f64 = 120.0;
/// The trace columns, in row order: time since the motion started [s], y_b and the twin's y_b
/// [m], q [rad], q_d [rad], τ [N m], tip [m].
pub const TRACE_COLUMNS: [&str; 11] = [
    "t", "y_b", "y_b_twin", "q1", "q2", "q1_d", "q2_d", "tau1", "tau2", "tip_x", "tip_y",
];

/// Where a run came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[schema(as = RunSource)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The live loop of `serve` (the dashboard or the API).
    Live,
    /// A headless `simulate` run.
    Simulate,
}

/// Why the recording of a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The live loop and its twin both settled and held (`SETTLED_HOLD_S`).
    Settled,
    /// The next motion started.
    NextMotion,
    /// The run was reset (`POST /api/reset`, or a filter/plant change).
    Reset,
    /// The live run diverged.
    Fault,
    /// [`MAX_RUN_S`] passed without both settling.
    TimeLimit,
    /// A base kick started a new comparison (recorded as a run of its own, kind `kick`).
    Kick,
    /// The server stopped during the run.
    Shutdown,
    /// A headless run reached its duration (or diverged: see `fault`).
    Finished,
}

/// The state the run started from: a headless `simulate` reproduces a live run exactly only
/// when it started at rest at the home position (0, 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StartState {
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub q_dot: [f64; 2],
    /// Base displacement [m].
    pub y_b: f64,
    /// Base velocity [m/s].
    pub y_b_dot: f64,
}

impl StartState {
    /// At rest at (0, 0): what every headless run starts from.
    pub const HOME: Self = Self {
        q: [0.0; 2],
        q_dot: [0.0; 2],
        y_b: 0.0,
        y_b_dot: 0.0,
    };

    /// The state of the first sample of a run.
    pub fn of(s: &LiveSample) -> Self {
        Self {
            q: s.q,
            q_dot: s.q_dot,
            y_b: s.y_b,
            y_b_dot: s.y_b_dot,
        }
    }

    /// True when the run started (one tick after the motion start) close to rest at (0, 0):
    /// within 1 mrad, 1 µm and their rates within 1e-3 per second. A headless run of the same
    /// settings then starts from the same state.
    pub fn is_home_at_rest(&self) -> bool {
        self.is_at_rest_at([0.0, 0.0])
    }

    /// True when the run started close to rest at the posture `q` [rad] (the tolerances of
    /// [`StartState::is_home_at_rest`]): `simulate --start-q` then starts from the same state.
    pub fn is_at_rest_at(&self, q: [f64; 2]) -> bool {
        let small = |x: f64, tol: f64| x.abs() <= tol;
        self.q.iter().zip(q).all(|(&a, b)| small(a - b, 1e-3))
            && self.q_dot.iter().all(|&v| small(v, 0.05))
            && small(self.y_b, 1e-6)
            && small(self.y_b_dot, 1e-3)
    }
}

/// The fault of a run that diverged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunFault {
    /// Time since the motion started [s].
    pub t_s: f64,
    /// The divergence rule that fired.
    pub reason: String,
}

/// One recorded run without its trace (its JSON is the summary the API lists).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunRecord {
    /// Wall-clock start, RFC 3339 UTC (e.g. `2026-12-14T19:48:01.123Z`).
    pub started_at: String,
    /// Live loop or headless.
    pub source: Source,
    /// What started the run: a motion (`cubic`, `circle`) or a base kick (`kick`).
    pub kind: RunKind,
    /// The trajectory (for a kick: the motion the arm was running or last ran, `cubic` if
    /// none).
    pub motion: TrajectoryKind,
    /// The posture the run started from [rad]: the hold the motion left (a return cubic
    /// starts at (1, 1)), or the posture held when the base was kicked.
    pub start_q: [f64; 2],
    /// The posture the run ends in and holds [rad].
    pub end_q: [f64; 2],
    /// What the run was, in words: `cubic (1,1) → (0,0)`, `circle (0,0) → (0.93,2.1)`,
    /// `kick 0.5 N s at (1,1)`.
    pub direction: String,
    /// The impulse of a kick [N s] (`null` for a motion).
    #[schema(required = true)]
    pub kick_impulse_ns: Option<f64>,
    /// Recorded length, from the motion start to the end [s].
    pub duration_s: f64,
    /// Why the recording ended.
    pub end: EndReason,
    /// Every setting at the motion start. Read back over `Settings::default()`, so a run
    /// recorded before a setting existed still loads (with that setting's default).
    #[serde(deserialize_with = "settings_over_defaults")]
    pub settings: Settings,
    /// When a setting first changed during the run, since the motion start [s]; the metrics
    /// then mix two settings (`null`: none did).
    #[schema(required = true)]
    pub settings_changed_at_s: Option<f64>,
    /// The state the run started from.
    pub start: StartState,
    /// Live loop (damping as set).
    pub live: Metrics,
    /// Twin (damping off, same start state).
    pub twin: Metrics,
    /// 100·(twin − live)/twin per metric [%].
    pub improvement_pct: Improvement,
    /// The fault, if the live run diverged.
    #[schema(required = true)]
    pub fault: Option<RunFault>,
}

impl RunRecord {
    /// A record of a run that has not moved yet (for schemas, key lists and tests).
    pub fn example() -> Self {
        let m = crate::metrics::MetricsTracker::new(2.0, None, DT).report(false);
        Self {
            started_at: "2026-01-01T00:00:00.000Z".into(),
            source: Source::Live,
            kind: RunKind::Cubic,
            motion: TrajectoryKind::Cubic,
            start_q: [0.0, 0.0],
            end_q: [1.0, 1.0],
            direction: direction(RunKind::Cubic, [0.0, 0.0], [1.0, 1.0], None),
            kick_impulse_ns: None,
            duration_s: 0.0,
            end: EndReason::Settled,
            settings: Settings::default(),
            settings_changed_at_s: None,
            start: StartState::HOME,
            live: m,
            twin: m,
            improvement_pct: Improvement::of(&m, &m),
            fault: None,
        }
    }

    /// The comment lines the run's CSV opens with (`#`, then the data's header): what the run
    /// was, where it started, its gains and its settling (`did not settle` if it never did).
    pub fn csv_comment(&self, id: i64) -> String {
        let q = self.start_q;
        let settling = match self.live.settling_time_s {
            Some(s) if !self.did_not_settle() => format!("settling {s} s"),
            _ => "did not settle".into(),
        };
        let changed = self
            .settings_changed_at_s
            .map_or(String::new(), |t| format!("; settings changed {t:.2} s in"));
        format!(
            "# active-damping run {id}: {}; start_q {},{}; Kbd {}; {settling}{changed}\n",
            self.direction, q[0], q[1], self.settings.gains.kbd
        )
    }

    /// True when the live run never settled (it ended still ringing, oscillating, not
    /// settled, or diverged): its settling time is no settling time.
    pub fn did_not_settle(&self) -> bool {
        self.live.status != crate::metrics::Status::Settled
            || self.live.sustained_oscillation.is_some()
            || self.fault.is_some()
    }

    /// Fills the fields a record written before they existed lacks (`kind`, `start_q`,
    /// `end_q`, `direction`, `kick_impulse_ns`) from what it has: its motion and the state it
    /// started in (a posture within 0.01 rad of (1, 1) is taken as the return cubic's start).
    pub fn upgrade_json(v: &mut Value) {
        let Some(o) = v.as_object_mut() else {
            return;
        };
        if o.contains_key("direction") {
            return;
        }
        let motion: TrajectoryKind = o
            .get("motion")
            .and_then(|m| serde_json::from_value(m.clone()).ok())
            .unwrap_or(TrajectoryKind::Cubic);
        let q = o
            .get("start")
            .and_then(|s| s.get("q"))
            .and_then(|q| serde_json::from_value::<[f64; 2]>(q.clone()).ok())
            .unwrap_or([0.0; 2]);
        let near =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01;
        let start_q = if near(q, [1.0, 1.0]) {
            [1.0, 1.0]
        } else {
            [0.0, 0.0]
        };
        let l = {
            let p = crate::sim::PlantParams::default();
            [p.l1, p.l2]
        };
        let end_q = end_posture(motion, start_q, l);
        let kind = RunKind::from(motion);
        o.insert("kind".into(), serde_json::json!(kind));
        o.insert("start_q".into(), serde_json::json!(start_q));
        o.insert("end_q".into(), serde_json::json!(end_q));
        o.insert(
            "direction".into(),
            Value::String(direction(kind, start_q, end_q, None)),
        );
        o.insert("kick_impulse_ns".into(), Value::Null);
    }
}

/// The posture a motion of `kind` from the hold `from` ends in [rad] (as the live loop runs
/// it: from (1, 1) the cubic goes back to (0, 0)).
pub fn end_posture(kind: TrajectoryKind, from: [f64; 2], l: [f64; 2]) -> [f64; 2] {
    let main = crate::closed_loop::next_trajectory(kind, from, l);
    main.eval(main.duration()).q
}

/// A posture as the labels write it: `(1,1)`, `(0.93,2.1)` (at most two decimals).
pub fn posture_label(q: [f64; 2]) -> String {
    let one = |x: f64| {
        let s = format!("{:.2}", if x.abs() < 5e-3 { 0.0 } else { x });
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    format!("({},{})", one(q[0]), one(q[1]))
}

/// What a run was, in words: `cubic (1,1) → (0,0)`, `kick 0.5 N s at (1,1)`.
pub fn direction(kind: RunKind, from: [f64; 2], to: [f64; 2], impulse_ns: Option<f64>) -> String {
    match kind {
        RunKind::Cubic => format!("cubic {} → {}", posture_label(from), posture_label(to)),
        RunKind::Circle => format!("circle {} → {}", posture_label(from), posture_label(to)),
        RunKind::Kick => format!(
            "kick{} at {}",
            impulse_ns.map_or(String::new(), |i| format!(" {i} N s")),
            posture_label(from)
        ),
    }
}

fn settings_over_defaults<'de, D: Deserializer<'de>>(d: D) -> Result<Settings, D::Error> {
    let mut v = Value::deserialize(d)?;
    if let Value::Object(o) = &mut v {
        // A setting removed since the run was recorded is ignored, not fatal.
        o.retain(|k, _| field_named(k).is_some());
    }
    let patch = SettingsPatch::from_json(&v, None).map_err(serde::de::Error::custom)?;
    Settings::default()
        .patched(&patch)
        .map_err(serde::de::Error::custom)
}

/// The 50 Hz trace of a run: one row of [`TRACE_COLUMNS`] per 20 ms.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Rows in time order.
    pub rows: Vec<[f64; TRACE_COLUMNS.len()]>,
}

impl Trace {
    /// Sample period of the rows [s].
    pub const PERIOD_S: f64 = DT * TRACE_EVERY as f64;

    /// The row of a live sample at `t` [s] since the motion start.
    pub fn row(t: f64, s: &LiveSample) -> [f64; TRACE_COLUMNS.len()] {
        [
            t, s.y_b, s.y_b_twin, s.q[0], s.q[1], s.q_d[0], s.q_d[1], s.tau[0], s.tau[1], s.tip[0],
            s.tip[1],
        ]
    }

    /// The row of a headless sample and its twin's base displacement.
    pub fn headless_row(s: &Sample, y_b_twin: f64) -> [f64; TRACE_COLUMNS.len()] {
        [
            s.t, s.y, y_b_twin, s.q[0], s.q[1], s.q_d[0], s.q_d[1], s.tau[0], s.tau[1], s.tip[0],
            s.tip[1],
        ]
    }

    /// Column `name` of [`TRACE_COLUMNS`].
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let j = TRACE_COLUMNS.iter().position(|c| *c == name)?;
        Some(self.rows.iter().map(|r| r[j]).collect())
    }

    /// Little-endian f64s, row after row (the database form).
    pub fn to_blob(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.rows.len() * TRACE_COLUMNS.len() * 8);
        for r in &self.rows {
            for x in r {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out
    }

    /// The trace of [`Trace::to_blob`]'s bytes; `None` if the length is not whole rows.
    pub fn from_blob(b: &[u8]) -> Option<Self> {
        let row_bytes = TRACE_COLUMNS.len() * 8;
        if !b.len().is_multiple_of(row_bytes) {
            return None;
        }
        let rows = b
            .chunks_exact(row_bytes)
            .map(|chunk| {
                let mut r = [0.0; TRACE_COLUMNS.len()];
                for (x, c) in r.iter_mut().zip(chunk.chunks_exact(8)) {
                    *x = f64::from_le_bytes(c.try_into().expect("8 bytes"));
                }
                r
            })
            .collect();
        Some(Self { rows })
    }

    /// The trace as CSV: a header of [`TRACE_COLUMNS`], then one line per row.
    pub fn csv(&self) -> String {
        let mut out = String::with_capacity(64 + self.rows.len() * 160);
        out.push_str(&TRACE_COLUMNS.join(","));
        out.push('\n');
        for r in &self.rows {
            crate::experiment::write_csv(r, &mut out);
            out.push('\n');
        }
        out
    }
}

/// The current wall-clock time as RFC 3339 UTC with milliseconds.
pub fn now_rfc3339() -> String {
    let ts = jiff::Timestamp::now();
    // Whole milliseconds: shorter, and sorts the same as text.
    let ms = ts.as_millisecond();
    jiff::Timestamp::from_millisecond(ms).map_or_else(|_| ts.to_string(), |t| format!("{t:.3}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blob_round_trips_bit_for_bit() {
        let t = Trace {
            rows: vec![
                [0.1; 11],
                [
                    f64::NAN,
                    -0.0,
                    1e-300,
                    3.0,
                    4.0,
                    5.0,
                    6.0,
                    7.0,
                    8.0,
                    9.0,
                    10.0,
                ],
            ],
        };
        let b = t.to_blob();
        assert_eq!(b.len(), 2 * 11 * 8);
        let back = Trace::from_blob(&b).unwrap();
        assert_eq!(back.to_blob(), b);
        assert!(Trace::from_blob(&b[1..]).is_none());
        assert_eq!(t.csv().lines().next().unwrap(), TRACE_COLUMNS.join(","));
        assert_eq!(t.column("y_b").unwrap()[0], 0.1);
    }

    #[test]
    fn timestamps_are_rfc3339_utc_with_milliseconds() {
        let s = now_rfc3339();
        assert!(s.ends_with('Z'), "{s}");
        assert_eq!(s.len(), "2026-12-14T19:48:01.123Z".len(), "{s}");
        assert_eq!(TRACE_EVERY, 10);
    }
}
