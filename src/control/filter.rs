//! Butterworth low-pass design (bilinear, pre-warped; `scipy.signal.butter`) and its direct
//! form II transposed realisation (spec §6.1). Fixed-size, allocation-free.

use nalgebra::Complex;

/// Highest filter order supported by the fixed-size realisation.
pub const MAX_ORDER: usize = 8;

/// Digital low-pass coefficients `b`, `a` (a[0] = 1) of order `order`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth {
    /// Filter order (1..=MAX_ORDER).
    pub order: usize,
    /// Numerator coefficients b[0..=order].
    pub b: [f64; MAX_ORDER + 1],
    /// Denominator coefficients a[0..=order], a[0] = 1.
    pub a: [f64; MAX_ORDER + 1],
}

impl Butterworth {
    /// Designs an `order`-th order low-pass with cutoff `cutoff_hz` for sampling rate
    /// `sample_hz`, exactly as `scipy.signal.butter(order, cutoff_hz, fs=sample_hz)`:
    /// analog prototype poles, frequency pre-warping, bilinear transform, zeros at z = −1.
    ///
    /// The caller guarantees 1 ≤ order ≤ MAX_ORDER and 0 < cutoff_hz < sample_hz / 2.
    pub fn lowpass(order: usize, cutoff_hz: f64, sample_hz: f64) -> Self {
        let n = order.clamp(1, MAX_ORDER);
        // scipy normalises to fs = 2 (Nyquist = 1) and warps with fs2 = 2·fs = 4.
        let wn = 2.0 * cutoff_hz / sample_hz;
        let fs = 2.0;
        let warped = 2.0 * fs * (std::f64::consts::PI * wn / fs).tan();
        let fs2 = 2.0 * fs;
        // buttap: p = −exp(iπ m / 2N), m = −N+1, −N+3, …, N−1.
        let mut poles = [Complex::new(0.0, 0.0); MAX_ORDER];
        for (k, pole) in poles.iter_mut().take(n).enumerate() {
            let m = -(n as f64) + 1.0 + 2.0 * k as f64;
            let analog = -Complex::from_polar(1.0, std::f64::consts::PI * m / (2.0 * n as f64));
            let p = analog * warped;
            *pole = (Complex::new(fs2, 0.0) + p) / (Complex::new(fs2, 0.0) - p);
        }
        // Gain: k = warped^N · real(1 / Π(fs2 − p)).
        let mut denom = Complex::new(1.0, 0.0);
        for k in 0..n {
            let m = -(n as f64) + 1.0 + 2.0 * k as f64;
            let analog = -Complex::from_polar(1.0, std::f64::consts::PI * m / (2.0 * n as f64));
            denom *= Complex::new(fs2, 0.0) - analog * warped;
        }
        let gain = warped.powi(n as i32) * (Complex::new(1.0, 0.0) / denom).re;
        // b = gain · (z + 1)^N, a = Π (z − p_k).
        let mut b = [0.0; MAX_ORDER + 1];
        let binom = binomial_row(n);
        for k in 0..=n {
            b[k] = gain * binom[k];
        }
        let mut a_c = [Complex::new(0.0, 0.0); MAX_ORDER + 1];
        a_c[0] = Complex::new(1.0, 0.0);
        for (k, p) in poles.iter().take(n).enumerate() {
            for i in (1..=k + 1).rev() {
                a_c[i] = a_c[i] - *p * a_c[i - 1];
            }
        }
        let mut a = [0.0; MAX_ORDER + 1];
        for k in 0..=n {
            a[k] = a_c[k].re;
        }
        Self { order: n, b, a }
    }

    /// Frequency response magnitude |H(e^{jωT})| at `freq_hz` for sampling rate `sample_hz`.
    pub fn gain_at(&self, freq_hz: f64, sample_hz: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * freq_hz / sample_hz;
        let zinv = Complex::from_polar(1.0, -w);
        let (mut num, mut den) = (Complex::new(0.0, 0.0), Complex::new(0.0, 0.0));
        let mut zk = Complex::new(1.0, 0.0);
        for k in 0..=self.order {
            num += zk * self.b[k];
            den += zk * self.a[k];
            zk *= zinv;
        }
        (num / den).norm()
    }
}

fn binomial_row(n: usize) -> [f64; MAX_ORDER + 1] {
    let mut row = [0.0; MAX_ORDER + 1];
    row[0] = 1.0;
    for k in 1..=n {
        row[k] = row[k - 1] * (n + 1 - k) as f64 / k as f64;
    }
    row
}

/// A running IIR filter in direct form II transposed with zero initial state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iir {
    coeffs: Butterworth,
    z: [f64; MAX_ORDER],
}

impl Iir {
    /// A filter with the given coefficients and zero state.
    pub fn new(coeffs: Butterworth) -> Self {
        Self { coeffs, z: [0.0; MAX_ORDER] }
    }

    /// Filters one input sample and returns the output.
    pub fn filter(&mut self, x: f64) -> f64 {
        let c = &self.coeffs;
        let n = c.order;
        let y = c.b[0] * x + self.z[0];
        for i in 0..n - 1 {
            self.z[i] = c.b[i + 1] * x - c.a[i + 1] * y + self.z[i + 1];
        }
        self.z[n - 1] = c.b[n] * x - c.a[n] * y;
        y
    }

    /// Clears the state to zero.
    pub fn reset(&mut self) {
        self.z = [0.0; MAX_ORDER];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn matches_scipy_at_4hz_to_1e12() {
        let f = Butterworth::lowpass(3, 4.0, 500.0);
        let b = [
            1.5106422340853158e-05,
            4.5319267022559477e-05,
            4.5319267022559477e-05,
            1.5106422340853158e-05,
        ];
        let a = [1.0, -2.8994795946118641, 2.8039479773829994, -0.90434753139240875];
        for k in 0..4 {
            assert_abs_diff_eq!(f.b[k], b[k], epsilon = 1e-12);
            assert_abs_diff_eq!(f.a[k], a[k], epsilon = 1e-12);
        }
    }

    #[test]
    fn matches_scipy_rounded_sensitivity_sets() {
        let cases: [(f64, [f64; 4], [f64; 4], f64); 3] = [
            (
                2.0,
                [1.93545411e-06, 5.80636232e-06, 5.80636232e-06, 1.93545411e-06],
                [1.0, -2.94973584, 2.90072699, -0.95097567],
                1e-8,
            ),
            (8.0, [1.1514e-04, 3.4542e-04, 3.4542e-04, 1.1514e-04], [1.0, -2.79902201, 2.6177355, -0.81779236], 1e-7),
            (16.0, [8.3913e-04, 2.5174e-03, 2.5174e-03, 8.3913e-04], [1.0, -2.5985328, 2.27368614, -0.66844028], 1e-7),
        ];
        for (fc, b, a, tol) in cases {
            let f = Butterworth::lowpass(3, fc, 500.0);
            for k in 0..4 {
                assert_abs_diff_eq!(f.b[k], b[k], epsilon = tol.max(b[k].abs() * 1e-4));
                assert_abs_diff_eq!(f.a[k], a[k], epsilon = tol);
            }
        }
    }

    #[test]
    fn dc_gain_one_and_minus_3db_at_cutoff_for_several_designs() {
        for order in 1..=MAX_ORDER {
            for fc in [1.0, 4.0, 16.0, 60.0] {
                let f = Butterworth::lowpass(order, fc, 500.0);
                assert_abs_diff_eq!(f.gain_at(0.0, 500.0), 1.0, epsilon = 1e-9);
                let db = 20.0 * f.gain_at(fc, 500.0).log10();
                assert_abs_diff_eq!(db, -3.0103, epsilon = 1e-3);
            }
        }
    }

    #[test]
    fn step_response_settles_to_one() {
        let mut iir = Iir::new(Butterworth::lowpass(3, 4.0, 500.0));
        let mut y = 0.0;
        for _ in 0..5000 {
            y = iir.filter(1.0);
        }
        assert_abs_diff_eq!(y, 1.0, epsilon = 1e-9);
    }
}
