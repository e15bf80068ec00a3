//! The LQG law (pure): discrete Riccati equations solved by the structure-preserving doubling
//! algorithm, the LQR gain and steady-state Kalman gain built from them, and one sample of the
//! law (current-estimator Kalman filter on the encoders, feedforward plus LQR on the error).
//!
//! The plant model (A, B) is handed in by the closed-loop layer, which linearises the sampled
//! plant; this file never sees the plant. State order x = (y, q1, q2, ẏ, q̇1, q̇2), input τ,
//! measurements z = (y_meas, q1_meas, q2_meas).
//!
//! ```text
//! x̄_k = x_h + A (x̂_{k−1} − x_h) + B τ_{k−1}          prediction (x_h: the hold posture at rest)
//! x̂_k = x̄_k + L (z_k − C x̄_k)                          correction, L = P̄Cᵀ(CP̄Cᵀ + V)⁻¹
//! τ_k = τ_ff(q_d, q̇_d, q̈_d) − K (x̂_k − x_ref,k)        x_ref = (0, q_d, 0, q̇_d)
//! K = (R + BᵀPB)⁻¹ BᵀPA,  P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q
//! ```
//! `lqr_ideal` (not realisable) replaces x̂_k by the true state.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// State dimension (y, q1, q2, ẏ, q̇1, q̇2).
pub const NX: usize = 6;
/// Inputs (τ1, τ2).
pub const NU: usize = 2;
/// Measurements (y, q1, q2).
pub const NY: usize = 3;

/// n×n matrix.
pub type Mat<const R: usize, const C: usize> = SMatrix<f64, R, C>;

/// LQG cost weights; J = Σ q_base y² + q_base_rate ẏ² + q_joint |q − q_d|² + r_torque |τ|².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LqgWeights {
    /// Weight of the base displacement y² [1/m²] (default: 1e7).
    pub lqg_base: f64,
    /// Weight of the base rate ẏ² [s²/m²] (default: 1e6).
    pub lqg_base_rate: f64,
    /// Weight of each joint error e² [1/rad²] (default: 1e4).
    pub lqg_joint: f64,
    /// Weight of each torque τ² [1/(N m)²] (default: 1).
    pub lqg_torque: f64,
}

impl Default for LqgWeights {
    fn default() -> Self {
        Self {
            lqg_base: 1e7,
            lqg_base_rate: 1e6,
            lqg_joint: 1e4,
            lqg_torque: 1.0,
        }
    }
}

/// Weight of each joint-rate error, as a fraction of the joint weight [s²] (fixed: it keeps
/// the rates from ringing without a setting of its own).
pub const JOINT_RATE_WEIGHT: f64 = 1e-3;

/// Process noise of the Kalman design: a torque disturbance of this standard deviation on
/// each joint [N m] (the size of the Coulomb friction the model leaves out).
pub const TORQUE_NOISE: f64 = 0.05;
/// Process noise on the base: a force of this standard deviation [N] (stiffness and damping
/// errors of the base).
pub const BASE_FORCE_NOISE: f64 = 0.05;

/// The result of a Riccati solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Riccati<const N: usize> {
    /// The stabilising solution P.
    pub p: Mat<N, N>,
    /// Doubling iterations used.
    pub iterations: usize,
}

/// Solves the discrete algebraic Riccati equation
/// P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q by the structure-preserving doubling algorithm
/// (Chu, Fan & Lin 2005): A₀ = A, G₀ = BR⁻¹Bᵀ, H₀ = Q;
/// W = I + G_kH_k, A_{k+1} = A_kW⁻¹A_k, G_{k+1} = G_k + A_kW⁻¹G_kA_kᵀ,
/// H_{k+1} = H_k + A_kᵀH_kW⁻¹A_k; H_k → P quadratically. Fixed-size: no allocation.
/// `None` if a matrix is singular or it does not converge in 80 doublings.
pub fn dare<const N: usize, const M: usize>(
    a: &Mat<N, N>,
    b: &Mat<N, M>,
    q: &Mat<N, N>,
    r: &Mat<M, M>,
) -> Option<Riccati<N>> {
    let r_inv = r.try_inverse()?;
    let mut ak = *a;
    let mut gk = b * r_inv * b.transpose();
    let mut hk = *q;
    let id = Mat::<N, N>::identity();
    for it in 1..=80 {
        let w_inv = (id + gk * hk).try_inverse()?;
        let a_next = ak * w_inv * ak;
        let g_next = gk + ak * w_inv * gk * ak.transpose();
        let h_next = hk + ak.transpose() * hk * w_inv * ak;
        let change = (h_next - hk).abs().max();
        let scale = h_next.abs().max();
        ak = a_next;
        gk = 0.5 * (g_next + g_next.transpose());
        hk = 0.5 * (h_next + h_next.transpose());
        if !scale.is_finite() {
            return None;
        }
        if change <= 1e-13 * scale {
            return Some(Riccati {
                p: hk,
                iterations: it,
            });
        }
    }
    None
}

/// ‖AᵀPA − P − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q‖ / ‖P‖ (max norms): how well `p` solves the DARE.
pub fn dare_residual<const N: usize, const M: usize>(
    a: &Mat<N, N>,
    b: &Mat<N, M>,
    q: &Mat<N, N>,
    r: &Mat<M, M>,
    p: &Mat<N, N>,
) -> f64 {
    let s = (r + b.transpose() * p * b).try_inverse();
    let Some(s) = s else {
        return f64::INFINITY;
    };
    let res = a.transpose() * p * a - p - a.transpose() * p * b * s * b.transpose() * p * a + q;
    res.abs().max() / p.abs().max()
}

/// The designed gains of the LQG law at one hold posture (`Copy`, fixed size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqgDesign {
    /// One-sample state transition of the linearised plant.
    pub a: Mat<NX, NX>,
    /// Input matrix [per N m].
    pub b: Mat<NX, NU>,
    /// LQR gain K (τ = −K x).
    pub k: Mat<NU, NX>,
    /// Kalman gain L (current estimator).
    pub l: Mat<NX, NY>,
    /// The hold posture the model is linearised at [rad].
    pub hold: [f64; 2],
}

/// Measurement matrix C: y, q1, q2.
fn c_matrix() -> Mat<NY, NX> {
    let mut c = Mat::<NY, NX>::zeros();
    c[(0, 0)] = 1.0;
    c[(1, 1)] = 1.0;
    c[(2, 2)] = 1.0;
    c
}

impl LqgDesign {
    /// Designs the LQR and the Kalman filter for the plant (`a`, `b`) linearised at `hold`
    /// [rad], cost `w`, encoder quanta `dy` [m] and `dq` [rad] (measurement variance Δ²/12),
    /// sample period `dt` [s] and nominal base mass `m_yy` [kg]. `None` if a Riccati equation
    /// has no stabilising solution.
    pub fn new(
        a: Mat<NX, NX>,
        b: Mat<NX, NU>,
        hold: [f64; 2],
        w: &LqgWeights,
        quanta: (f64, f64),
        dt: f64,
        m_yy: f64,
    ) -> Option<Self> {
        let q = Mat::<NX, NX>::from_diagonal(&SVector::<f64, NX>::from([
            w.lqg_base,
            w.lqg_joint,
            w.lqg_joint,
            w.lqg_base_rate,
            w.lqg_joint * JOINT_RATE_WEIGHT,
            w.lqg_joint * JOINT_RATE_WEIGHT,
        ]));
        let r = Mat::<NU, NU>::identity() * w.lqg_torque;
        let p = dare(&a, &b, &q, &r)?.p;
        let k = (r + b.transpose() * p * b).try_inverse()? * b.transpose() * p * a;

        // Kalman: the dual DARE with (Aᵀ, Cᵀ), process noise W, measurement noise V.
        let c = c_matrix();
        let (dy, dq) = quanta;
        let v = Mat::<NY, NY>::from_diagonal(&SVector::<f64, NY>::from([
            dy * dy / 12.0,
            dq * dq / 12.0,
            dq * dq / 12.0,
        ]));
        let mut wn = b * b.transpose() * (TORQUE_NOISE * TORQUE_NOISE);
        // The base force enters the base rate over one sample as f·dt/M_yy.
        let fv = BASE_FORCE_NOISE * dt / m_yy;
        wn[(3, 3)] += fv * fv;
        // A floor keeps W positive definite (the doubling needs (A, W^½) stabilisable).
        for i in 0..NX {
            wn[(i, i)] += 1e-18;
        }
        let pk = dare(&a.transpose(), &c.transpose(), &wn, &v)?.p;
        let l = pk * c.transpose() * (c * pk * c.transpose() + v).try_inverse()?;
        Some(Self { a, b, k, l, hold })
    }

    /// The model's equilibrium: at rest at the hold posture.
    fn x_hold(&self) -> SVector<f64, NX> {
        SVector::<f64, NX>::from([0.0, self.hold[0], self.hold[1], 0.0, 0.0, 0.0])
    }
}

/// How many hold postures an [`LqgTable`] holds: the loop's start and the ends of the motions
/// (the cubic out and back, the circle).
pub const LQG_POSTURES: usize = 4;

/// Hold postures closer than this share a design [rad].
pub const POSTURE_TOLERANCE: f64 = 1e-6;

/// LQG designs per hold posture, built ahead of time above `control` (`Copy`, fixed size: the
/// loop looks a design up, it never designs). An entry whose design failed (no stabilising
/// Riccati solution) is kept as `None`, so it is not designed again.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LqgTable {
    entries: [Option<([f64; 2], Option<LqgDesign>)>; LQG_POSTURES],
}

impl LqgTable {
    fn slot(&self, hold: [f64; 2]) -> Option<&([f64; 2], Option<LqgDesign>)> {
        self.entries.iter().flatten().find(|(q, _)| {
            (q[0] - hold[0]).abs() <= POSTURE_TOLERANCE
                && (q[1] - hold[1]).abs() <= POSTURE_TOLERANCE
        })
    }

    /// Whether `hold` [rad] has an entry (a design, or a recorded failure).
    pub fn contains(&self, hold: [f64; 2]) -> bool {
        self.slot(hold).is_some()
    }

    /// The design for `hold` [rad]; `None` if there is no entry or its design failed.
    pub fn get(&self, hold: [f64; 2]) -> Option<LqgDesign> {
        self.slot(hold).and_then(|(_, d)| *d)
    }

    /// The design whose posture is nearest to `q` [rad] (Euclidean), among those that
    /// succeeded; `None` if there is none.
    pub fn nearest(&self, q: [f64; 2]) -> Option<LqgDesign> {
        let dist = |p: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
        self.entries
            .iter()
            .flatten()
            .filter_map(|(p, d)| d.map(|d| (dist(*p), d)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, d)| d)
    }

    /// Records `design` for `hold` [rad] (replacing an entry for the same posture). Returns
    /// `false` when the table is full.
    pub fn insert(&mut self, hold: [f64; 2], design: Option<LqgDesign>) -> bool {
        let same = |e: &Option<([f64; 2], Option<LqgDesign>)>| {
            e.is_some_and(|(q, _)| {
                (q[0] - hold[0]).abs() <= POSTURE_TOLERANCE
                    && (q[1] - hold[1]).abs() <= POSTURE_TOLERANCE
            })
        };
        let i = self
            .entries
            .iter()
            .position(same)
            .or_else(|| self.entries.iter().position(Option::is_none));
        match i {
            Some(i) => {
                self.entries[i] = Some((hold, design));
                true
            }
            None => false,
        }
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.iter().flatten().count()
    }

    /// True when there is no entry.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The LQG law's running state: the estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqgState {
    /// The state estimate x̂ (y, q1, q2, ẏ, q̇1, q̇2).
    pub xhat: [f64; NX],
}

impl LqgState {
    /// At rest at `q` [rad].
    pub fn at_rest(q: [f64; 2]) -> Self {
        Self {
            xhat: [0.0, q[0], q[1], 0.0, 0.0, 0.0],
        }
    }

    /// One sample: measurement `z` (y, q1, q2), reference state `x_ref` (0, q_d, 0, q̇_d),
    /// feedforward torque `tau_ff` [N m], the torque applied over the last sample `tau_prev`
    /// [N m]; `truth` replaces the estimate in the feedback (`lqr_ideal`, not realisable).
    pub fn step(
        &mut self,
        d: &LqgDesign,
        z: [f64; NY],
        x_ref: [f64; NX],
        tau_ff: [f64; NU],
        tau_prev: [f64; NU],
        truth: Option<[f64; NX]>,
    ) -> [f64; NU] {
        let xh = d.x_hold();
        let prev = SVector::<f64, NX>::from(self.xhat);
        let u = SVector::<f64, NU>::from(tau_prev);
        let xbar = xh + d.a * (prev - xh) + d.b * u;
        let innov = SVector::<f64, NY>::from(z) - c_matrix() * xbar;
        let est = xbar + d.l * innov;
        self.xhat = est.into();
        let x = truth.map_or(est, SVector::<f64, NX>::from);
        let tau = SVector::<f64, NU>::from(tau_ff) - d.k * (x - SVector::<f64, NX>::from(x_ref));
        tau.into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lightly damped oscillator and a double integrator, sampled at 2 ms: the structure of
    /// the plant (base mode plus joints) without the plant.
    fn toy() -> (Mat<4, 4>, Mat<4, 2>) {
        let dt = 0.002;
        let (w, z) = (2.85, 0.05);
        let mut a = Mat::<4, 4>::identity();
        a[(0, 2)] = dt;
        a[(1, 3)] = dt;
        a[(2, 0)] = -w * w * dt;
        a[(2, 2)] = 1.0 - 2.0 * z * w * dt;
        let mut b = Mat::<4, 2>::zeros();
        b[(2, 0)] = -0.03 * dt;
        b[(3, 0)] = 35.0 * dt;
        b[(3, 1)] = 10.0 * dt;
        b[(2, 1)] = -0.01 * dt;
        (a, b)
    }

    #[test]
    fn doubling_solves_the_riccati_equation() {
        let (a, b) = toy();
        let q = Mat::<4, 4>::from_diagonal(&SVector::<f64, 4>::from([1e5, 1e4, 1e3, 1.0]));
        let r = Mat::<2, 2>::identity();
        let sol = dare(&a, &b, &q, &r).expect("converges");
        let res = dare_residual(&a, &b, &q, &r, &sol.p);
        assert!(res < 1e-9, "relative residual {res:e}");
        assert!(sol.iterations < 40, "{}", sol.iterations);
        // A wrong P has a large residual (the check can fail).
        assert!(dare_residual(&a, &b, &q, &r, &(sol.p * 1.01)) > 1e3 * res.max(1e-15));
        // The closed loop A − BK is stable.
        let k = (r + b.transpose() * sol.p * b).try_inverse().unwrap() * b.transpose() * sol.p * a;
        let acl = a - b * k;
        let rho = acl
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(rho < 1.0, "{rho}");
    }

    #[test]
    fn a_table_finds_a_design_by_posture_and_keeps_failures() {
        let mut t = LqgTable::default();
        assert!(t.is_empty() && !t.contains([0.0, 0.0]));
        let d = LqgDesign {
            a: Mat::identity(),
            b: Mat::zeros(),
            k: Mat::zeros(),
            l: Mat::zeros(),
            hold: [1.0, 1.0],
        };
        assert!(t.insert([1.0, 1.0], Some(d)));
        assert!(t.insert([0.0, 0.0], None));
        assert_eq!(t.get([1.0, 1.0 + 1e-9]), Some(d));
        assert!(t.contains([0.0, 0.0]) && t.get([0.0, 0.0]).is_none());
        assert!(!t.contains([0.5, 0.0]));
        // The nearest successful design: (1, 1) even nearer (0, 0), whose design failed.
        assert_eq!(t.nearest([0.1, 0.0]), Some(d));
        // Same posture: replaced, not added.
        assert!(t.insert([0.0, 0.0], Some(d)));
        assert_eq!(t.len(), 2);
        assert!(t.insert([2.0, 0.0], None) && t.insert([3.0, 0.0], None));
        assert!(!t.insert([4.0, 0.0], None), "full");
        assert_eq!(t.len(), LQG_POSTURES);
    }

    #[test]
    fn an_exact_estimate_stays_exact_and_regulates_to_the_reference() {
        let (a4, b4) = toy();
        // Embed the toy in the 6-state layout: (y, q1, q2, ẏ, q̇1, q̇2) with q2 a copy of q1.
        let mut a = Mat::<NX, NX>::identity();
        let idx = [0, 1, 3, 4];
        for (i, &ri) in idx.iter().enumerate() {
            for (j, &cj) in idx.iter().enumerate() {
                a[(ri, cj)] = a4[(i, j)];
            }
        }
        a[(2, 5)] = 0.002;
        let mut b = Mat::<NX, NU>::zeros();
        for (i, &ri) in idx.iter().enumerate() {
            b[(ri, 0)] = b4[(i, 0)];
            b[(ri, 1)] = b4[(i, 1)];
        }
        b[(5, 1)] = 0.002 * 200.0;
        let d = LqgDesign::new(
            a,
            b,
            [0.0, 0.0],
            &LqgWeights::default(),
            (1.57e-3, 1.6e-4),
            0.002,
            4.756,
        )
        .expect("designs");
        let mut s = LqgState::at_rest([0.0, 0.0]);
        // At rest at the reference with exact readings the torque is the feedforward.
        let tau = s.step(&d, [0.0; 3], [0.0; 6], [0.1, -0.2], [0.0; 2], None);
        approx::assert_abs_diff_eq!(tau[0], 0.1, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(tau[1], -0.2, epsilon = 1e-12);
        // A joint error pushes towards the reference.
        let mut s = LqgState::at_rest([0.0, 0.0]);
        let tau = s.step(
            &d,
            [0.0; 3],
            [0.0, 0.1, 0.0, 0.0, 0.0, 0.0],
            [0.0; 2],
            [0.0; 2],
            Some([0.0; 6]),
        );
        assert!(tau[0] > 0.0, "{tau:?}");
    }
}
