//! The Kbd edge of a motion set: for each motion, the linear limit at the posture it ends in
//! and the limit its quantised, nonlinear simulation shows (a scan up from 0: coarse, then
//! 1 1/s steps below the first unstable value — the edge is ragged, so no bisection), and the
//! binding one, the lowest. Cached per settings (Kbd aside) and motions. No I/O.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use serde::Serialize;

use super::motion::{Motion, MotionSet};
use super::stability::{Stability, kbd_limit};
use super::{Point, run_cancellable};
use crate::experiment::Experiment;
use crate::settings::Settings;

/// Run length of the scan's runs [s]: 30 s runs show the return cubic's limit cycle (from
/// Kbd ≈ 77) that a 20 s run cannot see growing yet.
pub const EDGE_DURATION: f64 = 30.0;
/// Kbd step of the coarse scan [1/s].
pub const COARSE_STEP: f64 = 4.0;
/// Kbd step of the fine scan [1/s].
pub const FINE_STEP: f64 = 1.0;
/// How far below the first unstable coarse value the fine scan starts [1/s]: stable islands
/// inside the ragged edge (80–82 and 84–89 settle on the return cubic, 77–79 do not) hide the
/// first failure from the coarse scan.
pub const FINE_WINDOW: f64 = 24.0;
/// A sustained amplitude within this factor of one base-encoder count is called quantisation.
pub const QUANTUM_TOLERANCE: f64 = 0.4;

/// Which kind of limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EdgeSource {
    /// The linear analysis of the sampled loop at the motion's end posture.
    Linear,
    /// The first unstable Kbd of the motion's simulation.
    Simulated,
}

/// The simulated limit of one motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SimulatedEdge {
    /// The first Kbd whose run is growing, sustained or diverged [1/s].
    pub kbd: f64,
    /// Its verdict.
    pub stability: Stability,
    /// The sustained oscillation's amplitude there [m], if the metrics saw one.
    pub amplitude_m: Option<f64>,
    /// Its frequency [rad/s].
    pub freq_rad_s: Option<f64>,
    /// The amplitude is about one base-encoder count ([`crate::control::BASE_QUANTUM`]).
    pub quantisation: bool,
}

/// One motion's limits.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct MotionEdge {
    /// The motion.
    #[schema(value_type = String, example = "cubic@1,1")]
    pub motion: Motion,
    /// Where it ends and holds [rad].
    pub end_posture: [f64; 2],
    /// The linear limit there [1/s] (`None`: stable over the Kbd range).
    pub linear: Option<f64>,
    /// The simulated limit (`None`: not scanned, or stable up to the linear limit).
    pub simulated: Option<SimulatedEdge>,
}

/// The lowest limit of the set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Binding {
    /// The limit [1/s].
    pub kbd: f64,
    /// The motion it belongs to.
    #[schema(value_type = String, example = "cubic@1,1")]
    pub motion: Motion,
    /// Linear or simulated.
    pub source: EdgeSource,
    /// The highest Kbd known good below it [1/s] (the simulated limit less one fine step;
    /// the linear limit itself).
    pub last_good: f64,
}

/// The limits of a motion set.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Edges {
    /// Each motion's.
    pub motions: Vec<MotionEdge>,
    /// The lowest, if any.
    pub binding: Option<Binding>,
    /// Simulation runs of the scan (0 when cached or linear only).
    pub evaluations: usize,
}

impl Edges {
    /// The lowest known limit at or below `kbd`, if `kbd` is past one.
    pub fn past(&self, kbd: f64) -> Option<EdgeSource> {
        let mut lowest: Option<(f64, EdgeSource)> = None;
        for m in &self.motions {
            let mut consider = |k: f64, s: EdgeSource| {
                if kbd >= k && lowest.is_none_or(|(l, _)| k < l) {
                    lowest = Some((k, s));
                }
            };
            if let Some(k) = m.linear {
                consider(k, EdgeSource::Linear);
            }
            if let Some(s) = m.simulated {
                consider(s.kbd, EdgeSource::Simulated);
            }
        }
        lowest.map(|(_, s)| s)
    }

    /// The simulated edge of `motion`, if found.
    pub fn simulated_of(&self, motion: &Motion) -> Option<SimulatedEdge> {
        self.motions
            .iter()
            .find(|m| m.motion == *motion)
            .and_then(|m| m.simulated)
    }
}

fn binding(motions: &[MotionEdge]) -> Option<Binding> {
    let mut best: Option<Binding> = None;
    for m in motions {
        let mut consider = |kbd: f64, source: EdgeSource, last_good: f64| {
            if best.is_none_or(|b| kbd < b.kbd) {
                best = Some(Binding {
                    kbd,
                    motion: m.motion,
                    source,
                    last_good,
                });
            }
        };
        if let Some(s) = m.simulated {
            consider(s.kbd, EdgeSource::Simulated, (s.kbd - FINE_STEP).max(0.0));
        }
        if let Some(k) = m.linear {
            consider(k, EdgeSource::Linear, k);
        }
    }
    best
}

/// What the edge depends on: the settings with Kbd aside (damping on) and the motions.
fn key(settings: &Settings, set: &MotionSet, simulated: bool) -> String {
    let mut s = *settings;
    s.gains.kbd = 0.0;
    s.gains.damping = true;
    let names: Vec<String> = set.motions.iter().map(Motion::name).collect();
    format!(
        "{}|{}|{simulated}",
        serde_json::to_string(&s).unwrap_or_default(),
        names.join(",")
    )
}

fn cache() -> &'static Mutex<HashMap<String, Edges>> {
    static CACHE: OnceLock<Mutex<HashMap<String, Edges>>> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The linear limits of `set` from `base`'s settings (no simulation; cached).
pub fn linear_edges(base: &Experiment, set: &MotionSet) -> Edges {
    let k = key(&base.settings, set, false);
    if let Some(e) = cache().lock().ok().and_then(|c| c.get(&k).cloned()) {
        return e;
    }
    let motions: Vec<MotionEdge> = set
        .motions
        .iter()
        .map(|m| {
            let e = m.apply(base);
            let lim = kbd_limit(&e);
            MotionEdge {
                motion: *m,
                end_posture: end_posture(&e),
                linear: lim.map(|l| l.kbd),
                simulated: None,
            }
        })
        .collect();
    let edges = Edges {
        binding: binding(&motions),
        motions,
        evaluations: 0,
    };
    if let Ok(mut c) = cache().lock() {
        c.insert(k, edges.clone());
    }
    edges
}

fn end_posture(e: &Experiment) -> [f64; 2] {
    let p = e.settings.loop_config().plant;
    let l = [p.l1, p.l2];
    let hold = e.start_q.unwrap_or_else(|| {
        crate::control::Trajectory::of_kind(e.trajectory, l)
            .eval(0.0)
            .q
    });
    let t = crate::closed_loop::next_trajectory(e.trajectory, hold, l);
    t.eval(t.duration()).q
}

/// A scan run is bad when its verdict is unstable or its metrics see a sustained oscillation.
fn bad(o: &super::Outcome) -> bool {
    o.stability.is_unstable() || o.report.metrics.sustained_oscillation.is_some()
}

/// Runs Kbd values `kbds[i]` on motion `motions[i]` (all at once) and answers each run.
fn scan(
    base: &Experiment,
    runs: &[(usize, f64)],
    set: &MotionSet,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<Vec<super::Outcome>> {
    let points: Vec<Point> = runs
        .iter()
        .enumerate()
        .map(|(i, &(m, kbd))| {
            let mut e = set.motions[m].apply(base);
            e.duration = EDGE_DURATION;
            e.settings.gains.kbd = kbd;
            e.settings.gains.damping = true;
            Point::new(i, vec![("kbd".into(), kbd)], e)
        })
        .collect();
    run_cancellable(&points, |_| {}, cancelled)
}

/// The linear and simulated limits of `set` from `base`'s settings (cached per settings, Kbd
/// aside); `None` if cancelled.
pub fn edges(
    base: &Experiment,
    set: &MotionSet,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<Edges> {
    let k = key(&base.settings, set, true);
    if let Some(mut e) = cache().lock().ok().and_then(|c| c.get(&k).cloned()) {
        e.evaluations = 0;
        return Some(e);
    }
    let mut edges = linear_edges(base, set);
    let top = |m: &MotionEdge| m.linear.unwrap_or(crate::limits::KBD.max);
    // Coarse: 0, 4, 8, … up to each motion's linear limit.
    let mut coarse = Vec::new();
    for (i, m) in edges.motions.iter().enumerate() {
        let n = (top(m) / COARSE_STEP).floor() as usize;
        coarse.extend((0..=n).map(|j| (i, j as f64 * COARSE_STEP)));
    }
    let out = scan(base, &coarse, set, cancelled)?;
    let mut evaluations = out.len();
    let first_coarse: Vec<Option<f64>> = (0..edges.motions.len())
        .map(|i| {
            coarse
                .iter()
                .zip(&out)
                .find(|((m, _), o)| *m == i && bad(o))
                .map(|((_, k), _)| *k)
        })
        .collect();
    // Fine: every 1 1/s over the window below each first unstable coarse value.
    let mut fine = Vec::new();
    for (i, c) in first_coarse.iter().enumerate() {
        if let Some(c) = *c {
            let from = (c - FINE_WINDOW).max(0.0);
            let n = ((c - from) / FINE_STEP).round() as usize;
            fine.extend((0..=n).map(|j| (i, from + j as f64 * FINE_STEP)));
        }
    }
    let out = scan(base, &fine, set, cancelled)?;
    evaluations += out.len();
    for (i, m) in edges.motions.iter_mut().enumerate() {
        m.simulated = fine
            .iter()
            .zip(&out)
            .find(|((mi, _), o)| *mi == i && bad(o))
            .map(|((_, kbd), o)| {
                let osc = o.report.metrics.sustained_oscillation;
                let amplitude_m = osc.map(|s| s.amplitude_m);
                let q = crate::control::BASE_QUANTUM;
                SimulatedEdge {
                    kbd: *kbd,
                    stability: o.stability,
                    amplitude_m,
                    freq_rad_s: osc.map(|s| s.freq_rad_s),
                    quantisation: amplitude_m
                        .is_some_and(|a| (a / q - 1.0).abs() <= QUANTUM_TOLERANCE),
                }
            });
    }
    edges.binding = binding(&edges.motions);
    if let Ok(mut c) = cache().lock() {
        c.insert(k, edges.clone());
    }
    edges.evaluations = evaluations;
    Some(edges)
}
