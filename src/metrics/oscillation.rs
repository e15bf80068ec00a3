//! The oscillation scan of the post-motion base trace (spec §8): the damped frequency from
//! upward zero crossings, ζ by the logarithmic decrement of the lobes, and the
//! sustained-oscillation verdict. Pure and allocation-free; `MetricsTracker` drives it.

use serde::{Deserialize, Serialize};

/// Lobes (one per period) the sustained-oscillation verdict looks back over.
pub const OSCILLATION_LOBES: usize = 6;
/// The newest of [`OSCILLATION_LOBES`] lobes at least this fraction of the oldest: the
/// oscillation is not dying out (0.9 over five periods is ζ ≲ 0.0034; the undamped base mode
/// loses 80 % over five periods at its ζ ≈ 0.05).
pub const SUSTAINED_RATIO: f64 = 0.9;
/// Newest over oldest lobe above this: growing.
pub const GROWING_RATIO: f64 = 1.05;

/// A run that ends in an oscillation that does not die out: its newest
/// [`OSCILLATION_LOBES`] positive lobes above the band keep (or grow) their height and the
/// newest is recent. Not a settling failure by a slow decay: an instability.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SustainedOscillation {
    /// The lobes grow (newest/oldest > [`GROWING_RATIO`]); else they hold their height.
    pub growing: bool,
    /// Frequency from the lobe spacing [rad/s].
    pub freq_rad_s: f64,
    /// Height of the newest lobe [m].
    pub amplitude_m: f64,
    /// Newest lobe over the oldest of the window.
    pub amplitude_ratio: f64,
}

/// What a scan finds: damped frequency [rad/s], ζ, a sustained oscillation.
pub(super) type ScanResult = (Option<f64>, Option<f64>, Option<SustainedOscillation>);

/// The state of a Schmitt-triggered scan of the post-motion trace (spec §8): upward zero
/// crossings for the damped frequency, positive-lobe maxima above the band for ζ. Resumable, so
/// the live loop scans each sample once instead of the whole trace four times a second.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Scan {
    /// Half-width of the band the scan uses [m].
    pub(super) band: f64,
    /// Next trace index to scan.
    next: usize,
    /// Has been below −band since the last counted crossing.
    armed: bool,
    /// Latest interpolated upward zero crossing while armed [s].
    zero_up: Option<f64>,
    /// An upward zero crossing has happened: lobes count from here on (spec §8: a lobe under
    /// way at t_m has its maximum cut off).
    counting_lobes: bool,
    /// Maximum of the lobe above the band under way, and its time [s].
    lobe_max: Option<(f64, f64)>,
    /// The newest lobes (height [m], time [s]), a ring of [`OSCILLATION_LOBES`].
    recent: [(f64, f64); OSCILLATION_LOBES],
    crossings: usize,
    first_cross: f64,
    last_cross: f64,
    lobes: usize,
    first_lobe: f64,
    last_lobe: f64,
    /// The previous sample (t, y).
    prev: Option<(f64, f64)>,
}

impl Scan {
    pub(super) fn new(band: f64) -> Self {
        Self {
            band,
            ..Default::default()
        }
    }

    fn add_lobe(&mut self, (a, t): (f64, f64)) {
        if self.lobes == 0 {
            self.first_lobe = a;
        }
        self.last_lobe = a;
        self.recent[self.lobes % OSCILLATION_LOBES] = (a, t);
        self.lobes += 1;
    }

    /// The newest lobes, if there are [`OSCILLATION_LOBES`] of them and the newest came
    /// within two lobe spacings of `now` [s], judged for a sustained oscillation.
    fn sustained(&self, now: f64) -> Option<SustainedOscillation> {
        const N: usize = OSCILLATION_LOBES;
        if self.lobes < N {
            return None;
        }
        let (oldest, t_old) = self.recent[self.lobes % N];
        let (newest, t_new) = self.recent[(self.lobes - 1) % N];
        let spacing = (t_new - t_old) / (N - 1) as f64;
        let ratio = newest / oldest;
        (spacing > 0.0 && now - t_new <= 2.0 * spacing && ratio >= SUSTAINED_RATIO).then_some(
            SustainedOscillation {
                growing: ratio > GROWING_RATIO,
                freq_rad_s: 2.0 * std::f64::consts::PI / spacing,
                amplitude_m: newest,
                amplitude_ratio: ratio,
            },
        )
    }

    /// Scans `trace[self.next..]`; sample i is at t0 + i·dt.
    pub(super) fn advance(&mut self, trace: &[f64], t0: f64, dt: f64) {
        let band = self.band;
        if band <= 0.0 {
            self.next = trace.len();
            return;
        }
        for (i, &y) in trace.iter().enumerate().skip(self.next) {
            let t = t0 + i as f64 * dt;
            if y < -band {
                self.armed = true;
                if let Some(a) = self.lobe_max.take() {
                    self.add_lobe(a);
                }
            }
            if let Some((tp, yp)) = self.prev
                && self.armed
                && yp < 0.0
                && y >= 0.0
            {
                self.zero_up = Some(tp + (t - tp) * (-yp) / (y - yp));
                self.counting_lobes = true;
            }
            if y > band {
                if self.counting_lobes {
                    self.lobe_max = match self.lobe_max {
                        Some((m, tm)) if m >= y => Some((m, tm)),
                        _ => Some((y, t)),
                    };
                }
                if self.armed
                    && let Some(tc) = self.zero_up.take()
                {
                    if self.crossings == 0 {
                        self.first_cross = tc;
                    }
                    self.last_cross = tc;
                    self.crossings += 1;
                    self.armed = false;
                }
            }
            self.prev = Some((t, y));
        }
        self.next = trace.len();
    }

    /// (damped frequency [rad/s], ζ, sustained oscillation) from what has been scanned; `now`
    /// is the time of the newest trace sample [s].
    pub(super) fn result(&self, now: Option<f64>) -> ScanResult {
        let mut s = *self;
        // A last lobe that has already come back inside the band counts too.
        if let (Some(a), Some((_, y))) = (s.lobe_max, s.prev)
            && y < s.band
        {
            s.add_lobe(a);
        }
        let freq = (s.crossings >= 2).then(|| {
            2.0 * std::f64::consts::PI * (s.crossings - 1) as f64 / (s.last_cross - s.first_cross)
        });
        let zeta = (s.lobes >= 2).then(|| {
            let delta = crate::fmath::ln(s.first_lobe / s.last_lobe) / (s.lobes - 1) as f64;
            delta / (4.0 * std::f64::consts::PI * std::f64::consts::PI + delta * delta).sqrt()
        });
        let sustained = now.and_then(|now| s.sustained(now));
        (freq, zeta, sustained)
    }
}

#[cfg(test)]
mod tests {
    use approx::assert_abs_diff_eq;

    use super::Scan;
    use crate::metrics::tests::ringdown;
    use crate::metrics::{MetricsInput, MetricsTracker, SETTLING_FRACTION, Status};

    #[test]
    fn recovers_frequency_and_zeta_of_a_damped_sine() {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        ringdown(2.85, 0.05, &mut m, 30.0);
        let r = m.report(true);
        let wd = 2.85 * (1.0f64 - 0.0025).sqrt();
        assert_abs_diff_eq!(r.base_damped_freq_rad_s.unwrap(), wd, epsilon = 1e-3 * wd);
        assert_abs_diff_eq!(r.base_zeta_logdec.unwrap(), 0.05, epsilon = 2e-3);
        assert_abs_diff_eq!(r.peak_base_excursion_m, 0.01, epsilon = 1e-6);
        assert_eq!(r.status, Status::Settled);
        // Envelope 0.01 e^{−ζω t'} reaches 5 % at t' = ln 20 / (ζω) ≈ 21.0 s; the last
        // excursion above the band is a little earlier.
        let ts = r.settling_time_s.unwrap();
        assert!(ts > 18.0 && ts < 22.1, "settling {ts}");
    }

    /// A damped ringdown that starts mid-lobe at t_m (as the end of a motion does), and its
    /// mirror image.
    fn mid_lobe(sign: f64) -> MetricsTracker {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        let (omega, zeta): (f64, f64) = (2.85, 0.05);
        let wd = omega * (1.0f64 - zeta * zeta).sqrt();
        for k in 0..15_000 {
            let t = k as f64 * 0.002;
            let tt = (t - 1.0).max(0.0);
            // At t_m the base is at +60 % of a lobe on its way down: that lobe's maximum is
            // cut off.
            let y =
                0.01 * (-zeta * omega * tt).exp() * (wd * tt + 0.3 * std::f64::consts::PI).cos();
            m.push(&MetricsInput {
                t,
                y: sign * y,
                ..Default::default()
            });
        }
        m
    }

    #[test]
    fn a_trace_and_its_mirror_give_the_same_zeta() {
        let up = mid_lobe(1.0).report(true);
        let down = mid_lobe(-1.0).report(true);
        let (a, b) = (up.base_zeta_logdec.unwrap(), down.base_zeta_logdec.unwrap());
        assert_abs_diff_eq!(a, 0.05, epsilon = 2e-3);
        assert!((a - b).abs() < 0.02 * a, "ζ {a} vs mirrored {b}");
    }

    #[test]
    fn incremental_scan_equals_a_fresh_scan() {
        // A growing, then decaying oscillation with ripple: the peak grows after t_m too.
        let mut m = MetricsTracker::new(0.5, None, 0.002);
        for k in 0..20_000 {
            let t = k as f64 * 0.002;
            let env = if t < 10.0 {
                0.002 * t
            } else {
                0.02 * (-(t - 10.0) / 8.0).exp()
            };
            let y = env * (4.0 * t).sin() + 1e-5 * (300.0 * t).sin();
            m.push(&MetricsInput {
                t,
                y,
                ..Default::default()
            });
            if k % 997 == 0 {
                let band = SETTLING_FRACTION * m.peak;
                let mut fresh = Scan::new(band);
                fresh.advance(&m.trace, m.trace_t0.unwrap_or(0.0), m.dt);
                let now = m.trace_t0.map(|t0| t0 + (m.trace.len() - 1) as f64 * m.dt);
                assert_eq!(m.oscillation(band), fresh.result(now), "at sample {k}");
            }
        }
        assert!(m.report(true).base_damped_freq_rad_s.is_some());
    }

    /// A ringdown at 2.85 rad/s until t = 6 s, then a 14.5 rad/s oscillation whose envelope
    /// changes by `growth` [1/s] (0: sustained).
    fn late_mode(growth: f64) -> MetricsTracker {
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        for k in 0..10_000 {
            let t = k as f64 * 0.002;
            let y = if t < 1.0 {
                0.015 * t
            } else if t < 6.0 {
                0.015 * (-0.14 * (t - 1.0)).exp() * (2.85 * (t - 1.0)).cos()
            } else {
                0.025 * (growth * (t - 6.0)).exp() * (14.5 * (t - 6.0)).sin()
            };
            m.push(&MetricsInput {
                t,
                y,
                ..Default::default()
            });
        }
        m
    }

    #[test]
    fn sustained_and_growing_oscillations_are_named() {
        let r = late_mode(0.0).report(true);
        let o = r.sustained_oscillation.expect("sustained");
        assert!(!o.growing, "{o:?}");
        assert_abs_diff_eq!(o.freq_rad_s, 14.5, epsilon = 0.2);
        assert_abs_diff_eq!(o.amplitude_m, 0.025, epsilon = 5e-4);
        let o = late_mode(0.1)
            .report(true)
            .sustained_oscillation
            .expect("growing");
        assert!(o.growing, "{o:?}");
        // Dying out (ζ ≈ 0.05 at 14.5 rad/s) is not sustained, nor is the base mode's ringdown.
        assert_eq!(late_mode(-0.7).report(true).sustained_oscillation, None);
        let mut m = MetricsTracker::new(1.0, None, 0.002);
        ringdown(2.85, 0.05, &mut m, 30.0);
        assert_eq!(m.report(true).sustained_oscillation, None);
    }

    #[test]
    fn an_oscillation_that_stopped_is_not_sustained() {
        let mut m = late_mode(0.0);
        for k in 0..2000 {
            m.push(&MetricsInput {
                t: 20.0 + k as f64 * 0.002,
                y: 0.0,
                ..Default::default()
            });
        }
        assert_eq!(m.report(true).sustained_oscillation, None);
    }
}
