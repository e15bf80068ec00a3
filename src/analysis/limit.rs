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
///
/// The answer is that of a coarse scan from 0 ([`SCAN_POINTS`] points, denser at low Kbd)
/// followed by bisection of the first unstable cell; both run against an [`Edge`], which
/// first locates the crossing from a guess by false position on ρ(Kbd) − 1 and then answers
/// every question below a stable or above an unstable Kbd it has seen without an eigenvalue
/// solve. For a loop that crosses once (stable below the limit, unstable above it: the
/// crossings this analysis reports) the result is the scan-and-bisect one bit for bit, in
/// about a third of the solves.
pub fn kbd_limit(lin: &LinearLoop, kbd_max: f64) -> Option<f64> {
    kbd_limit_from(lin, kbd_max, crate::limits::KBD_STABILITY_LIMIT_APPROX)
}

/// [`kbd_limit`], searching from `guess` [1/s] (where the limit probably is: a neighbouring
/// posture's). The guess changes only the cost.
pub fn kbd_limit_from(lin: &LinearLoop, kbd_max: f64, guess: f64) -> Option<f64> {
    let mut edge = Edge::new(lin);
    if edge.unstable(0.0) {
        return Some(0.0);
    }
    if lin.kbd_inert() {
        return None;
    }
    edge.locate(guess.clamp(KBD_TOLERANCE, kbd_max), kbd_max);
    let mut lo = 0.0;
    for i in 1..=SCAN_POINTS {
        let f = i as f64 / SCAN_POINTS as f64;
        let k = kbd_max * f * f;
        if edge.unstable(k) {
            return Some(bisect_edge(&mut edge, lo, k));
        }
        lo = k;
    }
    None
}

/// The linear loops of the postures one analysis visits and their full [`kbd_limit`]s, each
/// computed once (the motion ends are path postures too; the analysed posture is often one).
/// Postures within 1e-12 rad of each other are one posture.
pub struct Postures<'a> {
    settings: &'a Settings,
    seen: Vec<([f64; 2], LinearLoop, Option<Option<f64>>)>,
    /// Where a new posture's limit search starts [1/s] (the first limit found, else
    /// [`crate::limits::KBD_STABILITY_LIMIT_APPROX`]).
    guess: f64,
    /// dρ/dKbd at the last crossing located [s], for the next search's first step.
    slope: Option<f64>,
}

impl<'a> Postures<'a> {
    /// An empty cache for `settings` (validated).
    pub fn new(settings: &'a Settings) -> Self {
        Self {
            settings,
            seen: Vec::new(),
            guess: crate::limits::KBD_STABILITY_LIMIT_APPROX,
            slope: None,
        }
    }

    fn index(&mut self, q: [f64; 2]) -> usize {
        let near = |p: &[f64; 2]| (p[0] - q[0]).abs() <= 1e-12 && (p[1] - q[1]).abs() <= 1e-12;
        match self.seen.iter().position(|(p, _, _)| near(p)) {
            Some(i) => i,
            None => {
                self.seen.push((q, LinearLoop::at(self.settings, q), None));
                self.seen.len() - 1
            }
        }
    }

    /// The linear loop at `q` [rad].
    pub fn lin(&mut self, q: [f64; 2]) -> &LinearLoop {
        let i = self.index(q);
        &self.seen[i].1
    }

    /// [`kbd_limit`] at `q` [rad] up to `kbd_max` [1/s] (one `kbd_max` per cache).
    pub fn limit(&mut self, q: [f64; 2], kbd_max: f64) -> Option<f64> {
        let i = self.index(q);
        if let Some(l) = self.seen[i].2 {
            return l;
        }
        let l = kbd_limit_from(&self.seen[i].1, kbd_max, self.guess);
        self.seen[i].2 = Some(l);
        if let Some(l) = l.filter(|l| *l > 0.0) {
            self.guess = l;
        }
        l
    }
}

/// The smallest limit over `postures` (each at most `kbd_max`), pruning a posture with one
/// evaluation when it is still stable at the best limit found so far. Returns the limit and
/// the posture it occurs at.
pub fn kbd_limit_over(
    cache: &mut Postures,
    postures: impl IntoIterator<Item = [f64; 2]>,
    kbd_max: f64,
    start: Option<(f64, [f64; 2])>,
) -> Option<(f64, [f64; 2])> {
    let mut best = start;
    for q in postures {
        let found = match best {
            Some((limit, _)) => {
                let below = (limit - KBD_TOLERANCE).max(0.0);
                let slope = cache.slope;
                let mut edge = Edge::new(cache.lin(q));
                if !edge.unstable(below) {
                    continue;
                }
                let found = kbd_limit_below(&mut edge, below, slope);
                cache.slope = edge.slope().or(slope);
                found
            }
            None => cache.limit(q, kbd_max),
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
/// then bisect (a posture next to one already analysed has its limit close by). The steps
/// and the bisection run against `edge`, located first from twice the distance to the edge
/// that ρ at `upper` and `slope` (dρ/dKbd [s] near a neighbour's crossing) suggest.
fn kbd_limit_below(edge: &mut Edge, upper: f64, slope: Option<f64>) -> Option<f64> {
    let rho = edge.unstable(upper).then_some(edge.unstable.1);
    let guess = match (rho, slope) {
        (Some(rho), Some(slope)) if rho.is_finite() => {
            (upper - 2.0 * (rho - 1.0) / slope).clamp(upper / 1.1, upper - KBD_TOLERANCE / 8.0)
        }
        _ => upper / 1.1,
    };
    edge.locate(guess, upper);
    let mut hi = upper;
    loop {
        let lo = hi * 0.9;
        if lo < 1.0 {
            return Some(if edge.unstable(0.0) {
                0.0
            } else {
                bisect_edge(edge, 0.0, hi)
            });
        }
        if !edge.unstable(lo) {
            return Some(bisect_edge(edge, lo, hi));
        }
        hi = lo;
    }
}

/// The minimum limit along a trajectory: [`PATH_POSTURES`] postures evenly in time, then four
/// more around the lowest (a quarter and a half step to each side). Returns the limit and its
/// posture.
pub fn kbd_limit_along(
    cache: &mut Postures,
    kind: TrajectoryKind,
    l: [f64; 2],
    kbd_max: f64,
) -> Option<(f64, [f64; 2])> {
    let traj = Trajectory::of_kind(kind, l);
    let tf = traj.duration();
    let dt = tf / (PATH_POSTURES - 1) as f64;
    let at = |t: f64| traj.eval(t.clamp(0.0, tf)).q;
    let coarse = kbd_limit_over(
        cache,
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
    kbd_limit_over(cache, refine, kbd_max, Some(coarse))
}

/// The first unstable Kbd in [lo, hi] (lo stable, hi unstable), to [`KBD_TOLERANCE`], by
/// bisection against `edge` (most midpoints answered from what it knows).
pub(crate) fn bisect_edge(edge: &mut Edge, mut lo: f64, mut hi: f64) -> f64 {
    while hi - lo > KBD_TOLERANCE {
        let mid = 0.5 * (lo + hi);
        if edge.unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Whether `lin` is unstable at a Kbd, remembering the highest stable and the lowest unstable
/// Kbd evaluated (with their spectral radii): a loop that crosses the unit circle once is
/// stable below the one and unstable above the other, so only a Kbd between them needs an
/// eigenvalue solve.
pub(crate) struct Edge<'a> {
    lin: &'a LinearLoop,
    /// Highest Kbd seen stable [1/s] and ρ there.
    stable: (f64, f64),
    /// Lowest Kbd seen unstable [1/s] and ρ there.
    unstable: (f64, f64),
    /// Eigenvalue solves so far.
    pub solves: usize,
}

impl<'a> Edge<'a> {
    pub(crate) fn new(lin: &'a LinearLoop) -> Self {
        Self {
            lin,
            stable: (f64::NEG_INFINITY, 0.0),
            unstable: (f64::INFINITY, f64::INFINITY),
            solves: 0,
        }
    }

    /// dρ/dKbd across the known bracket [s], if both ends are known and ρ rises across it.
    fn slope(&self) -> Option<f64> {
        let ((a, ra), (b, rb)) = (self.stable, self.unstable);
        let s = (rb - ra) / (b - a);
        (a.is_finite() && b.is_finite() && s.is_finite() && s > 0.0).then_some(s)
    }

    /// ρ ≥ 1 at `kbd` [1/s], from what is known or by one solve.
    pub(crate) fn unstable(&mut self, kbd: f64) -> bool {
        if kbd <= self.stable.0 {
            return false;
        }
        if kbd >= self.unstable.0 {
            return true;
        }
        self.solve(kbd)
    }

    fn solve(&mut self, kbd: f64) -> bool {
        self.solves += 1;
        let rho = modes::spectral_radius(&self.lin.matrix(kbd));
        if rho >= 1.0 {
            self.unstable = (kbd, rho);
            true
        } else {
            self.stable = (kbd, rho);
            false
        }
    }

    /// Narrows the known bracket around the crossing: from `guess` [1/s] up by ×1.5 steps (to
    /// `kbd_max`) or down by ÷1.5 steps (to 0) until it is bracketed, then false position on
    /// ρ − 1 (Illinois: an end kept twice has its weight halved; kept four times, bisection)
    /// down to a width of [`KBD_TOLERANCE`] / 8. Only a cost: the answers that follow are the
    /// same whatever this finds.
    pub(crate) fn locate(&mut self, guess: f64, kbd_max: f64) {
        let mut k = guess;
        if !self.unstable(k) {
            while self.unstable.0 > kbd_max {
                if k >= kbd_max {
                    return;
                }
                k = (k * 1.5).min(kbd_max);
                self.unstable(k);
            }
        } else {
            loop {
                let next = k / 1.5;
                if next <= self.stable.0 {
                    break;
                }
                if next < 1.0 {
                    self.unstable(0.0);
                    break;
                }
                if !self.unstable(next) {
                    break;
                }
                k = next;
            }
        }
        if !(self.stable.0.is_finite() && self.unstable.0.is_finite()) {
            return;
        }
        let (mut wa, mut wb) = (1.0, 1.0);
        let mut kept = 0; // steps in a row that moved the same end
        let mut last = false;
        while self.unstable.0 - self.stable.0 > KBD_TOLERANCE / 8.0 {
            let ((a, ra), (b, rb)) = (self.stable, self.unstable);
            let width = b - a;
            let (fa, fb) = (wa * (ra - 1.0), wb * (rb - 1.0));
            let mut k = if kept >= 4 || !fb.is_finite() {
                0.5 * (a + b)
            } else {
                a - fa * width / (fb - fa)
            };
            // Keep off the ends so each step shrinks the bracket.
            let margin = width / 64.0;
            k = k.clamp(a + margin, b - margin);
            let now = self.solve(k);
            if now == last {
                kept += 1;
                // The end that stayed gets half the weight.
                if now {
                    wa *= 0.5;
                } else {
                    wb *= 0.5;
                }
            } else {
                kept = 1;
                (wa, wb) = (1.0, 1.0);
            }
            last = now;
        }
    }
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::settings::SettingsPatch;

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

    /// The scan-and-bisect search with an eigenvalue solve for every question (the search
    /// [`kbd_limit`] must reproduce).
    fn reference_limit(lin: &LinearLoop, kbd_max: f64) -> Option<f64> {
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

    /// The step-down-and-bisect search likewise.
    fn reference_below(lin: &LinearLoop, upper: f64) -> f64 {
        let unstable = |k: f64| modes::spectral_radius(&lin.matrix(k)) >= 1.0;
        let mut hi = upper;
        loop {
            let lo = hi * 0.9;
            if lo < 1.0 {
                return if unstable(0.0) {
                    0.0
                } else {
                    bisect(&unstable, 0.0, hi)
                };
            }
            if !unstable(lo) {
                return bisect(&unstable, lo, hi);
            }
            hi = lo;
        }
    }

    fn cases() -> Vec<Settings> {
        let d = Settings::default();
        let patch = |v| {
            d.patched(&SettingsPatch::from_json(&v, None).unwrap())
                .unwrap()
        };
        vec![
            d,
            patch(serde_json::json!({"filter_order": 6, "filter_hz": 8})),
            d.with_number("mhat1", 0.028 * 0.7).unwrap(),
            patch(serde_json::json!({"h12_arg": "q", "damping_sign": "paper"})),
            patch(serde_json::json!({"tde": "raw"})),
            patch(serde_json::json!({"damping": false})),
            patch(serde_json::json!({"base_stiffness": 120, "base_mass": 1.2})),
        ]
    }

    #[test]
    fn the_edge_search_gives_the_scan_and_bisect_answer_bit_for_bit() {
        let mut solves = (0, 0);
        for s in cases() {
            for q in [
                [1.0, 1.0],
                [0.0, 0.0],
                [0.77, 0.77],
                [-0.5, 1.0],
                [-0.3, 1.8],
            ] {
                let lin = LinearLoop::at(&s, q);
                let want = reference_limit(&lin, 1000.0);
                for guess in [1.0, 40.0, 115.0, 600.0, 1000.0] {
                    assert_eq!(
                        kbd_limit_from(&lin, 1000.0, guess),
                        want,
                        "{q:?} from {guess}"
                    );
                }
                if let Some(w) = want.filter(|w| *w > 2.0) {
                    for (upper, slope) in [
                        (w * 1.02, Some(1e-4)),
                        (w * 1.3, None),
                        (w * 3.0, Some(1e-7)),
                        (w + 0.01, Some(1.0)),
                    ] {
                        let mut edge = Edge::new(&lin);
                        edge.unstable(upper);
                        let got = kbd_limit_below(&mut edge, upper, slope);
                        assert_eq!(got, Some(reference_below(&lin, upper)), "{q:?} {upper}");
                        solves.0 += edge.solves;
                    }
                }
                let mut edge = Edge::new(&lin);
                edge.unstable(0.0);
                edge.locate(115.0, 1000.0);
                solves.1 += 1;
            }
        }
        eprintln!("solves: {solves:?}");
    }

    #[test]
    fn the_edge_answers_from_what_it_has_seen() {
        let lin = LinearLoop::at(&Settings::default(), [1.0, 1.0]);
        let limit = reference_limit(&lin, 1000.0).unwrap();
        let mut edge = Edge::new(&lin);
        assert!(edge.unstable(limit));
        assert!(!edge.unstable(limit - KBD_TOLERANCE));
        assert_eq!(edge.solves, 2);
        // Known from the two: no solve.
        assert!(edge.unstable(limit + 10.0));
        assert!(!edge.unstable(limit - 10.0));
        assert_eq!(edge.solves, 2);
        // The search from any guess solves far fewer than the scan's ~27.
        let mut edge = Edge::new(&lin);
        edge.unstable(0.0);
        edge.locate(40.0, 1000.0);
        let width = edge.unstable.0 - edge.stable.0;
        assert!(width <= KBD_TOLERANCE / 8.0, "{width}");
        assert!(edge.stable.0 < limit && limit - KBD_TOLERANCE <= edge.unstable.0);
        assert!(edge.solves <= 12, "{}", edge.solves);
    }
}
