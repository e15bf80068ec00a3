//! Is a run's loop stable? A trace-based verdict from the base oscillation's envelope after the
//! motion, kept apart from "did not settle within the duration", and the stability limit of a
//! sweep. The one place a linear analysis plugs in later: [`kbd_limit`].

use serde::{Deserialize, Serialize};

use crate::metrics::Status;

/// Length of one envelope window [s]: longer than half a period of the slowest base mode
/// (π / 2.85 rad/s ≈ 1.1 s), so every window holds an extremum of |y_b|.
pub const WINDOW_S: f64 = 1.25;
/// A last window this many times above the smallest earlier one is a growing oscillation.
pub const GROWTH_RATIO: f64 = 1.25;
/// A decay per window over the later half of the windows slower than this is a sustained
/// oscillation. Measured on the nominal cubic: every stable Kbd (0–120) decays by 0.86 or
/// less per window in its tail; the limit cycles past the limit hold 0.97–1.03.
pub const SUSTAINED_RATIO: f64 = 0.92;
/// Fewest full windows after the motion a verdict needs.
pub const MIN_WINDOWS: usize = 3;

/// The verdict on one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Stability {
    /// The base oscillation decays (or is inside the settling band by the end).
    Stable,
    /// The divergence rule stopped the run.
    Diverged,
    /// The base oscillation grows after the motion.
    Growing,
    /// The base oscillation neither grows nor decays (a limit cycle).
    Sustained,
    /// The run is too short after the motion to judge.
    Undetermined,
}

impl Stability {
    /// Diverged, growing or sustained.
    pub fn is_unstable(self) -> bool {
        matches!(self, Self::Diverged | Self::Growing | Self::Sustained)
    }
}

/// The envelope of |y_b| after the motion: the peak of every full [`WINDOW_S`] window.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    t_motion: f64,
    window_ticks: u64,
    ticks: u64,
    current: f64,
    peaks: Vec<f64>,
}

impl Envelope {
    /// An envelope that starts at the end of the motion `t_motion` [s], for samples `dt` [s]
    /// apart.
    pub fn new(t_motion: f64, dt: f64) -> Self {
        Self {
            t_motion,
            window_ticks: (WINDOW_S / dt).round() as u64,
            ticks: 0,
            current: 0.0,
            peaks: Vec::new(),
        }
    }

    /// Adds the sample at time `t` [s] with base displacement `y` [m].
    pub fn push(&mut self, t: f64, y: f64) {
        if t < self.t_motion - 1e-9 {
            return;
        }
        self.current = self.current.max(y.abs());
        self.ticks += 1;
        if self.ticks == self.window_ticks {
            self.peaks.push(self.current);
            self.current = 0.0;
            self.ticks = 0;
        }
    }

    /// Peak |y_b| of each full window [m].
    pub fn peaks(&self) -> &[f64] {
        &self.peaks
    }

    /// The verdict given the run's final status and settling band half-width `band` [m].
    pub fn verdict(&self, status: Status, band: f64) -> Stability {
        judge(&self.peaks, status, band)
    }
}

/// The verdict from window peaks `peaks` [m], the final `status` and the band `band` [m].
pub fn judge(peaks: &[f64], status: Status, band: f64) -> Stability {
    if status == Status::Diverged {
        return Stability::Diverged;
    }
    let n = peaks.len();
    if n < MIN_WINDOWS {
        return Stability::Undetermined;
    }
    let last = peaks[n - 1];
    if last <= band {
        // Back inside the settling band: whatever rings is below the band (quantisation).
        return Stability::Stable;
    }
    let smallest_before = peaks[..n - 1].iter().copied().fold(f64::INFINITY, f64::min);
    if last > GROWTH_RATIO * smallest_before {
        return Stability::Growing;
    }
    // The later half: an approach to a limit cycle decays fast at first, then not at all.
    let mid = (n - 1) / 2;
    // x^(1/n) as e^(ln x / n): libm's powf differs between glibc variants.
    let per_window = crate::fmath::exp(crate::fmath::ln(last / peaks[mid]) / (n - 1 - mid) as f64);
    if per_window >= SUSTAINED_RATIO {
        return Stability::Sustained;
    }
    Stability::Stable
}

/// The first value (in sweep order) whose run is unstable, from `(value, verdict)` pairs.
pub fn first_unstable(points: impl IntoIterator<Item = (f64, Stability)>) -> Option<f64> {
    points
        .into_iter()
        .find(|(_, s)| s.is_unstable())
        .map(|(v, _)| v)
}

/// Where a Kbd stability limit came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitSource {
    /// The linear analysis of the sampled loop at the motion's end posture (`analysis`).
    LinearAnalysis,
    /// The first unstable value of a trace-judged Kbd sweep.
    TraceSweep,
}

/// A Kbd stability limit and its source.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KbdLimit {
    /// The limit [1/s].
    pub kbd: f64,
    /// How it was found.
    pub source: LimitSource,
    /// The posture it holds at [rad] (the linear analysis: where the motion ends).
    pub posture: Option<[f64; 2]>,
}

/// Kbd sweep resolution of the trace-based limit [1/s].
pub const LIMIT_STEP: f64 = 2.0;
/// Highest Kbd the trace-based limit looks at [1/s].
pub const LIMIT_MAX: f64 = 400.0;

/// The Kbd stability limit of `base` (its other settings fixed): the linear analysis of the
/// sampled loop at the posture its motion ends and holds in (a run past it ends in a sustained
/// or growing oscillation); `None` if stable over the whole Kbd range.
pub fn kbd_limit(base: &crate::experiment::Experiment) -> Option<KbdLimit> {
    let p = base.settings.loop_config().plant;
    let hold = base.start_q.unwrap_or_else(|| {
        crate::control::Trajectory::of_kind(base.trajectory, [p.l1, p.l2])
            .eval(0.0)
            .q
    });
    let traj = crate::closed_loop::next_trajectory(base.trajectory, hold, [p.l1, p.l2]);
    let posture = traj.eval(traj.duration()).q;
    // The limit of Kbd, so with damping on whatever the base says.
    let mut settings = base.settings;
    settings.gains.damping = true;
    let lin = crate::analysis::LinearLoop::at(&settings, posture);
    crate::analysis::kbd_limit(&lin, crate::limits::KBD.max).map(|kbd| KbdLimit {
        kbd,
        source: LimitSource::LinearAnalysis,
        posture: Some(posture),
    })
}

/// The trace-judged limit: the first unstable value of a Kbd sweep from 0 to [`LIMIT_MAX`] in
/// [`LIMIT_STEP`] steps (run in parallel); `None` if every value is stable. The cross-check of
/// [`kbd_limit`] by simulation.
pub fn kbd_limit_by_sweep(base: &crate::experiment::Experiment) -> Option<KbdLimit> {
    let steps = (LIMIT_MAX / LIMIT_STEP) as usize + 1;
    let points: Vec<super::Point> = (0..steps)
        .map(|i| {
            let mut e = *base;
            e.settings.gains.kbd = i as f64 * LIMIT_STEP;
            e.settings.gains.damping = true;
            super::Point::new(i, vec![("kbd".into(), i as f64 * LIMIT_STEP)], e)
        })
        .collect();
    let outcomes = super::run(&points, |_| {});
    first_unstable(outcomes.iter().map(|o| (o.vary[0].1, o.stability))).map(|kbd| KbdLimit {
        kbd,
        source: LimitSource::TraceSweep,
        posture: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts_from_envelopes() {
        let band = 0.001;
        // Decays like the open-loop base (0.7 per window).
        assert_eq!(
            judge(&[0.01, 0.007, 0.0049], Status::NotSettled, band),
            Stability::Stable
        );
        // Settled below the band.
        assert_eq!(
            judge(&[0.01, 0.002, 0.0009], Status::Settled, band),
            Stability::Stable
        );
        // Decays, then a second mode grows through.
        assert_eq!(
            judge(&[0.01, 0.004, 0.006], Status::NotSettled, band),
            Stability::Growing
        );
        // A limit cycle.
        assert_eq!(
            judge(&[0.01, 0.0099, 0.0098, 0.0099], Status::NotSettled, band),
            Stability::Sustained
        );
        assert_eq!(
            judge(&[0.01, 0.007], Status::Diverged, band),
            Stability::Diverged
        );
        assert_eq!(
            judge(&[0.01, 0.009], Status::NotSettled, band),
            Stability::Undetermined
        );
        // Decaying fast, then hardly at all: approaching a limit cycle.
        assert_eq!(
            judge(
                &[0.012, 0.0085, 0.0072, 0.0065, 0.0064, 0.0064],
                Status::NotSettled,
                band
            ),
            Stability::Sustained
        );
    }

    #[test]
    fn envelope_windows_start_at_the_motion_end() {
        let dt = 0.002;
        let mut e = Envelope::new(2.0, dt);
        for k in 0..=5000 {
            let t = k as f64 * dt;
            e.push(t, if t < 2.0 { 1.0 } else { 0.5 * (-t).exp() });
        }
        // 8 s after the motion: six full 1.25 s windows; the big pre-motion values are out.
        assert_eq!(e.peaks().len(), 6);
        assert!(e.peaks()[0] < 0.07 && e.peaks()[5] < e.peaks()[4]);
    }
}
