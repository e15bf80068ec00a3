//! Equations of motion of the compliant-base 2R arm and their RK4 integration (spec §3–4).
//!
//! Generalised coordinates X = (y, q1, q2); the arm moves in the horizontal plane, so gravity
//! does no work.
//!
//! ```text
//! M(q) Ẍ + h(q, Ẋ, y, ẏ) = [0, τ1, τ2]ᵀ
//!
//! M_yy = m_b + m1 + m2            a1 = m1 lc1 + m2 l1      a2 = m2 lc2      β = m2 l1 lc2
//! A11 = I1 + m1 lc1² + I2 + m2 (l1² + lc2²) + n² Jr
//! A12 = I2 + m2 lc2²              A22 = I2 + m2 lc2² + n² Jr
//!
//! M_y1 = a1 cos q1 + a2 cos(q1+q2)    M_y2 = a2 cos(q1+q2)
//! M_11 = A11 + 2β cos q2              M_12 = A12 + β cos q2        M_22 = A22
//!
//! h_y = −a1 sin q1 q̇1² − a2 sin(q1+q2) (q̇1+q̇2)² + k_b y + c_b ẏ
//! h_1 = −β sin q2 (2 q̇1 q̇2 + q̇2²) + b_v1 q̇1 + τ_c1 tanh(q̇1/v_s)
//! h_2 =  β sin q2 q̇1²             + b_v2 q̇2 + τ_c2 tanh(q̇2/v_s)
//! ```
//! Rotors are armature (n²Jr on the diagonal only). Energy E = ½ ẊᵀMẊ + ½ k_b y² is conserved
//! when c_b = b_v = τ_c = 0 and τ = 0. The 3×3 system is solved with nalgebra's closed-form
//! (stack-only) inverse.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::params::PlantParams;

/// RK4 substeps per controller sample (spec §4: 10, i.e. h = 0.2 ms at 500 Hz).
pub const SUBSTEPS: usize = 10;

/// The sines and cosines of q1, q2 and q1 + q2 that M(q) and h share.
struct Trig {
    s1: f64,
    c1: f64,
    s2: f64,
    c2: f64,
    s12: f64,
    c12: f64,
}

impl Trig {
    fn new(q: [f64; 2]) -> Self {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        Self {
            s1,
            c1,
            s2,
            c2,
            s12,
            c12,
        }
    }
}

/// Continuous state of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Generalised positions (y [m], q1 [rad], q2 [rad]).
    pub x: Vector3<f64>,
    /// Generalised velocities (ẏ [m/s], q̇1 [rad/s], q̇2 [rad/s]).
    pub v: Vector3<f64>,
}

impl PlantState {
    /// At rest with the base at the spring's neutral position and the arm at `q` [rad].
    pub fn at_rest(q: [f64; 2]) -> Self {
        Self {
            x: Vector3::new(0.0, q[0], q[1]),
            v: Vector3::zeros(),
        }
    }

    /// Base displacement y [m].
    pub fn y(&self) -> f64 {
        self.x[0]
    }

    /// Joint angles [rad].
    pub fn q(&self) -> [f64; 2] {
        [self.x[1], self.x[2]]
    }

    /// Joint rates [rad/s].
    pub fn qdot(&self) -> [f64; 2] {
        [self.v[1], self.v[2]]
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.iter().chain(self.v.iter()).all(|c| c.is_finite())
    }
}

/// The plant model with its derived constants; `step` advances a [`PlantState`].
#[derive(Debug, Clone, Copy)]
pub struct Plant {
    params: PlantParams,
    m_yy: f64,
    a1: f64,
    a2: f64,
    beta: f64,
    a11: f64,
    a12: f64,
    a22: f64,
}

impl Plant {
    /// Builds the model; the caller validates `params` first ([`PlantParams::validate`]).
    pub fn new(params: PlantParams) -> Self {
        let p = params;
        let armature = p.gear_ratio * p.gear_ratio * p.rotor_inertia;
        Self {
            params,
            m_yy: p.m_yy(),
            a1: p.m1 * p.lc1 + p.m2 * p.l1,
            a2: p.m2 * p.lc2,
            beta: p.m2 * p.l1 * p.lc2,
            a11: p.i1
                + p.m1 * p.lc1 * p.lc1
                + p.i2
                + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2)
                + armature,
            a12: p.i2 + p.m2 * p.lc2 * p.lc2,
            a22: p.i2 + p.m2 * p.lc2 * p.lc2 + armature,
        }
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The coupling row M_br(q) = [M_y1, M_y2] [kg m].
    pub fn coupling_row(&self, q: [f64; 2]) -> Vector2<f64> {
        let t = Trig::new(q);
        Vector2::new(self.a1 * t.c1 + self.a2 * t.c12, self.a2 * t.c12)
    }

    /// Mass matrix M(q) (symmetric positive definite).
    pub fn mass_matrix(&self, q: [f64; 2]) -> Matrix3<f64> {
        self.mass_matrix_at(&Trig::new(q))
    }

    fn mass_matrix_at(&self, t: &Trig) -> Matrix3<f64> {
        let my1 = self.a1 * t.c1 + self.a2 * t.c12;
        let my2 = self.a2 * t.c12;
        let m11 = self.a11 + 2.0 * self.beta * t.c2;
        let m12 = self.a12 + self.beta * t.c2;
        Matrix3::new(
            self.m_yy, my1, my2, //
            my1, m11, m12, //
            my2, m12, self.a22,
        )
    }

    /// Bias vector h(q, Ẋ, y, ẏ): Coriolis/centrifugal, spring, damper and friction.
    pub fn bias(&self, s: &PlantState) -> Vector3<f64> {
        self.bias_at(s, &Trig::new(s.q()))
    }

    fn bias_at(&self, s: &PlantState, t: &Trig) -> Vector3<f64> {
        let p = &self.params;
        let (y, yd, q1d, q2d) = (s.x[0], s.v[0], s.v[1], s.v[2]);
        let w12 = q1d + q2d;
        let hy = -self.a1 * t.s1 * q1d * q1d - self.a2 * t.s12 * w12 * w12
            + p.base_stiffness * y
            + p.base_damping * yd;
        let h1 = -self.beta * t.s2 * (2.0 * q1d * q2d + q2d * q2d)
            + p.viscous_friction[0] * q1d
            + p.coulomb_friction[0] * (q1d / p.coulomb_smoothing).tanh();
        let h2 = self.beta * t.s2 * q1d * q1d
            + p.viscous_friction[1] * q2d
            + p.coulomb_friction[1] * (q2d / p.coulomb_smoothing).tanh();
        Vector3::new(hy, h1, h2)
    }

    /// Generalised accelerations Ẍ = M⁻¹([0, τ] − h).
    pub fn acceleration(&self, s: &PlantState, tau: [f64; 2]) -> Vector3<f64> {
        // One set of sines and cosines serves both M(q) and h.
        let t = Trig::new(s.q());
        let rhs = Vector3::new(0.0, tau[0], tau[1]) - self.bias_at(s, &t);
        // nalgebra inverts a 3×3 in closed form (cofactors, i.e. Cramer's rule): half the cost
        // of its generic Cholesky here, and M is well conditioned (SPD, κ < 100 on the workspace).
        match self.mass_matrix_at(&t).try_inverse() {
            Some(inv) => inv * rhs,
            // M is SPD for every finite q; a non-finite q makes the state non-finite, which the
            // closed loop reports as divergence.
            None => Vector3::repeat(f64::NAN),
        }
    }

    /// Total mechanical energy ½ ẊᵀMẊ + ½ k_b y² [J].
    pub fn energy(&self, s: &PlantState) -> f64 {
        let m = self.mass_matrix(s.q());
        0.5 * s.v.dot(&(m * s.v)) + 0.5 * self.params.base_stiffness * s.x[0] * s.x[0]
    }

    /// One classical RK4 step of length `h` [s] with the torque `tau` [N m] held constant.
    pub fn rk4(&self, s: &PlantState, tau: [f64; 2], h: f64) -> PlantState {
        let deriv = |st: &PlantState| (st.v, self.acceleration(st, tau));
        let shift = |dx: &Vector3<f64>, dv: &Vector3<f64>, f: f64| PlantState {
            x: s.x + dx * f,
            v: s.v + dv * f,
        };
        let (k1x, k1v) = deriv(s);
        let (k2x, k2v) = deriv(&shift(&k1x, &k1v, 0.5 * h));
        let (k3x, k3v) = deriv(&shift(&k2x, &k2v, 0.5 * h));
        let (k4x, k4v) = deriv(&shift(&k3x, &k3v, h));
        PlantState {
            x: s.x + (k1x + 2.0 * k2x + 2.0 * k3x + k4x) * (h / 6.0),
            v: s.v + (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * (h / 6.0),
        }
    }

    /// Advances one controller sample of `dt` [s] with a zero-order-hold torque, in
    /// [`SUBSTEPS`] RK4 substeps.
    pub fn step(&self, s: &PlantState, tau: [f64; 2], dt: f64) -> PlantState {
        let h = dt / SUBSTEPS as f64;
        let mut st = *s;
        for _ in 0..SUBSTEPS {
            st = self.rk4(&st, tau, h);
        }
        st
    }

    /// World-frame tip position (tip_x, tip_y) [m] for the state `s` (spec §1).
    pub fn tip(&self, s: &PlantState) -> [f64; 2] {
        let p = &self.params;
        let (q1, q2) = (s.x[1], s.x[2]);
        [
            p.l1 * q1.cos() + p.l2 * (q1 + q2).cos(),
            s.x[0] + p.l1 * q1.sin() + p.l2 * (q1 + q2).sin(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn plant() -> Plant {
        Plant::new(PlantParams::default())
    }

    #[test]
    fn derived_constants_match_spec() {
        let p = plant();
        assert_abs_diff_eq!(p.a1, 0.11271, epsilon = 1e-12);
        assert_abs_diff_eq!(p.a2, 0.02223, epsilon = 1e-12);
        assert_abs_diff_eq!(p.beta, 0.00633555, epsilon = 1e-12);
        assert_abs_diff_eq!(p.a11, 0.0279980925, epsilon = 1e-9);
        assert_abs_diff_eq!(p.a12, 0.004223675, epsilon = 1e-12);
        assert_abs_diff_eq!(p.a22, 0.004999855, epsilon = 1e-12);
        let br = p.coupling_row([0.0, 0.0]);
        assert_abs_diff_eq!(br[0], 0.1349, epsilon = 1e-4);
        assert_abs_diff_eq!(br[1], 0.0222, epsilon = 1e-4);
        // M11(q2 = π/2) equals the controller's M̂11.
        let m = p.mass_matrix([0.3, std::f64::consts::FRAC_PI_2]);
        assert_abs_diff_eq!(m[(1, 1)], 0.0280, epsilon = 1e-5);
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite_over_a_grid() {
        let p = plant();
        let n = 25;
        for i in 0..n {
            for j in 0..n {
                let q1 =
                    -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64;
                let q2 =
                    -std::f64::consts::PI + 2.0 * std::f64::consts::PI * j as f64 / (n - 1) as f64;
                let m = p.mass_matrix([q1, q2]);
                assert_eq!(m, m.transpose());
                let eig = m.symmetric_eigenvalues();
                assert!(eig.min() > 0.0, "M not PD at ({q1}, {q2}): {eig:?}");
            }
        }
    }

    #[test]
    fn energy_is_conserved_without_dissipation() {
        let p = Plant::new(PlantParams::default().frictionless());
        let mut s = PlantState {
            x: Vector3::new(0.01, 0.3, 1.0),
            v: Vector3::new(0.05, 2.0, -3.0),
        };
        let e0 = p.energy(&s);
        let dt = 0.002;
        for _ in 0..(20.0 / dt) as usize {
            s = p.step(&s, [0.0, 0.0], dt);
        }
        let drift = ((p.energy(&s) - e0) / e0).abs();
        assert!(drift < 1e-9, "relative energy drift {drift:e}");
    }

    #[test]
    fn base_alone_rings_at_sqrt_k_over_m() {
        // A stiff joint servo holds q ≈ const, so the spring carries the whole moving mass M_yy.
        let params = PlantParams::default().frictionless();
        let p = Plant::new(params);
        let mut s = PlantState {
            x: Vector3::new(0.01, 0.0, 0.0),
            v: Vector3::zeros(),
        };
        let dt = 0.002;
        let mut crossings = Vec::new();
        let mut t = 0.0;
        let mut prev = s.x[0];
        for _ in 0..5000 {
            let tau = [
                -300.0 * (s.x[1]) - 5.0 * s.v[1],
                -300.0 * (s.x[2]) - 2.0 * s.v[2],
            ];
            s = p.step(&s, tau, dt);
            t += dt;
            if prev < 0.0 && s.x[0] >= 0.0 {
                crossings.push(t - dt * s.x[0] / (s.x[0] - prev));
            }
            prev = s.x[0];
        }
        let period = (crossings.last().unwrap() - crossings[0]) / (crossings.len() - 1) as f64;
        let omega = 2.0 * std::f64::consts::PI / period;
        let expected = (params.base_stiffness / params.m_yy()).sqrt();
        assert_abs_diff_eq!(omega, expected, epsilon = 2e-3 * expected);
        assert_abs_diff_eq!(expected, 2.851, epsilon = 1e-3);
    }

    #[test]
    fn tip_matches_forward_kinematics() {
        let p = plant();
        let s = PlantState::at_rest([0.0, 0.0]);
        let tip = p.tip(&s);
        assert_abs_diff_eq!(tip[0], 0.57, epsilon = 1e-12);
        assert_abs_diff_eq!(tip[1], 0.0, epsilon = 1e-12);
    }
}
