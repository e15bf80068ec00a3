//! Run metrics of spec §8, computed incrementally from the true plant state so a live run
//! can show them while it goes on. Pure; the only allocation is the bounded post-motion trace
//! reserved up front.

use serde::{Deserialize, Serialize};

use crate::control::{CIRCLE_CENTRE, CIRCLE_RADIUS};

mod oscillation;

pub use oscillation::{GROWING_RATIO, OSCILLATION_LOBES, SUSTAINED_RATIO, SustainedOscillation};
use oscillation::{Scan, ScanResult};

/// Settling band as a fraction of the run's peak base excursion (spec §8).
pub const SETTLING_FRACTION: f64 = 0.05;
/// Default half-width of the absolute settling band of `settling_time_abs_s` [m] (1 mm). The
/// spec's band is relative to the run's own peak, so a run that halves its peak also halves
/// its band; this one is the same for every run, so shapers and laws can be compared by it.
pub const ABS_BAND_M: f64 = 1e-3;
/// Longest stretch after the end of the motion kept for the frequency and ζ estimates [s].
pub const TRACE_SECONDS: f64 = 120.0;
/// Moves shorter than this do not get an overshoot [rad].
pub const MIN_MOVE_RAD: f64 = 1e-3;

/// Overall state of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Still going; the settling time is "so far".
    Running,
    /// Inside the band at the last sample.
    Settled,
    /// Outside the band at the last sample.
    NotSettled,
    /// The divergence rule stopped the run.
    Diverged,
}

/// How long a running run must stay inside its band after the motion ends before it counts
/// as settled [s] (≈ 1.4 periods of the 2.85 rad/s base mode). The one definition of
/// "settled" while a run goes on: the server reports it, the dashboard shows it.
pub const SETTLED_HOLD_S: f64 = 3.0;

/// One row the metrics need (true state, time relative to the motion start).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MetricsInput {
    /// Time since the motion started [s].
    pub t: f64,
    /// Base displacement [m].
    pub y: f64,
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Desired joint angles [rad].
    pub q_d: [f64; 2],
    /// World-frame tip [m].
    pub tip: [f64; 2],
    /// Applied torque [N m].
    pub tau: [f64; 2],
    /// Whether the torque limit clipped this sample.
    pub clipped: bool,
}

/// The metrics of spec §8/§9; `None` where a metric does not apply or is not available yet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Metrics {
    /// Run status.
    pub status: Status,
    /// Time the run diverged [s], if it did.
    pub diverged_at_s: Option<f64>,
    /// 5 % settling time [s] (so far, while running).
    pub settling_time_s: Option<f64>,
    /// max |y| [m].
    pub peak_base_excursion_m: f64,
    /// Half-width of the settling band, 5 % of the peak [m].
    pub band_m: f64,
    /// Time after which |y| stays within the absolute band `band_abs_m` [s] (so far, while
    /// running; `None` while outside it, or diverged).
    pub settling_time_abs_s: Option<f64>,
    /// Half-width of the absolute settling band [m] (default: 1 mm, the setting
    /// `settling_band_abs_mm`).
    pub band_abs_m: f64,
    /// Residual vibration energy: ∫ y² dt over t ≥ t_m [m² s] (the signal energy of the base
    /// displacement after the motion; `None` before the motion ends).
    pub residual_energy_m2s: Option<f64>,
    /// RMS of y over t ≥ t_m [m].
    pub rms_base_after_motion_m: Option<f64>,
    /// RMS joint tracking error over the whole run [rad].
    pub rms_track_err_rad: [f64; 2],
    /// Max |q_d − q| [rad].
    pub max_track_err_rad: [f64; 2],
    /// Damped base frequency from Schmitt-triggered upward zero crossings [rad/s].
    pub base_damped_freq_rad_s: Option<f64>,
    /// Damping ratio from the log decrement of positive-lobe maxima.
    pub base_zeta_logdec: Option<f64>,
    /// A growing or sustained oscillation at the end of the trace, if there is one.
    pub sustained_oscillation: Option<SustainedOscillation>,
    /// Per joint: how far q went past its final target after t_m, as a fraction of the move
    /// |q_d(t_m) − q_d(0)| (0 when it never did; `None` for moves under [`MIN_MOVE_RAD`]).
    pub overshoot_frac: [Option<f64>; 2],
    /// Max | ‖tip − c‖ − R | over the circle [m] (circle only).
    pub max_tip_dev_from_circle_m: Option<f64>,
    /// RMS of the same quantity [m] (circle only).
    pub rms_tip_dev_from_circle_m: Option<f64>,
    /// max |τ| over both joints [N m].
    #[serde(rename = "max_abs_tau_Nm")]
    pub max_abs_tau_nm: f64,
    /// Fraction of samples the torque limit clipped.
    pub clipped_fraction: f64,
    /// How long the base has been inside the band since the settling time [s] (live runs).
    pub in_band_for_s: Option<f64>,
    /// Number of samples in the run.
    pub samples: u64,
}

/// Incremental metrics of one run.
#[derive(Debug, Clone)]
pub struct MetricsTracker {
    t_motion: f64,
    circle: Option<f64>,
    dt: f64,
    samples: u64,
    peak: f64,
    last_exceed_next_t: Option<f64>,
    outside_now: bool,
    band_abs: f64,
    last_exceed_abs_next_t: Option<f64>,
    outside_abs_now: bool,
    sum_y2_after: f64,
    n_after: u64,
    sum_e2: [f64; 2],
    max_e: [f64; 2],
    q_d0: [f64; 2],
    q_d_end: [f64; 2],
    past_target: [f64; 2],
    tip_max: f64,
    tip_sum2: f64,
    tip_n: u64,
    max_tau: f64,
    clipped: u64,
    diverged_at: Option<f64>,
    last_t: f64,
    trace_t0: Option<f64>,
    trace: Vec<f64>,
    trace_cap: usize,
    scan: Scan,
    scan_dirty: bool,
}

impl MetricsTracker {
    /// A tracker for a motion that ends at `t_motion` [s] (the spec's t_m). `circle_from`
    /// [s] enables the tip-deviation metrics over circle_from ≤ t ≤ t_m (0 for a circle run
    /// from rest; later when a transfer precedes it); `dt` [s] is the sample period.
    pub fn new(t_motion: f64, circle_from: Option<f64>, dt: f64) -> Self {
        let trace_cap = (TRACE_SECONDS / dt).ceil() as usize;
        Self {
            trace: Vec::with_capacity(trace_cap),
            ..Self::empty(t_motion, circle_from, dt, trace_cap)
        }
    }

    /// The same tracker with an absolute settling band of half-width `band_m` [m] (default
    /// [`ABS_BAND_M`]); [`reset`](Self::reset) keeps it.
    pub fn with_abs_band(mut self, band_m: f64) -> Self {
        self.band_abs = band_m;
        self
    }

    /// Sets the absolute band [m] in place (no allocation); the live loop calls it just before
    /// [`reset`](Self::reset), so each run is measured with one band.
    pub fn set_abs_band(&mut self, band_m: f64) {
        self.band_abs = band_m;
    }

    /// Starts over for a new run, keeping the trace buffer (no allocation): the live loop
    /// resets its trackers in place on every motion, reset and fault.
    pub fn reset(&mut self, t_motion: f64, circle_from: Option<f64>) {
        let mut trace = std::mem::take(&mut self.trace);
        trace.clear();
        *self = Self {
            trace,
            band_abs: self.band_abs,
            ..Self::empty(t_motion, circle_from, self.dt, self.trace_cap)
        };
    }

    fn empty(t_motion: f64, circle_from: Option<f64>, dt: f64, trace_cap: usize) -> Self {
        Self {
            t_motion,
            circle: circle_from,
            dt,
            samples: 0,
            peak: 0.0,
            last_exceed_next_t: None,
            outside_now: false,
            band_abs: ABS_BAND_M,
            last_exceed_abs_next_t: None,
            outside_abs_now: false,
            sum_y2_after: 0.0,
            n_after: 0,
            sum_e2: [0.0; 2],
            max_e: [0.0; 2],
            q_d0: [0.0; 2],
            q_d_end: [0.0; 2],
            past_target: [0.0; 2],
            tip_max: 0.0,
            tip_sum2: 0.0,
            tip_n: 0,
            max_tau: 0.0,
            clipped: 0,
            diverged_at: None,
            last_t: 0.0,
            trace_t0: None,
            trace: Vec::new(),
            trace_cap,
            scan: Scan::default(),
            scan_dirty: false,
        }
    }

    /// Adds one sample.
    pub fn push(&mut self, s: &MetricsInput) {
        if self.samples == 0 {
            self.q_d0 = s.q_d;
        }
        self.samples += 1;
        self.last_t = s.t;
        let ay = s.y.abs();
        let peak_grew = ay > self.peak;
        self.peak = self.peak.max(ay);
        // When the peak grows the new peak sample itself is outside the band, so tracking the
        // last outside sample against the running peak gives the batch definition exactly.
        self.outside_now = ay > SETTLING_FRACTION * self.peak;
        if self.outside_now {
            self.last_exceed_next_t = Some(s.t + self.dt);
        }
        self.outside_abs_now = ay > self.band_abs;
        if self.outside_abs_now {
            self.last_exceed_abs_next_t = Some(s.t + self.dt);
        }
        if s.t >= self.t_motion - 1e-9 {
            self.sum_y2_after += s.y * s.y;
            self.n_after += 1;
            if self.trace_t0.is_none() {
                self.trace_t0 = Some(s.t);
            }
            if self.trace.len() < self.trace_cap {
                self.trace.push(s.y);
            }
            self.update_scan(peak_grew);
            // After t_m q_d holds the move's final target.
            self.q_d_end = s.q_d;
            for j in 0..2 {
                let dir = (s.q_d[j] - self.q_d0[j]).signum();
                self.past_target[j] = self.past_target[j].max((s.q[j] - s.q_d[j]) * dir);
            }
        }
        for j in 0..2 {
            let e = s.q_d[j] - s.q[j];
            self.sum_e2[j] += e * e;
            self.max_e[j] = self.max_e[j].max(e.abs());
        }
        if let Some(from) = self.circle
            && s.t >= from - 1e-9
            && s.t <= self.t_motion + 1e-9
        {
            let dx = s.tip[0] - CIRCLE_CENTRE[0];
            let dy = s.tip[1] - CIRCLE_CENTRE[1];
            let dev = ((dx * dx + dy * dy).sqrt() - CIRCLE_RADIUS).abs();
            self.tip_max = self.tip_max.max(dev);
            self.tip_sum2 += dev * dev;
            self.tip_n += 1;
        }
        self.max_tau = self.max_tau.max(s.tau[0].abs()).max(s.tau[1].abs());
        if s.clipped {
            self.clipped += 1;
        }
    }

    /// Marks the run diverged at `t` [s] (relative to the motion start).
    pub fn diverged(&mut self, t: f64) {
        self.diverged_at.get_or_insert(t);
    }

    /// Settling time so far [s]; `None` while the latest sample is outside the band.
    pub fn settling_time(&self) -> Option<f64> {
        if self.samples == 0 || self.outside_now {
            None
        } else {
            Some(self.last_exceed_next_t.unwrap_or(0.0))
        }
    }

    /// Absolute-band settling time so far [s]; `None` while the latest sample is outside the
    /// absolute band.
    pub fn settling_time_abs(&self) -> Option<f64> {
        if self.samples == 0 || self.outside_abs_now {
            None
        } else {
            Some(self.last_exceed_abs_next_t.unwrap_or(0.0))
        }
    }

    /// The metrics of a run that goes on: `settled` once the motion has ended and the base
    /// has stayed inside the band for `hold` [s] (a damped period or two), else `running`.
    pub fn report_running(&self, hold: f64) -> Metrics {
        let mut m = self.report(false);
        if m.status == Status::Running
            && self.last_t >= self.t_motion
            && m.in_band_for_s.is_some_and(|d| d >= hold)
        {
            m.status = Status::Settled;
        }
        m
    }

    /// The metrics now. `finished` says whether the run is over (final status) or running.
    pub fn report(&self, finished: bool) -> Metrics {
        let settling = self.settling_time();
        let band = SETTLING_FRACTION * self.peak;
        let (freq, zeta, sustained) = self.oscillation(band);
        let n = self.samples.max(1) as f64;
        let status = match (self.diverged_at, finished, settling) {
            (Some(_), ..) => Status::Diverged,
            (None, false, _) => Status::Running,
            (None, true, Some(_)) => Status::Settled,
            (None, true, None) => Status::NotSettled,
        };
        Metrics {
            status,
            diverged_at_s: self.diverged_at,
            settling_time_s: if self.diverged_at.is_some() {
                None
            } else {
                settling
            },
            peak_base_excursion_m: self.peak,
            band_m: band,
            settling_time_abs_s: self
                .settling_time_abs()
                .filter(|_| self.diverged_at.is_none()),
            band_abs_m: self.band_abs,
            residual_energy_m2s: (self.n_after > 0).then_some(self.sum_y2_after * self.dt),
            rms_base_after_motion_m: (self.n_after > 0)
                .then(|| (self.sum_y2_after / self.n_after as f64).sqrt()),
            rms_track_err_rad: [(self.sum_e2[0] / n).sqrt(), (self.sum_e2[1] / n).sqrt()],
            max_track_err_rad: self.max_e,
            base_damped_freq_rad_s: freq,
            base_zeta_logdec: zeta,
            sustained_oscillation: sustained,
            overshoot_frac: self.overshoot(),
            max_tip_dev_from_circle_m: (self.circle.is_some() && self.tip_n > 0)
                .then_some(self.tip_max),
            rms_tip_dev_from_circle_m: (self.circle.is_some() && self.tip_n > 0)
                .then(|| (self.tip_sum2 / self.tip_n as f64).sqrt()),
            max_abs_tau_nm: self.max_tau,
            clipped_fraction: self.clipped as f64 / n,
            in_band_for_s: settling.map(|ts| (self.last_t + self.dt - ts).max(0.0)),
            samples: self.samples,
        }
    }

    /// Overshoot past the final target per joint (see [`Metrics::overshoot_frac`]).
    fn overshoot(&self) -> [Option<f64>; 2] {
        let mut out = [None; 2];
        if self.n_after == 0 {
            return out;
        }
        for (j, o) in out.iter_mut().enumerate() {
            let step = (self.q_d_end[j] - self.q_d0[j]).abs();
            if step >= MIN_MOVE_RAD {
                *o = Some(self.past_target[j] / step);
            }
        }
        out
    }

    /// Damped frequency, ζ and a sustained oscillation: the incremental scan when it is
    /// current, else a fresh scan of the trace (only while the peak has just grown).
    fn oscillation(&self, band: f64) -> ScanResult {
        let now = self
            .trace_t0
            .map(|t0| t0 + self.trace.len().saturating_sub(1) as f64 * self.dt);
        if !self.scan_dirty && self.scan.band == band {
            return self.scan.result(now);
        }
        let mut scan = Scan::new(band);
        if let Some(t0) = self.trace_t0 {
            scan.advance(&self.trace, t0, self.dt);
        }
        scan.result(now)
    }

    /// Keeps the scan current after `push`: one sample when the band is unchanged, a rescan
    /// of the trace at the first sample after the peak stopped growing.
    fn update_scan(&mut self, peak_grew: bool) {
        let Some(t0) = self.trace_t0 else {
            return;
        };
        let band = SETTLING_FRACTION * self.peak;
        if peak_grew {
            self.scan_dirty = true;
            return;
        }
        if self.scan_dirty || self.scan.band != band {
            self.scan = Scan::new(band);
            self.scan_dirty = false;
        }
        self.scan.advance(&self.trace, t0, self.dt);
    }
}

/// Percentage improvement `100·(baseline − value)/baseline`; `None` if either is missing or
/// the baseline is zero.
pub fn improvement_pct(value: Option<f64>, baseline: Option<f64>) -> Option<f64> {
    match (value, baseline) {
        (Some(v), Some(b)) if b != 0.0 => Some(100.0 * (b - v) / b),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    pub(super) fn ringdown(omega: f64, zeta: f64, tracker: &mut MetricsTracker, seconds: f64) {
        let dt = 0.002;
        let wd = omega * (1.0 - zeta * zeta).sqrt();
        for k in 0..(seconds / dt) as usize {
            let t = k as f64 * dt;
            // Motion phase (t < 1): ramp up; afterwards a damped sine.
            let y = if t < 1.0 {
                0.01 * t
            } else {
                0.01 * (-zeta * omega * (t - 1.0)).exp() * (wd * (t - 1.0)).cos()
            };
            tracker.push(&MetricsInput {
                t,
                y,
                ..Default::default()
            });
        }
    }

    #[test]
    fn incremental_settling_equals_batch_definition() {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        let mut ys = Vec::new();
        for k in 0..5000 {
            let t = k as f64 * 0.002;
            let y =
                (t * 3.0).sin() * (-(t - 2.0).powi(2)).exp() + if k == 4000 { 0.3 } else { 0.0 };
            ys.push(y);
            m.push(&MetricsInput {
                t,
                y,
                ..Default::default()
            });
        }
        let peak = ys.iter().fold(0.0f64, |a, y| a.max(y.abs()));
        let last = ys.iter().rposition(|y| y.abs() > 0.05 * peak).unwrap();
        assert_eq!(m.settling_time(), Some((last + 1) as f64 * 0.002));
    }

    #[test]
    fn absolute_band_settling_and_residual_energy() {
        // A ring-down from 10 mm: the 5 % band is 0.5 mm, the absolute band 1 mm or 3 mm.
        let (omega, zeta) = (2.85, 0.05);
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        ringdown(omega, zeta, &mut m, 40.0);
        let r = m.report(true);
        assert_eq!(r.band_abs_m, ABS_BAND_M);
        let t_abs = r.settling_time_abs_s.unwrap();
        let t_rel = r.settling_time_s.unwrap();
        // The envelope 10 mm e^{−ζω(t−1)} reaches 1 mm at 1 + ln 10/(ζω) ≈ 17.2 s; the last
        // lobe above the band ends within one half period before that.
        let envelope = 1.0 + 10f64.ln() / (zeta * omega);
        assert!(t_abs <= envelope && t_abs > envelope - 1.2, "{t_abs}");
        assert!(t_abs < t_rel, "{t_abs} {t_rel}");
        let mut wide = MetricsTracker::new(1.0, None, 0.002).with_abs_band(3e-3);
        ringdown(omega, zeta, &mut wide, 40.0);
        assert!(wide.report(true).settling_time_abs_s.unwrap() < t_abs);
        wide.reset(1.0, None);
        assert_eq!(wide.report(true).band_abs_m, 3e-3, "reset keeps the band");
        // ∫ y² dt of A e^{−ζωt} cos(ω_d t) is ≈ A²/(4ζω) for light damping.
        let e = r.residual_energy_m2s.unwrap();
        let expect = 0.01f64.powi(2) / (4.0 * zeta * omega);
        assert!((e / expect - 1.0).abs() < 0.05, "{e} vs {expect}");
        // Nothing after the motion yet: no energy; diverged: no absolute settling either.
        let mut early = MetricsTracker::new(5.0, None, 0.002);
        ringdown(omega, zeta, &mut early, 1.0);
        assert_eq!(early.report(true).residual_energy_m2s, None);
        early.diverged(1.0);
        assert_eq!(early.report(true).settling_time_abs_s, None);
    }

    #[test]
    fn not_settled_and_diverged_statuses() {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        for k in 0..100 {
            m.push(&MetricsInput {
                t: k as f64 * 0.002,
                y: 0.01,
                ..Default::default()
            });
        }
        assert_eq!(m.report(false).status, Status::Running);
        let r = m.report(true);
        assert_eq!(r.status, Status::NotSettled);
        assert_eq!(r.settling_time_s, None);
        m.diverged(4.0);
        let r = m.report(true);
        assert_eq!(r.status, Status::Diverged);
        assert_eq!(r.diverged_at_s, Some(4.0));
        assert_eq!(r.settling_time_s, None);
    }

    #[test]
    fn running_report_settles_after_the_hold() {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        ringdown(2.85, 0.05, &mut m, 24.0);
        let ts = m.settling_time().unwrap();
        let r = m.report_running(1.0);
        assert_eq!(
            r.status,
            Status::Settled,
            "in band for {:?}",
            r.in_band_for_s
        );
        assert!((r.in_band_for_s.unwrap() - (24.0 - ts)).abs() < 0.01);
        assert_eq!(m.report_running(100.0).status, Status::Running);
    }

    #[test]
    fn reset_in_place_equals_a_new_tracker() {
        let mut fresh = MetricsTracker::new(1.0, None, 0.002);
        ringdown(2.85, 0.05, &mut fresh, 10.0);
        let mut reused = MetricsTracker::new(3.0, Some(0.5), 0.002);
        ringdown(1.0, 0.2, &mut reused, 5.0);
        let cap = reused.trace.capacity();
        reused.reset(1.0, None);
        assert_eq!(reused.trace.capacity(), cap, "the buffer is kept");
        ringdown(2.85, 0.05, &mut reused, 10.0);
        assert_eq!(reused.report(true), fresh.report(true));
    }

    #[test]
    fn overshoot_is_measured_past_the_final_target() {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        for k in 0..3000 {
            let t = k as f64 * 0.002;
            let qd = t.min(1.0);
            // joint 1 swings to 2.4 for a 1 rad move; joint 2 stays short of its target
            let q1 = if t < 1.0 {
                qd
            } else {
                1.0 + 1.4 * (3.0 * (t - 1.0)).sin().max(0.0)
            };
            m.push(&MetricsInput {
                t,
                q: [q1, 0.9 * qd],
                q_d: [qd, qd],
                ..Default::default()
            });
        }
        let o = m.report(true).overshoot_frac;
        assert_abs_diff_eq!(o[0].unwrap(), 1.4, epsilon = 1e-3);
        assert_eq!(o[1], Some(0.0));
        // No move, no overshoot.
        let mut m = MetricsTracker::new(0.0, None, 0.002);
        ringdown(2.85, 0.05, &mut m, 2.0);
        assert_eq!(m.report(true).overshoot_frac, [None, None]);
    }

    #[test]
    fn improvement() {
        assert_eq!(improvement_pct(Some(5.0), Some(10.0)), Some(50.0));
        assert_eq!(improvement_pct(None, Some(10.0)), None);
        assert_eq!(improvement_pct(Some(1.0), Some(0.0)), None);
    }
}
