//! Butterworth low-pass design (bilinear, pre-warped; `scipy.signal.butter`) and its
//! realisation (spec §6.1): a cascade of first/second-order sections, each in direct form II
//! transposed. The transfer function is the spec's `b/a`; the cascade keeps high orders at low
//! cutoffs accurate, where the expanded polynomial is ill-conditioned (order 8 at 1 Hz loses
//! its DC gain entirely in one direct-form section). Fixed-size, allocation-free.

use nalgebra::Complex;

use crate::fmath;

/// Highest filter order supported by the fixed-size realisation.
pub const MAX_ORDER: usize = 8;

/// One first- or second-order section: b0 + b1 z⁻¹ + b2 z⁻² over 1 + a1 z⁻¹ + a2 z⁻².
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Section {
    /// Numerator [b0, b1, b2].
    pub b: [f64; 3],
    /// Denominator [1, a1, a2].
    pub a: [f64; 3],
}

const MAX_SECTIONS: usize = MAX_ORDER.div_ceil(2);

/// Digital low-pass coefficients `b`, `a` (a[0] = 1) of order `order`, and the same transfer
/// function as a cascade of sections with unit DC gain each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth {
    /// Filter order (1..=MAX_ORDER).
    pub order: usize,
    /// Numerator coefficients b[0..=order].
    pub b: [f64; MAX_ORDER + 1],
    /// Denominator coefficients a[0..=order], a[0] = 1.
    pub a: [f64; MAX_ORDER + 1],
    /// The cascade: conjugate pole pairs, then the real pole of an odd order.
    pub sections: [Section; MAX_SECTIONS],
    /// Number of sections in use.
    pub n_sections: usize,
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
        let warped = 2.0 * fs * fmath::tan(std::f64::consts::PI * wn / fs);
        let fs2 = 2.0 * fs;
        // buttap: p = −exp(iπ m / 2N), m = −N+1, −N+3, …, N−1.
        let mut poles = [Complex::new(0.0, 0.0); MAX_ORDER];
        for (k, pole) in poles.iter_mut().take(n).enumerate() {
            let m = -(n as f64) + 1.0 + 2.0 * k as f64;
            let analog = -unit(std::f64::consts::PI * m / (2.0 * n as f64));
            let p = analog * warped;
            *pole = (Complex::new(fs2, 0.0) + p) / (Complex::new(fs2, 0.0) - p);
        }
        // Gain: k = warped^N · real(1 / Π(fs2 − p)).
        let mut denom = Complex::new(1.0, 0.0);
        for k in 0..n {
            let m = -(n as f64) + 1.0 + 2.0 * k as f64;
            let analog = -unit(std::f64::consts::PI * m / (2.0 * n as f64));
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
                a_c[i] -= *p * a_c[i - 1];
            }
        }
        let mut a = [0.0; MAX_ORDER + 1];
        for k in 0..=n {
            a[k] = a_c[k].re;
        }
        // Sections: pole k pairs with its conjugate n−1−k; zeros at z = −1; unit DC gain each.
        let mut sections = [Section::default(); MAX_SECTIONS];
        let mut n_sections = 0;
        for p in poles.iter().take(n / 2) {
            let a1 = -2.0 * p.re;
            let a2 = p.norm_sqr();
            let g = (1.0 + a1 + a2) / 4.0;
            sections[n_sections] = Section {
                b: [g, 2.0 * g, g],
                a: [1.0, a1, a2],
            };
            n_sections += 1;
        }
        if n % 2 == 1 {
            let p = poles[n / 2].re;
            let g = (1.0 - p) / 2.0;
            sections[n_sections] = Section {
                b: [g, g, 0.0],
                a: [1.0, -p, 0.0],
            };
            n_sections += 1;
        }
        Self {
            order: n,
            b,
            a,
            sections,
            n_sections,
        }
    }

    /// Frequency response magnitude |H(e^{jωT})| at `freq_hz` for sampling rate `sample_hz`.
    pub fn gain_at(&self, freq_hz: f64, sample_hz: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * freq_hz / sample_hz;
        let z1 = Complex::from_polar(1.0, -w);
        let z2 = z1 * z1;
        self.sections[..self.n_sections]
            .iter()
            .map(|s| {
                ((z1 * s.b[1] + z2 * s.b[2] + s.b[0]) / (z1 * s.a[1] + z2 * s.a[2] + 1.0)).norm()
            })
            .product()
    }
}

/// e^{iθ} with [`fmath::sin_cos`] (num-complex's `from_polar` calls libm).
fn unit(theta: f64) -> Complex<f64> {
    let (s, c) = fmath::sin_cos(theta);
    Complex::new(c, s)
}

fn binomial_row(n: usize) -> [f64; MAX_ORDER + 1] {
    let mut row = [0.0; MAX_ORDER + 1];
    row[0] = 1.0;
    for k in 1..=n {
        row[k] = row[k - 1] * (n + 1 - k) as f64 / k as f64;
    }
    row
}

/// A running IIR filter: the cascade of sections, each in direct form II transposed with zero
/// initial state (`y = b0 x + z0; z0 = b1 x − a1 y + z1; z1 = b2 x − a2 y`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iir {
    coeffs: Butterworth,
    z: [[f64; 2]; MAX_SECTIONS],
}

impl Iir {
    /// A filter with the given coefficients and zero state.
    pub fn new(coeffs: Butterworth) -> Self {
        Self {
            coeffs,
            z: [[0.0; 2]; MAX_SECTIONS],
        }
    }

    /// Filters one input sample and returns the output.
    pub fn filter(&mut self, x: f64) -> f64 {
        let mut x = x;
        for (s, z) in self.coeffs.sections[..self.coeffs.n_sections]
            .iter()
            .zip(self.z.iter_mut())
        {
            let y = s.b[0] * x + z[0];
            z[0] = s.b[1] * x - s.a[1] * y + z[1];
            z[1] = s.b[2] * x - s.a[2] * y;
            x = y;
        }
        x
    }

    /// Clears the state to zero.
    pub fn reset(&mut self) {
        self.z = [[0.0; 2]; MAX_SECTIONS];
    }

    /// Number of state variables: the filter order (a first-order section has one).
    pub fn state_len(&self) -> usize {
        self.coeffs.order
    }

    /// Appends the state variables to `out` (for linearisation; not for the loop).
    pub fn export_state(&self, out: &mut Vec<f64>) {
        for (i, z) in self.z[..self.coeffs.n_sections].iter().enumerate() {
            out.push(z[0]);
            if self.second_order(i) {
                out.push(z[1]);
            }
        }
    }

    /// Reads the state variables back in [`Iir::export_state`]'s order.
    pub fn import_state(&mut self, values: &mut impl Iterator<Item = f64>) {
        for i in 0..self.coeffs.n_sections {
            self.z[i][0] = values.next().unwrap_or(0.0);
            self.z[i][1] = if self.second_order(i) {
                values.next().unwrap_or(0.0)
            } else {
                0.0
            };
        }
    }

    fn second_order(&self, section: usize) -> bool {
        section < self.coeffs.order / 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    // The spec's coefficients, as scipy prints them.
    #[allow(clippy::excessive_precision)]
    fn matches_scipy_at_4hz_to_1e12() {
        let f = Butterworth::lowpass(3, 4.0, 500.0);
        let b = [
            1.5106422340853158e-05,
            4.5319267022559477e-05,
            4.5319267022559477e-05,
            1.5106422340853158e-05,
        ];
        let a = [
            1.0,
            -2.8994795946118641,
            2.8039479773829994,
            -0.90434753139240875,
        ];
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
                [
                    1.93545411e-06,
                    5.80636232e-06,
                    5.80636232e-06,
                    1.93545411e-06,
                ],
                [1.0, -2.94973584, 2.90072699, -0.95097567],
                1e-8,
            ),
            (
                8.0,
                [1.1514e-04, 3.4542e-04, 3.4542e-04, 1.1514e-04],
                [1.0, -2.79902201, 2.6177355, -0.81779236],
                1e-7,
            ),
            (
                16.0,
                [8.3913e-04, 2.5174e-03, 2.5174e-03, 8.3913e-04],
                [1.0, -2.5985328, 2.27368614, -0.66844028],
                1e-7,
            ),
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
            for fc in [0.5, 1.0, 4.0, 16.0, 60.0] {
                let f = Butterworth::lowpass(order, fc, 500.0);
                assert_abs_diff_eq!(f.gain_at(0.0, 500.0), 1.0, epsilon = 1e-12);
                let db = 20.0 * f.gain_at(fc, 500.0).log10();
                assert_abs_diff_eq!(db, -3.0103, epsilon = 1e-3);
            }
        }
    }

    #[test]
    fn cascade_has_the_spec_transfer_function() {
        // Impulse response of the cascade vs the direct form of b/a.
        let f = Butterworth::lowpass(3, 4.0, 500.0);
        let mut iir = Iir::new(f);
        let (mut x_hist, mut y_hist) = ([0.0f64; 4], [0.0f64; 4]);
        for k in 0..400 {
            let x = if k == 0 { 1.0 } else { 0.0 };
            x_hist = [x, x_hist[0], x_hist[1], x_hist[2]];
            let mut y: f64 = f.b[..4].iter().zip(&x_hist).map(|(b, x)| b * x).sum();
            y -= f.a[1..4]
                .iter()
                .zip(&y_hist)
                .map(|(a, y)| a * y)
                .sum::<f64>();
            y_hist = [y, y_hist[0], y_hist[1], y_hist[2]];
            assert_abs_diff_eq!(iir.filter(x), y, epsilon = 1e-13);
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
