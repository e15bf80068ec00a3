//! Encoders, backward-difference velocity and second-difference acceleration (spec §5).
//! The sensors see only positions; everything else is differentiated from them.

/// Joint encoder quantum Δq = 2π / 39 400 [rad] (500 CPR × 4 × 19.7).
pub const JOINT_QUANTUM: f64 = 2.0 * std::f64::consts::PI / 39_400.0;
/// Base encoder quantum Δy = 0.25 m · 2π / 1000 [m].
pub const BASE_QUANTUM: f64 = 0.25 * 2.0 * std::f64::consts::PI / 1000.0;

/// What the controller reads at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Measured joint angles [rad].
    pub q: [f64; 2],
    /// Backward-difference joint rates [rad/s] (unfiltered).
    pub qdot: [f64; 2],
    /// Second-difference joint accelerations [rad/s²] (raw, filtered by the controller).
    pub qddot_raw: [f64; 2],
    /// Measured base displacement [m].
    pub y: f64,
    /// Backward-difference base velocity [m/s] (raw, filtered by the controller).
    pub ydot_raw: f64,
}

/// Encoder model plus the history the differences need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    quantize: bool,
    q_prev: [[f64; 2]; 2],
    y_prev: f64,
}

fn quantise(x: f64, quantum: f64) -> f64 {
    quantum * (x / quantum + 0.5).floor()
}

impl Sensors {
    /// Sensors at rest: the history is filled with the first reading of `q` [rad], `y` [m].
    pub fn new(quantize: bool, q: [f64; 2], y: f64) -> Self {
        let mut s = Self {
            quantize,
            q_prev: [[0.0; 2]; 2],
            y_prev: 0.0,
        };
        let (qm, ym) = s.encode(q, y);
        s.q_prev = [qm, qm];
        s.y_prev = ym;
        s
    }

    /// Appends the difference history (q_{k−1}, q_{k−2}, y_{k−1}) to `out` (for
    /// linearisation; not for the loop).
    pub fn export_state(&self, out: &mut Vec<f64>) {
        out.extend(self.q_prev.iter().flatten());
        out.push(self.y_prev);
    }

    /// Reads the history back in [`Sensors::export_state`]'s order.
    pub fn import_state(&mut self, values: &mut impl Iterator<Item = f64>) {
        for q in self.q_prev.iter_mut().flatten() {
            *q = values.next().unwrap_or(0.0);
        }
        self.y_prev = values.next().unwrap_or(0.0);
    }

    /// Number of state variables in the history.
    pub const STATE_LEN: usize = 5;

    /// Switches quantisation on or off from the next read on (the history is kept).
    pub fn set_quantize(&mut self, on: bool) {
        self.quantize = on;
    }

    fn encode(&self, q: [f64; 2], y: f64) -> ([f64; 2], f64) {
        if self.quantize {
            (
                [quantise(q[0], JOINT_QUANTUM), quantise(q[1], JOINT_QUANTUM)],
                quantise(y, BASE_QUANTUM),
            )
        } else {
            (q, y)
        }
    }

    /// Reads the encoders at the true `q` [rad], `y` [m]; `dt` [s] is the sample period.
    pub fn read(&mut self, q: [f64; 2], y: f64, dt: f64) -> Measurement {
        let (qm, ym) = self.encode(q, y);
        let [q1, q2] = self.q_prev; // q1 = q_{k−1}, q2 = q_{k−2}
        let mut m = Measurement {
            q: qm,
            y: ym,
            ydot_raw: (ym - self.y_prev) / dt,
            ..Default::default()
        };
        for j in 0..2 {
            m.qdot[j] = (qm[j] - q1[j]) / dt;
            m.qddot_raw[j] = (qm[j] - 2.0 * q1[j] + q2[j]) / (dt * dt);
        }
        self.q_prev = [qm, q1];
        self.y_prev = ym;
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn quanta_match_spec() {
        assert_abs_diff_eq!(JOINT_QUANTUM, 1.594717e-4, epsilon = 1e-9);
        assert_abs_diff_eq!(BASE_QUANTUM, 1.570796e-3, epsilon = 1e-9);
    }

    #[test]
    fn at_rest_reads_zero_rates() {
        let mut s = Sensors::new(true, [0.3, 1.0], 0.0);
        let m = s.read([0.3, 1.0], 0.0, 0.002);
        assert_eq!(m.qdot, [0.0, 0.0]);
        assert_eq!(m.qddot_raw, [0.0, 0.0]);
        assert_eq!(m.ydot_raw, 0.0);
    }

    #[test]
    fn differences_of_a_parabola() {
        let dt = 0.002;
        let mut s = Sensors::new(false, [0.0, 0.0], 0.0);
        let mut m = Measurement::default();
        for k in 1..=3 {
            let t = k as f64 * dt;
            m = s.read([t * t, -t], 0.5 * t, dt);
        }
        assert_abs_diff_eq!(m.qddot_raw[0], 2.0, epsilon = 1e-6);
        assert_abs_diff_eq!(m.qdot[1], -1.0, epsilon = 1e-9);
        assert_abs_diff_eq!(m.ydot_raw, 0.5, epsilon = 1e-9);
    }

    #[test]
    fn quantiser_rounds_to_nearest_count() {
        assert_eq!(quantise(0.6 * BASE_QUANTUM, BASE_QUANTUM), BASE_QUANTUM);
        assert_eq!(quantise(0.4 * BASE_QUANTUM, BASE_QUANTUM), 0.0);
        assert_eq!(quantise(-0.6 * BASE_QUANTUM, BASE_QUANTUM), -BASE_QUANTUM);
    }
}
