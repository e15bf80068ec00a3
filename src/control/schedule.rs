//! A Kbd schedule over the workspace (pure): a fixed grid of Kbd values over (q1, q2) and its
//! bilinear interpolation. The table is computed above `control` (from the linear stability
//! limit); the controller only looks it up, without allocating.

/// Grid nodes along q1.
pub const SCHEDULE_N1: usize = 13;
/// Grid nodes along q2.
pub const SCHEDULE_N2: usize = 15;
/// First q1 node [rad]; nodes are [`SCHEDULE_STEP`] apart (−0.5 … 2.5).
pub const SCHEDULE_Q1_MIN: f64 = -0.5;
/// First q2 node [rad] (−0.5 … 3.0).
pub const SCHEDULE_Q2_MIN: f64 = -0.5;
/// Spacing of the nodes [rad] (so (0, 0) and (1, 1) are nodes).
pub const SCHEDULE_STEP: f64 = 0.25;

/// Kbd [1/s] at the grid nodes, `kbd[i][j]` at q = (q1_min + i·step, q2_min + j·step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KbdSchedule {
    /// Node values [1/s].
    pub kbd: [[f64; SCHEDULE_N2]; SCHEDULE_N1],
}

impl KbdSchedule {
    /// The posture of node (i, j) [rad].
    pub fn node(i: usize, j: usize) -> [f64; 2] {
        [
            SCHEDULE_Q1_MIN + i as f64 * SCHEDULE_STEP,
            SCHEDULE_Q2_MIN + j as f64 * SCHEDULE_STEP,
        ]
    }

    /// Kbd at `q` [rad], bilinear between the nodes, clamped to the grid's edge outside it.
    pub fn at(&self, q: [f64; 2]) -> f64 {
        let locate = |x: f64, min: f64, n: usize| {
            let f = ((x - min) / SCHEDULE_STEP).clamp(0.0, (n - 1) as f64);
            let i = (f.floor() as usize).min(n - 2);
            (i, f - i as f64)
        };
        let (i, fi) = locate(q[0], SCHEDULE_Q1_MIN, SCHEDULE_N1);
        let (j, fj) = locate(q[1], SCHEDULE_Q2_MIN, SCHEDULE_N2);
        let k = &self.kbd;
        let lo = k[i][j] * (1.0 - fj) + k[i][j + 1] * fj;
        let hi = k[i + 1][j] * (1.0 - fj) + k[i + 1][j + 1] * fj;
        lo * (1.0 - fi) + hi * fi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_hits_nodes_and_is_linear_between() {
        let mut s = KbdSchedule {
            kbd: [[0.0; SCHEDULE_N2]; SCHEDULE_N1],
        };
        for i in 0..SCHEDULE_N1 {
            for j in 0..SCHEDULE_N2 {
                let q = KbdSchedule::node(i, j);
                s.kbd[i][j] = 10.0 + 3.0 * q[0] - 2.0 * q[1];
            }
        }
        assert_eq!(KbdSchedule::node(6, 6), [1.0, 1.0]);
        assert!((s.at([1.0, 1.0]) - 11.0).abs() < 1e-12);
        // A plane is reproduced exactly between nodes.
        assert!((s.at([0.33, 1.71]) - (10.0 + 0.99 - 3.42)).abs() < 1e-12);
        // Outside the grid: the edge value.
        assert!((s.at([-3.0, 1.0]) - s.at([-0.5, 1.0])).abs() < 1e-12);
    }
}
