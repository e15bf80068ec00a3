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
//! when c_b = b_v = τ_c = 0 and τ = 0. The 3×3 system is solved in closed form (cofactors of
//! the symmetric M, one division); the evaluation itself lives in `batch.rs`, written once for
//! `L` lanes, and [`Plant`] is its one-lane case.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::batch::{PlantBatch, StateBatch};
use super::params::{Derived, PlantParams};
use crate::fmath::{sin_cos, tanh};

/// The sines and cosines of q1, q2 and q1 + q2 that M(q) and h share; q1 + q2 from the
/// angle-sum identities (two `sin_cos` instead of three).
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
        let (s1, c1) = sin_cos(q[0]);
        let (s2, c2) = sin_cos(q[1]);
        Self {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 + c1 * s2,
            c12: c1 * c2 - s1 * s2,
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

/// The plant model with its derived constants; `step` advances a [`PlantState`]. The
/// integration is the one-lane case of [`PlantBatch`], so a scalar run and a lane of a batched
/// run are bit-identical.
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
    lane: PlantBatch<1>,
}

fn one_lane(s: &PlantState) -> StateBatch<1> {
    StateBatch {
        x: [[s.x[0]], [s.x[1]], [s.x[2]]],
        v: [[s.v[0]], [s.v[1]], [s.v[2]]],
    }
}

fn from_lane(b: &StateBatch<1>) -> PlantState {
    PlantState {
        x: Vector3::new(b.x[0][0], b.x[1][0], b.x[2][0]),
        v: Vector3::new(b.v[0][0], b.v[1][0], b.v[2][0]),
    }
}

impl Plant {
    /// Builds the model; the caller validates `params` first ([`PlantParams::validate`]).
    pub fn new(params: PlantParams) -> Self {
        let d = Derived::of(&params);
        Self {
            params,
            m_yy: d.m_yy,
            a1: d.a1,
            a2: d.a2,
            beta: d.beta,
            a11: d.a11,
            a12: d.a12,
            a22: d.a22,
            lane: PlantBatch::new(&[params]),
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
            + p.coulomb_friction[0] * tanh(q1d / p.coulomb_smoothing);
        let h2 = self.beta * t.s2 * q1d * q1d
            + p.viscous_friction[1] * q2d
            + p.coulomb_friction[1] * tanh(q2d / p.coulomb_smoothing);
        Vector3::new(hy, h1, h2)
    }

    /// Generalised accelerations Ẍ = M⁻¹([0, τ] − h) (closed-form symmetric 3×3 solve).
    pub fn acceleration(&self, s: &PlantState, tau: [f64; 2]) -> Vector3<f64> {
        let b = one_lane(s);
        let a = self.lane.acceleration(&b.x, &b.v, &[[tau[0]], [tau[1]]]);
        Vector3::new(a[0][0], a[1][0], a[2][0])
    }

    /// Total mechanical energy ½ ẊᵀMẊ + ½ k_b y² [J].
    pub fn energy(&self, s: &PlantState) -> f64 {
        let m = self.mass_matrix(s.q());
        0.5 * s.v.dot(&(m * s.v)) + 0.5 * self.params.base_stiffness * s.x[0] * s.x[0]
    }

    /// One classical RK4 step of length `h` [s] with the torque `tau` [N m] held constant.
    pub fn rk4(&self, s: &PlantState, tau: [f64; 2], h: f64) -> PlantState {
        let mut b = one_lane(s);
        self.lane.rk4(&mut b, &[[tau[0]], [tau[1]]], h);
        from_lane(&b)
    }

    /// Advances one controller sample of `dt` [s] with a zero-order-hold torque, in
    /// [`SUBSTEPS`](crate::sim::SUBSTEPS) RK4 substeps.
    pub fn step(&self, s: &PlantState, tau: [f64; 2], dt: f64) -> PlantState {
        let mut b = one_lane(s);
        self.lane.step(&mut b, &[[tau[0]], [tau[1]]], dt);
        from_lane(&b)
    }

    /// World-frame tip position (tip_x, tip_y) [m] for the state `s` (spec §1).
    pub fn tip(&self, s: &PlantState) -> [f64; 2] {
        let p = &self.params;
        let (s1, c1) = sin_cos(s.x[1]);
        let (s12, c12) = sin_cos(s.x[1] + s.x[2]);
        [p.l1 * c1 + p.l2 * c12, s.x[0] + p.l1 * s1 + p.l2 * s12]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SUBSTEPS;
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

    /// The evaluation as it was before the angle-sum identities and the cofactor solve
    /// (three `sin_cos`, nalgebra's generic inverse), kept to check the faster one against.
    fn old_acceleration(p: &Plant, s: &PlantState, tau: [f64; 2]) -> Vector3<f64> {
        let (q1, q2) = (s.x[1], s.x[2]);
        let (s1, c1) = q1.sin_cos();
        let (s2, c2) = q2.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        let my1 = p.a1 * c1 + p.a2 * c12;
        let my2 = p.a2 * c12;
        let m11 = p.a11 + 2.0 * p.beta * c2;
        let m12 = p.a12 + p.beta * c2;
        let m = Matrix3::new(p.m_yy, my1, my2, my1, m11, m12, my2, m12, p.a22);
        let pp = &p.params;
        let (y, yd, q1d, q2d) = (s.x[0], s.v[0], s.v[1], s.v[2]);
        let w12 = q1d + q2d;
        let hy = -p.a1 * s1 * q1d * q1d - p.a2 * s12 * w12 * w12
            + pp.base_stiffness * y
            + pp.base_damping * yd;
        let h1 = -p.beta * s2 * (2.0 * q1d * q2d + q2d * q2d)
            + pp.viscous_friction[0] * q1d
            + pp.coulomb_friction[0] * (q1d / pp.coulomb_smoothing).tanh();
        let h2 = p.beta * s2 * q1d * q1d
            + pp.viscous_friction[1] * q2d
            + pp.coulomb_friction[1] * (q2d / pp.coulomb_smoothing).tanh();
        let rhs = Vector3::new(0.0, tau[0], tau[1]) - Vector3::new(hy, h1, h2);
        m.try_inverse().unwrap() * rhs
    }

    fn old_rk4(p: &Plant, s: &PlantState, tau: [f64; 2], h: f64) -> PlantState {
        let deriv = |st: &PlantState| (st.v, old_acceleration(p, st, tau));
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

    /// States over the workspace, slow and fast, on and off the Coulomb smoothing band.
    fn test_states() -> Vec<PlantState> {
        let mut out = Vec::new();
        for (i, q1) in [-2.9, -1.0, 0.0, 0.4, 1.0, 2.2].into_iter().enumerate() {
            for (j, q2) in [-3.0, -0.7, 0.0, 0.9, 1.0, 2.8].into_iter().enumerate() {
                let k = (i * 6 + j) as f64;
                out.push(PlantState {
                    x: Vector3::new(0.02 * (k * 0.37).sin(), q1, q2),
                    v: Vector3::new(
                        0.1 * (k * 0.7).cos(),
                        [0.0, 0.005, -0.03, 1.5, -8.0, 40.0][j],
                        [0.0, -0.01, 0.02, -2.0, 6.0, -60.0][i],
                    ),
                });
            }
        }
        out
    }

    #[test]
    fn faster_evaluation_agrees_with_the_old_one() {
        let p = Plant::new(PlantParams::default());
        for s in test_states() {
            for tau in [[0.0, 0.0], [0.3, -0.1], [-4.0, 2.5]] {
                let a = p.acceleration(&s, tau);
                let b = old_acceleration(&p, &s, tau);
                let scale = b.amax().max(1.0);
                assert!((a - b).amax() < 1e-12 * scale, "{s:?} {tau:?}: {a} vs {b}");
                let h = 0.002 / SUBSTEPS as f64;
                let (n, o) = (p.rk4(&s, tau, h), old_rk4(&p, &s, tau, h));
                assert!((n.x - o.x).amax() < 1e-12, "{s:?}: {n:?} vs {o:?}");
                assert!((n.v - o.v).amax() < 1e-12 * n.v.amax().max(1.0));
                // A whole sample: `step`'s later substeps move the first one's sines and
                // cosines instead of calling `sin_cos` again.
                let n = p.step(&s, tau, 0.002);
                let o = (0..SUBSTEPS).fold(s, |st, _| old_rk4(&p, &st, tau, h));
                assert!((n.x - o.x).amax() < 1e-11, "{s:?}: {n:?} vs {o:?}");
                assert!((n.v - o.v).amax() < 1e-11 * n.v.amax().max(1.0));
            }
        }
    }

    #[test]
    fn evaluation_is_deterministic() {
        let p = Plant::new(PlantParams::default());
        let s = test_states()[17];
        let a = p.step(&s, [0.2, -0.1], 0.002);
        for _ in 0..3 {
            assert_eq!(p.step(&s, [0.2, -0.1], 0.002), a);
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn a_batch_lane_is_bit_identical_to_the_scalar_plant() {
        // Four different plants, four different states, one batch; the velocities as given,
        // then near rest (every lane's tanh in the table's first rows), then mixed (one lane not).
        let params: [PlantParams; 4] = std::array::from_fn(|l| PlantParams {
            base_stiffness: 30.0 + 5.0 * l as f64,
            base_mass: 3.0 + 0.5 * l as f64,
            ..PlantParams::default().with_friction_scale(0.5 + 0.4 * l as f64)
        });
        let batch = PlantBatch::new(&params);
        let taus = [[0.3, -0.2], [1.0, 0.0], [-2.0, 0.5], [0.0, 0.01]];
        let tau_b = [
            std::array::from_fn(|l| taus[l][0]),
            std::array::from_fn(|l| taus[l][1]),
        ];
        let small = [
            [0.0, 3e-3, -2e-3],
            [0.0, -1e-3, 4e-3],
            [0.0, 0.0, 1e-3],
            [0.0, 2e-3, 0.0],
        ];
        for case in 0..3 {
            let states: [PlantState; 4] = std::array::from_fn(|l| {
                let mut s = test_states()[5 * l + 3];
                if case == 1 || (case == 2 && l != 2) {
                    // |q̇/v_s| ≤ 0.2 with v_s = 0.02 rad/s, and torques that hold the arm.
                    s.v = small[l].into();
                }
                s
            });
            let taus = if case == 0 { taus } else { [[0.0; 2]; 4] };
            let tau_b = if case == 0 { tau_b } else { [[0.0; 4]; 2] };
            let mut b = StateBatch::<4>::default();
            for l in 0..4 {
                for i in 0..3 {
                    b.x[i][l] = states[l].x[i];
                    b.v[i][l] = states[l].v[i];
                }
            }
            for _ in 0..50 {
                batch.step(&mut b, &tau_b, 0.002);
            }
            for l in 0..4 {
                let p = Plant::new(params[l]);
                let mut s = states[l];
                for _ in 0..50 {
                    s = p.step(&s, taus[l], 0.002);
                }
                for i in 0..3 {
                    assert_eq!(
                        b.x[i][l].to_bits(),
                        s.x[i].to_bits(),
                        "case {case} lane {l} x{i}"
                    );
                    assert_eq!(
                        b.v[i][l].to_bits(),
                        s.v[i].to_bits(),
                        "case {case} lane {l} v{i}"
                    );
                }
            }
        }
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
