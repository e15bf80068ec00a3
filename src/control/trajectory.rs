//! Reference trajectories of spec §7: the paper's joint cubic and the R = 0.2 m tip circle
//! (with inverse kinematics), plus an optional cubic transfer so a motion can start from any
//! hold position.

use serde::{Deserialize, Serialize};

use crate::fmath;

/// Centre of the reference circle in the shoulder frame [m] (spec §7.2).
pub const CIRCLE_CENTRE: [f64; 2] = [0.30, 0.0];
/// Radius of the reference circle [m].
pub const CIRCLE_RADIUS: f64 = 0.2;
/// Duration of the circle [s].
pub const CIRCLE_DURATION: f64 = 5.0;
/// Duration of the paper's cubic [s].
pub const CUBIC_DURATION: f64 = 1.0;

/// Desired joint motion at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// Desired joint angles [rad].
    pub q: [f64; 2],
    /// Desired joint rates [rad/s].
    pub qd: [f64; 2],
    /// Desired joint accelerations [rad/s²].
    pub qdd: [f64; 2],
}

/// Which reference motion (the names the CLI and the API use).
/// (Its OpenAPI schema is derived here, like its serde names: a description of the data, no I/O.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryKind {
    /// Joint cubic (0,0) → (1,1) rad in 1 s (spec §7.1).
    Cubic,
    /// Tip circle R = 0.2 m, once clockwise in 5 s (spec §7.2).
    Circle,
}

/// A reference trajectory; time `t` [s] is measured from its start. Before 0 and after its
/// duration the first/last point is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trajectory {
    /// Hold the joints at `q` [rad].
    Hold {
        /// Held angles [rad].
        q: [f64; 2],
    },
    /// Joint-space cubic from `q0` to `qf` [rad] in `tf` [s].
    Cubic {
        /// Start [rad].
        q0: [f64; 2],
        /// End [rad].
        qf: [f64; 2],
        /// Duration [s].
        tf: f64,
    },
    /// Joint-space cubic from `q0` at velocity `v0` [rad/s] to rest at `qf` [rad] in `tf` [s]:
    /// the transfer of a motion started while another one moves, continuous in position and
    /// velocity with the reference it takes over from.
    Hermite {
        /// Start [rad].
        q0: [f64; 2],
        /// Start velocity [rad/s].
        v0: [f64; 2],
        /// End [rad].
        qf: [f64; 2],
        /// Duration [s].
        tf: f64,
    },
    /// Clockwise tip circle of spec §7.2 for links `l` = (l1, l2) [m].
    Circle {
        /// Link lengths used by the inverse kinematics [m].
        l: [f64; 2],
    },
}

fn blend(s: f64) -> (f64, f64, f64) {
    // 3s² − 2s³ and its first two derivatives with respect to s.
    let s = s.clamp(0.0, 1.0);
    (
        3.0 * s * s - 2.0 * s * s * s,
        6.0 * s - 6.0 * s * s,
        6.0 - 12.0 * s,
    )
}

impl Trajectory {
    /// The paper's cubic, (0,0) → (1,1) rad in 1 s.
    pub fn paper_cubic() -> Self {
        Self::Cubic {
            q0: [0.0, 0.0],
            qf: [1.0, 1.0],
            tf: CUBIC_DURATION,
        }
    }

    /// The spec's trajectory of `kind` for links (l1, l2) [m].
    pub fn of_kind(kind: TrajectoryKind, l: [f64; 2]) -> Self {
        match kind {
            TrajectoryKind::Cubic => Self::paper_cubic(),
            TrajectoryKind::Circle => Self::Circle { l },
        }
    }

    /// Duration of the moving part [s] (the metrics' t_m).
    pub fn duration(&self) -> f64 {
        match self {
            Self::Hold { .. } => 0.0,
            Self::Cubic { tf, .. } | Self::Hermite { tf, .. } => *tf,
            Self::Circle { .. } => CIRCLE_DURATION,
        }
    }

    /// The reference at time `t` [s] from the start.
    pub fn eval(&self, t: f64) -> Reference {
        match *self {
            Self::Hold { q } => Reference {
                q,
                ..Default::default()
            },
            Self::Cubic { q0, qf, tf } => {
                let moving = t > 0.0 && t < tf;
                let (p, v, a) = blend(t / tf);
                let mut r = Reference::default();
                for j in 0..2 {
                    let d = qf[j] - q0[j];
                    r.q[j] = q0[j] + d * p;
                    if moving {
                        r.qd[j] = d * v / tf;
                        r.qdd[j] = d * a / (tf * tf);
                    }
                }
                r
            }
            Self::Hermite { q0, v0, qf, tf } => {
                let mut r = Reference {
                    q: if t >= tf { qf } else { q0 },
                    ..Default::default()
                };
                if t > 0.0 && t < tf {
                    for j in 0..2 {
                        // q0 + v0 t + a2 t² + a3 t³ with q(tf) = qf, q̇(tf) = 0.
                        let d = qf[j] - q0[j];
                        let a2 = (3.0 * d - 2.0 * v0[j] * tf) / (tf * tf);
                        let a3 = (v0[j] * tf - 2.0 * d) / (tf * tf * tf);
                        r.q[j] = q0[j] + t * (v0[j] + t * (a2 + t * a3));
                        r.qd[j] = v0[j] + t * (2.0 * a2 + 3.0 * a3 * t);
                        r.qdd[j] = 2.0 * a2 + 6.0 * a3 * t;
                    }
                }
                r
            }
            Self::Circle { l } => circle(t, l),
        }
    }
}

/// Desired tip point, velocity and acceleration on the circle at `t` [s] (shoulder frame).
pub fn circle_tip(t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let tf = CIRCLE_DURATION;
    let moving = t > 0.0 && t < tf;
    let (p, v, a) = blend(t / tf);
    let two_pi = 2.0 * std::f64::consts::PI;
    let th = -two_pi * p;
    let (thd, thdd) = if moving {
        (-two_pi * v / tf, -two_pi * a / (tf * tf))
    } else {
        (0.0, 0.0)
    };
    let (s, c) = fmath::sin_cos(th);
    let r = CIRCLE_RADIUS;
    let pos = [CIRCLE_CENTRE[0] + r * c, CIRCLE_CENTRE[1] + r * s];
    let vel = [-r * thd * s, r * thd * c];
    let acc = [
        -r * thdd * s - r * thd * thd * c,
        r * thdd * c - r * thd * thd * s,
    ];
    (pos, vel, acc)
}

/// Elbow-positive inverse kinematics of the 2R arm: tip `p` [m] → q [rad].
pub fn inverse_kinematics(p: [f64; 2], l: [f64; 2]) -> [f64; 2] {
    let c2 = ((p[0] * p[0] + p[1] * p[1] - l[0] * l[0] - l[1] * l[1]) / (2.0 * l[0] * l[1]))
        .clamp(-1.0, 1.0);
    let q2 = fmath::acos(c2);
    let (s2, c2) = fmath::sin_cos(q2);
    let q1 = fmath::atan2(p[1], p[0]) - fmath::atan2(l[1] * s2, l[0] + l[1] * c2);
    [q1, q2]
}

/// Forward kinematics in the shoulder frame: q [rad] → tip [m].
pub fn forward_kinematics(q: [f64; 2], l: [f64; 2]) -> [f64; 2] {
    let (s1, c1) = fmath::sin_cos(q[0]);
    let (s12, c12) = fmath::sin_cos(q[0] + q[1]);
    [l[0] * c1 + l[1] * c12, l[0] * s1 + l[1] * s12]
}

fn circle(t: f64, l: [f64; 2]) -> Reference {
    let (p, pd, pdd) = circle_tip(t);
    let q = inverse_kinematics(p, l);
    let (s1, c1) = fmath::sin_cos(q[0]);
    let (s12, c12) = fmath::sin_cos(q[0] + q[1]);
    // J = [[−l1 s1 − l2 s12, −l2 s12], [l1 c1 + l2 c12, l2 c12]], det J = l1 l2 sin q2.
    let j = [
        [-l[0] * s1 - l[1] * s12, -l[1] * s12],
        [l[0] * c1 + l[1] * c12, l[1] * c12],
    ];
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let solve = |b: [f64; 2]| {
        [
            (j[1][1] * b[0] - j[0][1] * b[1]) / det,
            (-j[1][0] * b[0] + j[0][0] * b[1]) / det,
        ]
    };
    let qd = solve(pd);
    let w1 = qd[0];
    let w12 = qd[0] + qd[1];
    let jdot_qd = [
        -l[0] * c1 * w1 * w1 - l[1] * c12 * w12 * w12,
        -l[0] * s1 * w1 * w1 - l[1] * s12 * w12 * w12,
    ];
    let qdd = solve([pdd[0] - jdot_qd[0], pdd[1] - jdot_qd[1]]);
    Reference { q, qd, qdd }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn the_hermite_transfer_starts_at_its_velocity_and_ends_at_rest() {
        let h = Trajectory::Hermite {
            q0: [0.3, -0.2],
            v0: [1.2, -0.4],
            qf: [1.0, 1.0],
            tf: 1.5,
        };
        let e = 1e-6;
        let (a, b) = (h.eval(e), h.eval(1.5 - e));
        for j in 0..2 {
            assert_abs_diff_eq!(a.q[j], [0.3, -0.2][j], epsilon = 1e-5);
            assert_abs_diff_eq!(a.qd[j], [1.2, -0.4][j], epsilon = 1e-5);
            assert_abs_diff_eq!(b.q[j], 1.0, epsilon = 1e-9);
            assert_abs_diff_eq!(b.qd[j], 0.0, epsilon = 1e-5);
        }
        // Its velocity and acceleration are the derivatives of its position.
        for t in [0.2, 0.7, 1.3] {
            let (m, p, r) = (h.eval(t - e), h.eval(t + e), h.eval(t));
            for j in 0..2 {
                assert_abs_diff_eq!((p.q[j] - m.q[j]) / (2.0 * e), r.qd[j], epsilon = 1e-6);
                assert_abs_diff_eq!((p.qd[j] - m.qd[j]) / (2.0 * e), r.qdd[j], epsilon = 1e-5);
            }
        }
        assert_eq!(h.eval(2.0).q, [1.0, 1.0]);
        assert_eq!(h.eval(2.0).qd, [0.0, 0.0]);
    }

    const L: [f64; 2] = [0.285, 0.285];

    #[test]
    fn cubic_boundary_conditions() {
        let c = Trajectory::paper_cubic();
        let r0 = c.eval(0.0);
        assert_eq!(r0.q, [0.0, 0.0]);
        assert_eq!(r0.qd, [0.0, 0.0]);
        assert_eq!(r0.qdd, [0.0, 0.0]);
        let r1 = c.eval(1.0);
        assert_eq!(r1.q, [1.0, 1.0]);
        assert_eq!(r1.qd, [0.0, 0.0]);
        assert_eq!(r1.qdd, [0.0, 0.0]);
        let r = c.eval(0.002);
        assert_abs_diff_eq!(r.qdd[0], 5.976, epsilon = 1e-9);
        let mid = c.eval(0.5);
        assert_abs_diff_eq!(mid.q[0], 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(mid.qd[0], 1.5, epsilon = 1e-12);
        assert_abs_diff_eq!(c.eval(7.0).q[1], 1.0, epsilon = 0.0);
    }

    #[test]
    fn cubic_derivatives_are_consistent() {
        let c = Trajectory::paper_cubic();
        let h = 1e-6;
        for t in [0.1, 0.37, 0.8] {
            let (a, b, m) = (c.eval(t - h), c.eval(t + h), c.eval(t));
            assert_abs_diff_eq!((b.q[0] - a.q[0]) / (2.0 * h), m.qd[0], epsilon = 1e-6);
            assert_abs_diff_eq!((b.qd[0] - a.qd[0]) / (2.0 * h), m.qdd[0], epsilon = 1e-5);
        }
    }

    #[test]
    fn circle_ik_round_trip() {
        for k in 0..=100 {
            let t = 5.0 * k as f64 / 100.0;
            let r = circle(t, L);
            let (p, ..) = circle_tip(t);
            let fk = forward_kinematics(r.q, L);
            assert_abs_diff_eq!(fk[0], p[0], epsilon = 1e-12);
            assert_abs_diff_eq!(fk[1], p[1], epsilon = 1e-12);
            assert!(r.q[1] > 0.0 && r.q[1] < std::f64::consts::PI);
        }
    }

    #[test]
    fn circle_joint_ranges_match_spec() {
        let r0 = circle(0.0, L);
        assert_abs_diff_eq!(r0.q[0], -0.5008, epsilon = 1e-4);
        assert_abs_diff_eq!(r0.q[1], 1.0016, epsilon = 1e-4);
        let (mut q1min, mut q1max, mut q2min, mut q2max) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for k in 0..=5000 {
            let r = circle(k as f64 * 0.001, L);
            q1min = q1min.min(r.q[0]);
            q1max = q1max.max(r.q[0]);
            q2min = q2min.min(r.q[1]);
            q2max = q2max.max(r.q[1]);
        }
        assert_abs_diff_eq!(q1min, -1.954, epsilon = 2e-3);
        assert_abs_diff_eq!(q1max, -0.287, epsilon = 2e-3);
        assert_abs_diff_eq!(q2min, 1.002, epsilon = 2e-3);
        assert_abs_diff_eq!(q2max, 2.789, epsilon = 2e-3);
    }

    #[test]
    fn circle_rates_are_consistent_with_positions() {
        let h = 1e-6;
        for t in [0.7, 2.5, 4.1] {
            let (a, b, m) = (circle(t - h, L), circle(t + h, L), circle(t, L));
            for j in 0..2 {
                assert_abs_diff_eq!((b.q[j] - a.q[j]) / (2.0 * h), m.qd[j], epsilon = 1e-5);
                assert_abs_diff_eq!((b.qd[j] - a.qd[j]) / (2.0 * h), m.qdd[j], epsilon = 1e-3);
            }
        }
    }
}
