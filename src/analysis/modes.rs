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

/// The matrix's eigenvalues, or `None` if neither iteration converged: [`hqr_eigenvalues`]
/// (eigenvalues only, no libm), else nalgebra's real Schur form (its Givens rotations call
/// libm's `hypot`). Complex pairs are adjacent, Im z > 0 first.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = a.nrows();
    let mut rows = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            rows[i * n + j] = a[(i, j)];
        }
    }
    hqr_eigenvalues(&mut rows, n).or_else(|| schur_eigenvalues(a))
}

/// nalgebra's real Schur form. Repeated poles (identical filters, the LQG laws' many poles
/// at 0) can keep it from meeting machine precision; then a 1e-12 tolerance with more sweeps.
fn schur_eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let schur = Schur::try_new(a.clone(), f64::EPSILON, 100 * a.nrows().max(10))
        .or_else(|| Schur::try_new(a.clone(), 1e-12, 1000 * a.nrows().max(10)))?;
    let mut z: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    // Im z > 0 first in each pair, as `hqr_eigenvalues` gives them.
    let mut i = 0;
    while i + 1 < z.len() {
        if z[i].im != 0.0 && z[i + 1] == z[i].conj() {
            if z[i].im < 0.0 {
                z.swap(i, i + 1);
            }
            i += 2;
        } else {
            i += 1;
        }
    }
    Some(z)
}

/// max |z|, or +∞ if the eigenvalues could not be computed (treated as unstable).
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    eigenvalues(a).map_or(f64::INFINITY, |z| {
        z.iter().map(|z| z.norm()).fold(0.0, f64::max)
    })
}

/// The eigenvalues of the `n`×`n` row-major matrix `a` (overwritten), or `None` if the QR
/// iteration did not converge (30 sweeps per eigenvalue). The classic eigenvalue-only path
/// (EISPACK's balanc, elmhes and hqr, after Numerical Recipes §11.5–11.6): balancing by
/// powers of two (exact), reduction to Hessenberg form by stabilised elementary
/// similarities, then the implicit double-shift QR iteration on the active window only (no
/// Schur vectors, no rows or columns outside the unreduced block). Only `+ − × ÷`, `abs` and
/// `sqrt` (correctly rounded), so the result is the same on every CPU and libm. A stability
/// test needs only these, at about a quarter of the full real Schur form's cost.
pub fn hqr_eigenvalues(a: &mut [f64], n: usize) -> Option<Vec<Complex<f64>>> {
    debug_assert_eq!(a.len(), n * n);
    if n == 0 {
        return Some(Vec::new());
    }
    balance(a, n);
    hessenberg(a, n);
    hqr(a, n)
}

/// Balances `a` in place by exact power-of-two row/column scalings (a similarity), so rows
/// and columns of mixed units (metres, radians, newton-metres) have comparable norms.
fn balance(a: &mut [f64], n: usize) {
    const RADIX: f64 = 2.0;
    let sqrdx = RADIX * RADIX;
    let mut done = false;
    while !done {
        done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in (0..n).filter(|j| *j != i) {
                c += a[j * n + i].abs();
                r += a[i * n + j].abs();
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / RADIX;
            while c < g {
                f *= RADIX;
                c *= sqrdx;
            }
            g = r * RADIX;
            while c > g {
                f /= RADIX;
                c /= sqrdx;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                let g = 1.0 / f;
                for j in 0..n {
                    a[i * n + j] *= g;
                }
                for j in 0..n {
                    a[j * n + i] *= f;
                }
            }
        }
    }
}

/// Reduces `a` in place to upper Hessenberg form by Gaussian elimination with pivoting
/// (similarity transforms); the entries below the subdiagonal are zeroed.
fn hessenberg(a: &mut [f64], n: usize) {
    for m in 1..n.saturating_sub(1) {
        let mut x = 0.0_f64;
        let mut p = m;
        for j in m..n {
            if a[j * n + m - 1].abs() > x.abs() {
                x = a[j * n + m - 1];
                p = j;
            }
        }
        if p != m {
            for j in (m - 1)..n {
                a.swap(p * n + j, m * n + j);
            }
            for j in 0..n {
                a.swap(j * n + p, j * n + m);
            }
        }
        if x != 0.0 {
            for i in (m + 1)..n {
                let mut y = a[i * n + m - 1];
                if y != 0.0 {
                    y /= x;
                    a[i * n + m - 1] = 0.0;
                    // Row i −= y row m (i > m), then column m += y column i.
                    let (head, tail) = a.split_at_mut(i * n);
                    let row_m = &head[m * n + m..m * n + n];
                    let row_i = &mut tail[m..n];
                    for (ai, am) in row_i.iter_mut().zip(row_m) {
                        *ai -= y * am;
                    }
                    for row in a.chunks_exact_mut(n) {
                        row[m] += y * row[i];
                    }
                }
            }
        }
    }
    for i in 2..n {
        for j in 0..i - 1 {
            a[i * n + j] = 0.0;
        }
    }
}

/// |a| with the sign of b.
fn sign(a: f64, b: f64) -> f64 {
    if b >= 0.0 { a.abs() } else { -a.abs() }
}

/// The eigenvalues of the upper Hessenberg `a` (destroyed) by the implicit double-shift QR
/// iteration with exceptional shifts at sweeps 10 and 20; `None` after 30 sweeps on one
/// eigenvalue.
#[allow(clippy::many_single_char_names)]
fn hqr(a: &mut [f64], n: usize) -> Option<Vec<Complex<f64>>> {
    let at = |i: usize, j: usize| i * n + j;
    let mut wr = vec![0.0; n];
    let mut wi = vec![0.0; n];
    let mut anorm = 0.0;
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            anorm += a[at(i, j)].abs();
        }
    }
    // `nn` is one past the last row of the active block (NR's nn is 1-based).
    let mut nn = n;
    let mut t = 0.0;
    while nn >= 1 {
        let mut its = 0;
        // NR's do–while: sweep until the block's last one or two roots split off.
        loop {
            let e = nn - 1; // last row of the active block
            // Look for a single small subdiagonal element.
            let mut l = e;
            while l >= 1 {
                let mut s = a[at(l - 1, l - 1)].abs() + a[at(l, l)].abs();
                if s == 0.0 {
                    s = anorm;
                }
                if a[at(l, l - 1)].abs() + s == s {
                    a[at(l, l - 1)] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[at(e, e)];
            if l == e {
                // One root found.
                wr[e] = x + t;
                wi[e] = 0.0;
                nn -= 1;
                break;
            }
            let mut y = a[at(e - 1, e - 1)];
            let mut w = a[at(e, e - 1)] * a[at(e - 1, e)];
            if l + 1 == e {
                // Two roots found.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let mut z = q.abs().sqrt();
                x += t;
                if q >= 0.0 {
                    z = p + sign(z, p);
                    wr[e - 1] = x + z;
                    wr[e] = if z != 0.0 { x - w / z } else { x + z };
                    wi[e - 1] = 0.0;
                    wi[e] = 0.0;
                } else {
                    wr[e - 1] = x + p;
                    wr[e] = x + p;
                    wi[e - 1] = z;
                    wi[e] = -z;
                }
                nn -= 2;
                break;
            }
            // No roots found yet: continue the iteration.
            if its == 30 {
                return None;
            }
            if its == 10 || its == 20 {
                // Exceptional shift.
                t += x;
                for i in 0..=e {
                    a[at(i, i)] -= x;
                }
                let s = a[at(e, e - 1)].abs() + a[at(e - 1, e - 2)].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // Form the shift and look for two consecutive small subdiagonal elements.
            let mut m = e - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = a[at(m, m)];
                let r0 = x - z;
                let s0 = y - z;
                p = (r0 * s0 - w) / a[at(m + 1, m)] + a[at(m, m + 1)];
                q = a[at(m + 1, m + 1)] - z - r0 - s0;
                r = a[at(m + 2, m + 1)];
                let s = p.abs() + q.abs() + r.abs();
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = a[at(m, m - 1)].abs() * (q.abs() + r.abs());
                let v = p.abs() * (a[at(m - 1, m - 1)].abs() + z.abs() + a[at(m + 1, m + 1)].abs());
                if u + v == v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=e {
                a[at(i, i - 2)] = 0.0;
                if i != m + 2 {
                    a[at(i, i - 3)] = 0.0;
                }
            }
            // Double QR step on rows l..=e and columns m..=e.
            for k in m..e {
                if k != m {
                    p = a[at(k, k - 1)];
                    q = a[at(k + 1, k - 1)];
                    r = if k != e - 1 { a[at(k + 2, k - 1)] } else { 0.0 };
                    x = p.abs() + q.abs() + r.abs();
                    if x != 0.0 {
                        p /= x;
                        q /= x;
                        r /= x;
                    }
                }
                let s = sign((p * p + q * q + r * r).sqrt(), p);
                if s != 0.0 {
                    if k == m {
                        if l != m {
                            a[at(k, k - 1)] = -a[at(k, k - 1)];
                        }
                    } else {
                        a[at(k, k - 1)] = -s * x;
                    }
                    p += s;
                    x = p / s;
                    y = q / s;
                    let z = r / s;
                    q /= p;
                    r /= p;
                    // Rows k, k+1 (and k+2) over columns k..=e.
                    let (head, tail) = a.split_at_mut((k + 1) * n);
                    let row_k = &mut head[k * n + k..=k * n + e];
                    let (row_k1, rest) = tail.split_at_mut(n);
                    let row_k1 = &mut row_k1[k..=e];
                    if k != e - 1 {
                        let row_k2 = &mut rest[k..=e];
                        for ((a0, a1), a2) in row_k.iter_mut().zip(row_k1).zip(row_k2) {
                            let p = *a0 + q * *a1 + r * *a2;
                            *a2 -= p * z;
                            *a1 -= p * y;
                            *a0 -= p * x;
                        }
                    } else {
                        for (a0, a1) in row_k.iter_mut().zip(row_k1) {
                            let p = *a0 + q * *a1;
                            *a1 -= p * y;
                            *a0 -= p * x;
                        }
                    }
                    // Columns k, k+1 (and k+2) over rows l..=min(e, k+3).
                    let mmin = e.min(k + 3);
                    for row in a[l * n..(mmin + 1) * n].chunks_exact_mut(n) {
                        let c = &mut row[k..k + 3.min(n - k)];
                        let mut p = x * c[0] + y * c[1];
                        if k != e - 1 {
                            p += z * c[2];
                            c[2] -= p * r;
                        }
                        c[1] -= p * q;
                        c[0] -= p;
                    }
                }
            }
        }
    }
    if !wr.iter().chain(&wi).all(|v| v.is_finite()) {
        return None;
    }
    Some(
        wr.iter()
            .zip(&wi)
            .map(|(re, im)| Complex::new(*re, *im))
            .collect(),
    )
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

    /// Sorted by (re, im) for comparing eigenvalue sets.
    fn sorted(mut z: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        z.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        z
    }

    #[test]
    fn hqr_agrees_with_the_real_schur_form_on_the_loops_matrices() {
        use crate::analysis::LinearLoop;
        use crate::settings::{Settings, SettingsPatch};
        let d = Settings::default();
        let patch = |v| {
            d.patched(&SettingsPatch::from_json(&v, None).unwrap())
                .unwrap()
        };
        let cases = [
            d,
            patch(serde_json::json!({"filter_order": 8})),
            patch(serde_json::json!({"tde": "raw"})),
            patch(serde_json::json!({"law": "lqg"})),
            patch(serde_json::json!({"law": "lqr_ideal"})),
        ];
        for s in cases {
            for q in [[1.0, 1.0], [0.0, 0.0], [-0.3, 1.8]] {
                let lin = LinearLoop::at(&s, q);
                for kbd in [0.0, 40.0, 150.0, 900.0] {
                    let a = lin.matrix(kbd);
                    let n = a.nrows();
                    let mut rows: Vec<f64> = (0..n * n).map(|k| a[(k / n, k % n)]).collect();
                    let fast = hqr_eigenvalues(&mut rows, n).expect("hqr converges");
                    let reference = schur_eigenvalues(&a).unwrap();
                    assert_eq!(fast.len(), reference.len());
                    // Pure delays (z = 0) are defective: a cluster of m spreads by ε^(1/m)
                    // whichever the method. Every other pole must match one of the other set.
                    let poles = |z: &[Complex<f64>]| z.iter().filter(|z| z.norm() > 1e-3).count();
                    assert_eq!(poles(&fast), poles(&reference), "{q:?} Kbd {kbd}");
                    for f in fast.iter().filter(|z| z.norm() > 1e-3) {
                        let d = reference
                            .iter()
                            .map(|r| (f - r).norm())
                            .fold(f64::MAX, f64::min);
                        assert!(d < 1e-7, "{f}: nearest at {d}, {q:?} Kbd {kbd}");
                    }
                    let rho = |z: &[Complex<f64>]| z.iter().map(|z| z.norm()).fold(0.0, f64::max);
                    approx::assert_relative_eq!(rho(&fast), rho(&reference), max_relative = 1e-9);
                }
            }
        }
    }

    #[test]
    fn hqr_finds_known_roots() {
        // A companion matrix of (z − 0.5)(z + 0.25)(z² − 1.2 z + 0.61): roots 0.5, −0.25, 0.6 ± 0.5i.
        let c = [-1.45, 0.785, -0.0025, -0.07625]; // z⁴ + c0 z³ + c1 z² + c2 z + c3
        let mut a = vec![0.0; 16];
        for j in 0..4 {
            a[j] = -c[j];
        }
        for i in 1..4 {
            a[i * 4 + i - 1] = 1.0;
        }
        let z = sorted(hqr_eigenvalues(&mut a, 4).unwrap());
        let want = [
            Complex::new(-0.25, 0.0),
            Complex::new(0.5, 0.0),
            Complex::new(0.6, -0.5),
            Complex::new(0.6, 0.5),
        ];
        for (z, w) in z.iter().zip(&want) {
            assert!((z - w).norm() < 1e-12, "{z} vs {w}");
        }
    }

    #[test]
    fn non_finite_matrices_are_unstable_not_a_panic() {
        let a = DMatrix::from_element(3, 3, f64::NAN);
        assert!(modes(&a, &[StateVar::BasePosition; 3]).is_none());
        assert_eq!(spectral_radius(&a), f64::INFINITY);
    }
}
