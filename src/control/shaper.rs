//! Input shapers on the reference (Singer & Seering): ZV, ZVD and EI impulse sequences designed
//! for one mode's damped frequency ω_d and damping ratio ζ, and the shaped reference (the
//! reference convolved with the impulses). Pure: the mode is given by the caller (the layer
//! above computes it from the analysis); this file never imports it.
//!
//! With K = exp(−ζπ/√(1−ζ²)) and the damped period T_d = 2π/ω_d, impulses at 0, T_d/2, T_d:
//! - ZV:  A = (1, K)/(1 + K)            — zero residual vibration at the design mode;
//! - ZVD: A = (1, 2K, K²)/(1 + K)²      — and zero derivative with respect to frequency;
//! - EI:  A ∝ ((1+V)/4, (1−V)/2 K, (1+V)/4 K²), V = 5 % — the extra-insensitive shaper, which
//!   allows V residual at the design frequency for a wider insensitive band (exact at ζ = 0;
//!   for ζ > 0 the K weighting is the same damping correction ZVD uses, an approximation of
//!   Singer & Seering's numerically designed damped EI).
//!
//! Amplitudes sum to 1, so a shaped reference reaches the same end point, T_d later.

use serde::{Deserialize, Serialize};

use super::trajectory::Reference;

/// Residual vibration the EI shaper allows at its design frequency [-].
pub const EI_TOLERANCE: f64 = 0.05;

/// Which shaper (the names the CLI and the API use).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShaperKind {
    /// No shaping (default).
    #[default]
    Off,
    /// Zero vibration: two impulses, T_d/2 long.
    Zv,
    /// Zero vibration and derivative: three impulses, T_d long.
    Zvd,
    /// Extra insensitive (V = 5 %): three impulses, T_d long.
    Ei,
}

/// Most impulses of a shaper.
pub const MAX_IMPULSES: usize = 3;

/// A designed impulse sequence: amplitudes `amp[i]` [-] at times `time[i]` [s], `len` of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaper {
    len: usize,
    amp: [f64; MAX_IMPULSES],
    time: [f64; MAX_IMPULSES],
}

impl Default for Shaper {
    fn default() -> Self {
        Self::none()
    }
}

impl Shaper {
    /// No shaping: one unit impulse at 0.
    pub const fn none() -> Self {
        Self {
            len: 1,
            amp: [1.0, 0.0, 0.0],
            time: [0.0; MAX_IMPULSES],
        }
    }

    /// The `kind` shaper for a mode of damped frequency `wd` [rad/s] (> 0) and damping ratio
    /// `zeta` (clamped to 0 ≤ ζ ≤ 0.99). `Off`, or a `wd` that is not a positive finite number,
    /// gives [`Shaper::none`].
    pub fn design(kind: ShaperKind, wd: f64, zeta: f64) -> Self {
        if kind == ShaperKind::Off || !(wd.is_finite() && wd > 0.0) {
            return Self::none();
        }
        let z = if zeta.is_finite() {
            zeta.clamp(0.0, 0.99)
        } else {
            0.0
        };
        let k = crate::fmath::exp(-z * std::f64::consts::PI / (1.0 - z * z).sqrt());
        let half = std::f64::consts::PI / wd;
        let (len, raw) = match kind {
            ShaperKind::Off => unreachable!("handled above"),
            ShaperKind::Zv => (2, [1.0, k, 0.0]),
            ShaperKind::Zvd => (3, [1.0, 2.0 * k, k * k]),
            ShaperKind::Ei => {
                let v = EI_TOLERANCE;
                (
                    3,
                    [
                        (1.0 + v) / 4.0,
                        (1.0 - v) / 2.0 * k,
                        (1.0 + v) / 4.0 * k * k,
                    ],
                )
            }
        };
        let sum: f64 = raw.iter().sum();
        Self {
            len,
            amp: raw.map(|a| a / sum),
            time: [0.0, half, 2.0 * half],
        }
    }

    /// The impulses (time [s], amplitude [-]), in time order.
    pub fn impulses(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        (0..self.len).map(|i| (self.time[i], self.amp[i]))
    }

    /// How much the shaper lengthens a motion: the time of its last impulse [s].
    pub fn duration(&self) -> f64 {
        self.time[self.len - 1]
    }

    /// True for [`Shaper::none`] (no shaping).
    pub fn is_none(&self) -> bool {
        self.len == 1
    }

    /// The shaped reference at `t` [s]: Σ Aᵢ r(t − tᵢ) for the unshaped reference `r`
    /// (positions, rates and accelerations alike: shaping is a linear filter).
    pub fn shape(&self, t: f64, r: impl Fn(f64) -> Reference) -> Reference {
        if self.is_none() {
            return r(t);
        }
        let mut out = Reference::default();
        for (ti, a) in self.impulses() {
            let ri = r(t - ti);
            for j in 0..2 {
                out.q[j] += a * ri.q[j];
                out.qd[j] += a * ri.qd[j];
                out.qdd[j] += a * ri.qdd[j];
            }
        }
        out
    }

    /// Residual vibration ratio of the shaper for a mode of damped frequency `wd` [rad/s] and
    /// damping `zeta`: the amplitude left after the last impulse relative to one unit impulse
    /// (Singer & Seering's V; 0 = none left, 1 = as unshaped).
    pub fn residual(&self, wd: f64, zeta: f64) -> f64 {
        let wn = wd / (1.0 - zeta * zeta).sqrt();
        let tn = self.duration();
        let (mut c, mut s) = (0.0, 0.0);
        for (ti, a) in self.impulses() {
            let e = a * crate::fmath::exp(zeta * wn * (ti - tn));
            let (sin, cos) = crate::fmath::sin_cos(wd * ti);
            c += e * cos;
            s += e * sin;
        }
        (c * c + s * s).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    const WD: f64 = 2.85;

    #[test]
    fn amplitudes_sum_to_one_and_times_follow_the_period() {
        for kind in [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei] {
            for zeta in [0.0, 0.05, 0.3] {
                let s = Shaper::design(kind, WD, zeta);
                let sum: f64 = s.impulses().map(|(_, a)| a).sum();
                assert_abs_diff_eq!(sum, 1.0, epsilon = 1e-12);
                assert!(s.impulses().all(|(_, a)| a > 0.0));
                let period = 2.0 * std::f64::consts::PI / WD;
                let expect = if kind == ShaperKind::Zv {
                    period / 2.0
                } else {
                    period
                };
                assert_abs_diff_eq!(s.duration(), expect, epsilon = 1e-12);
            }
        }
        assert!(Shaper::design(ShaperKind::Off, WD, 0.1).is_none());
        assert!(Shaper::design(ShaperKind::Zv, 0.0, 0.1).is_none());
        assert!(Shaper::design(ShaperKind::Zv, f64::NAN, 0.1).is_none());
        assert_eq!(Shaper::none().duration(), 0.0);
    }

    #[test]
    fn zv_and_zvd_leave_no_vibration_at_the_design_mode() {
        for zeta in [0.0, 0.02, 0.2] {
            for kind in [ShaperKind::Zv, ShaperKind::Zvd] {
                let s = Shaper::design(kind, WD, zeta);
                assert_abs_diff_eq!(s.residual(WD, zeta), 0.0, epsilon = 1e-12);
            }
            assert_abs_diff_eq!(Shaper::none().residual(WD, zeta), 1.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn zvd_and_ei_are_less_sensitive_to_a_wrong_frequency_than_zv() {
        let zeta = 0.05;
        let off = WD * 1.2;
        let v = |k| Shaper::design(k, WD, zeta).residual(off, zeta);
        assert!(
            v(ShaperKind::Zvd) < v(ShaperKind::Zv),
            "{}",
            v(ShaperKind::Zvd)
        );
        assert!(
            v(ShaperKind::Ei) < v(ShaperKind::Zv),
            "{}",
            v(ShaperKind::Ei)
        );
        // The undamped EI leaves exactly its tolerance at the design frequency.
        let ei = Shaper::design(ShaperKind::Ei, WD, 0.0);
        assert_abs_diff_eq!(ei.residual(WD, 0.0), EI_TOLERANCE, epsilon = 1e-12);
    }

    #[test]
    fn shaping_is_the_weighted_sum_of_delayed_references() {
        let s = Shaper::design(ShaperKind::Zvd, WD, 0.05);
        let r = |t: f64| Reference {
            q: [t.clamp(0.0, 1.0), 2.0 * t.clamp(0.0, 1.0)],
            qd: [1.0, 2.0],
            qdd: [0.0, 0.0],
        };
        let end = s.shape(1.0 + s.duration(), r);
        assert_abs_diff_eq!(end.q[0], 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(end.q[1], 2.0, epsilon = 1e-12);
        let a0 = s.impulses().next().unwrap().1;
        assert_abs_diff_eq!(s.shape(0.5, r).q[0], a0 * 0.5, epsilon = 1e-12);
        assert_eq!(Shaper::none().shape(0.3, r), r(0.3));
    }
}
