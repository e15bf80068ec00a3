//! The modes of a one-tick transition matrix: eigenvalues z (nalgebra's real Schur form, no
//! LAPACK), the equivalent s = ln z / T, natural frequency and ζ, and what each mode is — read
//! from participation factors |wᵢ vᵢ| (scale-free, so metres, radians and newton-metres can be
//! compared), with right and left eigenvectors from complex inverse iteration.

use nalgebra::{Complex, DMatrix, DVector, Schur};
use serde::Serialize;

use crate::closed_loop::{DT, StateVar};

/// Below this |z| a mode is a pure delay: s = ln z / T is −∞ and is not reported.
const DELAY_Z: f64 = 1e-9;

/// What a mode mostly is, by its largest group of participation factors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// The compliant base (y_b, ẏ_b and its encoder history).
    Base,
    /// Joint 1 (q1, q̇1 and its encoder history).
    Joint1,
    /// Joint 2.
    Joint2,
    /// A state of the time-delay-estimate filters.
    TdeFilter,
    /// A state of the base-velocity filter.
    BaseFilter,
    /// The one-sample torque memory.
    TorqueMemory,
    /// A component of the LQG laws' state estimate.
    Estimate,
}

impl ModeKind {
    fn of(var: StateVar) -> Self {
        match var {
            StateVar::BasePosition | StateVar::BaseVelocity | StateVar::BaseHistory => Self::Base,
            StateVar::JointAngle(0) | StateVar::JointRate(0) | StateVar::JointHistory(0) => {
                Self::Joint1
            }
            StateVar::JointAngle(_) | StateVar::JointRate(_) | StateVar::JointHistory(_) => {
                Self::Joint2
            }
            StateVar::TdeFilter(_) => Self::TdeFilter,
            StateVar::BaseFilter => Self::BaseFilter,
            StateVar::TorqueMemory => Self::TorqueMemory,
            StateVar::Estimate(_) => Self::Estimate,
        }
    }

    const ALL: [Self; 7] = [
        Self::Base,
        Self::Joint1,
        Self::Joint2,
        Self::TdeFilter,
        Self::BaseFilter,
        Self::TorqueMemory,
        Self::Estimate,
    ];
}

/// One eigenvalue of the sampled loop (a complex pair is reported once, with Im z ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Mode {
    /// Eigenvalue z = (re, im) of the one-tick transition.
    pub z: [f64; 2],
    /// |z|; the loop is stable when every |z| < 1.
    pub magnitude: f64,
    /// Equivalent continuous pole s = ln z / T (re, im) [1/s]; `None` for a pure delay (z ≈ 0).
    pub s: Option<[f64; 2]>,
    /// Natural frequency |s| [rad/s] (`None` for a pure delay).
    pub freq_rad_s: Option<f64>,
    /// Damped frequency |Im s| [rad/s] (`None` for a pure delay).
    pub damped_freq_rad_s: Option<f64>,
    /// Damping ratio ζ = −Re s / |s| (`None` for a pure delay; negative when unstable).
    pub zeta: Option<f64>,
    /// What the mode mostly is.
    pub kind: ModeKind,
    /// Share of the base states (y_b, ẏ_b, y_{k−1}) in the mode, 0…1.
    pub base_participation: f64,
}

impl Mode {
    fn new(z: Complex<f64>, participation: [f64; 7]) -> Self {
        let magnitude = z.norm();
        let (mut s, mut freq, mut damped, mut zeta) = (None, None, None, None);
        if magnitude > DELAY_Z {
            let sc = z.ln() / DT;
            let w = sc.norm();
            s = Some([sc.re, sc.im]);
            freq = Some(w);
            damped = Some(sc.im.abs());
            zeta = Some(if w > 0.0 { -sc.re / w } else { 0.0 });
        }
        let (k, _) = participation
            .iter()
            .enumerate()
            .fold(
                (0, f64::MIN),
                |best, (i, p)| if *p > best.1 { (i, *p) } else { best },
            );
        Self {
            z: [z.re, z.im],
            magnitude,
            s,
            freq_rad_s: freq,
            damped_freq_rad_s: damped,
            zeta,
            kind: ModeKind::ALL[k],
            base_participation: participation[0],
        }
    }
}

impl Mode {
    /// The mode at eigenvalue `z` that continues `prev` along a locus (same kind and
    /// participation, new pole).
    pub fn following(z: Complex<f64>, prev: &Mode) -> Self {
        let mut p = [0.0; 7];
        p[0] = prev.base_participation;
        let k = ModeKind::ALL
            .iter()
            .position(|k| *k == prev.kind)
            .unwrap_or(0);
        p[k] = p[k].max(1.0 - prev.base_participation);
        let mut m = Self::new(z, p);
        m.kind = prev.kind;
        m.base_participation = prev.base_participation;
        m
    }
}

/// The matrix's eigenvalues, or `None` if the Schur iteration did not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    // Repeated poles (identical filters, the LQG laws' many poles at 0) can keep the Schur
    // iteration from meeting machine precision; then a 1e-12 tolerance with more sweeps.
    let schur = Schur::try_new(a.clone(), f64::EPSILON, 100 * a.nrows().max(10))
        .or_else(|| Schur::try_new(a.clone(), 1e-12, 1000 * a.nrows().max(10)))?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// max |z|, or +∞ if the eigenvalues could not be computed (treated as unstable).
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    eigenvalues(a).map_or(f64::INFINITY, |z| {
        z.iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}

/// Every mode of `a` (one per complex pair, Im z ≥ 0), slowest-decaying first, with what it
/// is; `None` if the eigenvalues could not be computed.
pub fn modes(a: &DMatrix<f64>, vars: &[StateVar]) -> Option<Vec<Mode>> {
    let eig = eigenvalues(a)?;
    let ac = a.map(|v| Complex::new(v, 0.0));
    let act = ac.transpose();
    let mut out: Vec<Mode> = eig
        .iter()
        .filter(|z| z.im >= 0.0)
        .map(|&z| {
            let v = eigenvector(&ac, z);
            let w = eigenvector(&act, z);
            Mode::new(z, participation(&v, &w, vars))
        })
        .collect();
    out.sort_by(|a, b| b.magnitude.total_cmp(&a.magnitude));
    Some(out)
}

/// The mode that dominates the base: among the oscillatory modes (the base is a spring-mass
/// mode), the largest share of the base states; pure delays (the encoder history) never count.
pub fn base_mode(modes: &[Mode]) -> Option<Mode> {
    let best = |f: &dyn Fn(&Mode) -> bool| {
        modes
            .iter()
            .copied()
            .filter(|m| m.s.is_some() && f(m))
            .max_by(|a, b| a.base_participation.total_cmp(&b.base_participation))
    };
    best(&|m| m.z[1] > 0.0).or_else(|| best(&|_| true))
}

/// A unit vector v with M v ≈ λ v, by inverse iteration with a slightly shifted λ.
fn eigenvector(m: &DMatrix<Complex<f64>>, lambda: Complex<f64>) -> DVector<Complex<f64>> {
    let n = m.nrows();
    let shift = lambda + Complex::new(1e-10, 1e-10) * (1.0 + lambda.norm());
    let lu = (m - DMatrix::identity(n, n) * shift).lu();
    let mut v = DVector::from_fn(n, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.3));
    for _ in 0..3 {
        match lu.solve(&v) {
            Some(next) if next.iter().all(|c| c.re.is_finite() && c.im.is_finite()) => {
                let norm = next.norm();
                if norm == 0.0 {
                    break;
                }
                v = next / Complex::new(norm, 0.0);
            }
            _ => break,
        }
    }
    v
}

/// Participation of each [`ModeKind`] group: Σ |wᵢ vᵢ| over the group's states, normalised.
fn participation(
    v: &DVector<Complex<f64>>,
    w: &DVector<Complex<f64>>,
    vars: &[StateVar],
) -> [f64; 7] {
    let mut p = [0.0; 7];
    for (i, var) in vars.iter().enumerate() {
        let k = ModeKind::ALL
            .iter()
            .position(|g| *g == ModeKind::of(*var))
            .unwrap_or(0);
        p[k] += (v[i] * w[i]).norm();
    }
    let total: f64 = p.iter().sum();
    if total > 0.0 && total.is_finite() {
        for x in &mut p {
            *x /= total;
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sampled_oscillator_has_its_zeta_and_frequency() {
        // x'' + 2ζω x' + ω² x = 0 sampled exactly: z = exp(s T).
        let (zeta, w) = (0.1_f64, 3.0_f64);
        let s = Complex::new(-zeta * w, w * (1.0 - zeta * zeta).sqrt());
        let z = (s * DT).exp();
        // Real 2×2 with eigenvalues z, z̄.
        let a = DMatrix::from_row_slice(2, 2, &[z.re, -z.im, z.im, z.re]);
        let vars = [StateVar::BasePosition, StateVar::BaseVelocity];
        let m = modes(&a, &vars).unwrap();
        assert_eq!(m.len(), 1);
        approx::assert_abs_diff_eq!(m[0].zeta.unwrap(), zeta, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(m[0].freq_rad_s.unwrap(), w, epsilon = 1e-9);
        assert_eq!(m[0].kind, ModeKind::Base);
        approx::assert_abs_diff_eq!(spectral_radius(&a), z.norm(), epsilon = 1e-12);
    }

    #[test]
    fn non_finite_matrices_are_unstable_not_a_panic() {
        let a = DMatrix::from_element(3, 3, f64::NAN);
        assert!(modes(&a, &[StateVar::BasePosition; 3]).is_none());
        assert_eq!(spectral_radius(&a), f64::INFINITY);
    }
}
