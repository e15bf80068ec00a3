//! Where the edge is: the smallest Kbd at which the linear loop becomes unstable at a posture
//! (a coarse scan, then bisection to [`KBD_TOLERANCE`]), its minimum over the postures a
//! trajectory passes through, and the root locus of Kbd.

use serde::Serialize;

use super::linear::LinearLoop;
use super::modes::{self, Mode};
use crate::control::{Trajectory, TrajectoryKind};
use crate::settings::Settings;

/// Width of the final bisection bracket [1/s].
pub const KBD_TOLERANCE: f64 = 0.05;
/// Coarse-scan points over the Kbd range (denser at low Kbd, where the limits are).
const SCAN_POINTS: usize = 48;
/// Postures sampled along a trajectory for its minimum limit (then refined around the lowest).
pub const PATH_POSTURES: usize = 13;

/// The smallest Kbd in [0, `kbd_max`] at which `lin` is unstable (ρ ≥ 1), to within
/// [`KBD_TOLERANCE`] (the value returned is unstable, the one 0.05 below it stable); `None`
/// if it is stable over the whole range.
pub fn kbd_limit(lin: &LinearLoop, kbd_max: f64) -> Option<f64> {
    let unstable = |k: f64| modes::spectral_radius(&lin.matrix(k)) >= 1.0;
    if unstable(0.0) {
        return Some(0.0);
    }
    if lin.kbd_inert() {
        return None;
    }
    let mut lo = 0.0;
    for i in 1..=SCAN_POINTS {
        let f = i as f64 / SCAN_POINTS as f64;
        let k = kbd_max * f * f;
        if unstable(k) {
            return Some(bisect(&unstable, lo, k));
        }
        lo = k;
    }
    None
}

/// The smallest limit over `postures` (each at most `kbd_max`), pruning a posture with one
/// evaluation when it is still stable at the best limit found so far. Returns the limit and
/// the posture it occurs at.
pub fn kbd_limit_over(
    settings: &Settings,
    postures: impl IntoIterator<Item = [f64; 2]>,
    kbd_max: f64,
    start: Option<(f64, [f64; 2])>,
) -> Option<(f64, [f64; 2])> {
    let mut best = start;
    for q in postures {
        let lin = LinearLoop::at(settings, q);
        let found = match best {
            Some((limit, _)) => {
                let below = (limit - KBD_TOLERANCE).max(0.0);
                if modes::spectral_radius(&lin.matrix(below)) < 1.0 {
                    continue;
                }
                kbd_limit_below(&lin, below)
            }
            None => kbd_limit(&lin, kbd_max),
        };
        if let Some(limit) = found
            && best.is_none_or(|(b, _)| limit < b)
        {
            best = Some((limit, q));
        }
    }
    best
}

/// The limit of a loop known to be unstable at `upper` [1/s]: step down by 10 % until stable,
/// then bisect (a posture next to one already analysed has its limit close by).
fn kbd_limit_below(lin: &LinearLoop, upper: f64) -> Option<f64> {
    let unstable = |k: f64| modes::spectral_radius(&lin.matrix(k)) >= 1.0;
    let mut hi = upper;
    loop {
        let lo = hi * 0.9;
        if lo < 1.0 {
            return Some(if unstable(0.0) {
                0.0
            } else {
                bisect(&unstable, 0.0, hi)
            });
        }
        if !unstable(lo) {
            return Some(bisect(&unstable, lo, hi));
        }
        hi = lo;
    }
}

/// The minimum limit along a trajectory: [`PATH_POSTURES`] postures evenly in time, then four
/// more around the lowest (a quarter and a half step to each side). Returns the limit and its
/// posture.
pub fn kbd_limit_along(
    settings: &Settings,
    kind: TrajectoryKind,
    l: [f64; 2],
    kbd_max: f64,
) -> Option<(f64, [f64; 2])> {
    let traj = Trajectory::of_kind(kind, l);
    let tf = traj.duration();
    let dt = tf / (PATH_POSTURES - 1) as f64;
    let at = |t: f64| traj.eval(t.clamp(0.0, tf)).q;
    let coarse = kbd_limit_over(
        settings,
        (0..PATH_POSTURES).map(|i| at(dt * i as f64)),
        kbd_max,
        None,
    )?;
    // The time of the lowest coarse posture, to refine around it.
    let t_best = (0..PATH_POSTURES)
        .map(|i| dt * i as f64)
        .find(|t| at(*t) == coarse.1)
        .unwrap_or(0.0);
    let refine = [-0.5, -0.25, 0.25, 0.5].map(|f| at(t_best + f * dt));
    kbd_limit_over(settings, refine, kbd_max, Some(coarse))
}

/// The first unstable Kbd in [lo, hi] (lo stable, hi unstable), to [`KBD_TOLERANCE`].
pub(crate) fn bisect(unstable: &impl Fn(f64) -> bool, mut lo: f64, mut hi: f64) -> f64 {
    while hi - lo > KBD_TOLERANCE {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The poles at one Kbd of a root locus.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LocusPoint {
    /// Kbd [1/s].
    pub kbd: f64,
    /// Spectral radius max |z|.
    pub spectral_radius: f64,
    /// Every pole z = (re, im), both of each complex pair.
    pub poles: Vec<[f64; 2]>,
    /// The base mode at this Kbd.
    pub base_mode: Option<Mode>,
}

/// The poles over `n` Kbd values evenly from `from` to `to` [1/s]. The base mode is found
/// from eigenvectors at the first value and then followed by continuity (the pole nearest the
/// previous one), so each further point costs one eigenvalue computation.
pub fn root_locus(lin: &LinearLoop, from: f64, to: f64, n: usize) -> Vec<LocusPoint> {
    let mut base: Option<Mode> = None;
    (0..n)
        .map(|i| {
            let kbd = if n > 1 {
                from + (to - from) * i as f64 / (n - 1) as f64
            } else {
                from
            };
            let a = lin.matrix(kbd);
            let eig = modes::eigenvalues(&a).unwrap_or_default();
            let poles: Vec<[f64; 2]> = eig.iter().map(|z| [z.re, z.im]).collect();
            let spectral_radius = if poles.is_empty() {
                f64::INFINITY
            } else {
                eig.iter().map(|z| z.norm()).fold(0.0, f64::max)
            };
            base = match base {
                None => modes::modes(&a, &lin.vars).and_then(|m| modes::base_mode(&m)),
                Some(prev) => {
                    let p = nalgebra::Complex::new(prev.z[0], prev.z[1]);
                    eig.iter()
                        .filter(|z| z.im >= 0.0)
                        .min_by(|a, b| (*a - p).norm().total_cmp(&(*b - p).norm()))
                        .map(|z| Mode::following(*z, &prev))
                }
            };
            LocusPoint {
                kbd,
                spectral_radius,
                poles,
                base_mode: base,
            }
        })
        .collect()
}
