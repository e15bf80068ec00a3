//! The allowed range of every user-settable number, shared by the CLI, the HTTP API and the
//! dashboard (`GET /api/limits`), so the three can never disagree. Defaults are not here: they
//! are `Settings::default()`, built from the pure layers' own defaults.

use serde::Serialize;
use utoipa::ToSchema;

/// A closed numeric range with its unit and the dashboard's slider step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct Limit {
    /// Field name as the API spells it.
    pub name: &'static str,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Unit, SI.
    pub unit: &'static str,
    /// Slider step the dashboard uses.
    pub step: f64,
}

impl Limit {
    /// True if `v` is finite and inside the range.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite() && v >= self.min && v <= self.max
    }

    /// "min ≤ name ≤ max [unit]".
    pub fn allowed(&self) -> String {
        format!(
            "{} ≤ {} ≤ {} [{}]",
            fmt_num(self.min),
            self.name,
            fmt_num(self.max),
            self.unit
        )
    }

    /// Checks `v`; the error message names the field and the range.
    pub fn check(&self, v: f64) -> Result<f64, String> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(format!(
                "{} must be finite and within {}, got {}",
                self.name,
                self.allowed(),
                v
            ))
        }
    }
}

fn fmt_num(v: f64) -> String {
    format!("{v}")
}

macro_rules! limit {
    ($id:ident, $name:literal, $min:expr, $max:expr, $unit:literal, $step:expr) => {
        #[doc = concat!("Range of `", $name, "` [", $unit, "].")]
        pub const $id: Limit = Limit {
            name: $name,
            min: $min,
            max: $max,
            unit: $unit,
            step: $step,
        };
    };
}

limit!(KP, "kp", 0.0, 500.0, "N m/rad", 0.5);
limit!(KD, "kd", 0.0, 20.0, "N m s/rad", 0.01);
limit!(KBD, "kbd", 0.0, 1000.0, "1/s", 1.0);
limit!(FILTER_HZ, "filter_hz", 0.5, 100.0, "Hz", 0.1);
limit!(FILTER_ORDER, "filter_order", 1.0, 8.0, "-", 1.0);
limit!(MHAT, "mhat", 1e-4, 1.0, "kg m^2", 0.0005);
limit!(TORQUE_LIMIT, "torque_limit", 0.01, 50.0, "N m", 0.01);
limit!(BASE_STIFFNESS, "base_stiffness", 1.0, 10000.0, "N/m", 0.1);
limit!(BASE_MASS, "base_mass", 0.1, 100.0, "kg", 0.1);
limit!(BASE_DAMPING, "base_damping", 0.0, 1000.0, "N s/m", 0.01);
limit!(FRICTION_SCALE, "friction_scale", 0.0, 10.0, "-", 0.05);
limit!(SHAPER_WD, "shaper_wd", 0.1, 1000.0, "rad/s", 0.01);
limit!(SHAPER_ZETA, "shaper_zeta", 0.0, 0.99, "-", 0.001);
limit!(
    SETTLING_BAND_ABS_MM,
    "settling_band_abs_mm",
    0.001,
    500.0,
    "mm",
    0.1
);
limit!(LQG_BASE, "lqg_base", 0.0, 1e9, "1/m^2", 1.0);
limit!(LQG_BASE_RATE, "lqg_base_rate", 0.0, 1e9, "s^2/m^2", 1.0);
limit!(LQG_JOINT, "lqg_joint", 1e-3, 1e9, "1/rad^2", 1.0);
limit!(LQG_TORQUE, "lqg_torque", 1e-6, 1e6, "1/(N m)^2", 0.01);
limit!(SCHEDULE_MARGIN, "schedule_margin", 0.0, 0.95, "-", 0.01);
limit!(DURATION, "duration", 0.002, 3600.0, "s", 1.0);
limit!(IMPULSE, "impulse_ns", -5.0, 5.0, "N s", 0.01);
limit!(STEP_TICKS, "ticks", 1.0, 5000.0, "-", 1.0);
limit!(
    JOINT_ANGLE,
    "q",
    -std::f64::consts::PI,
    std::f64::consts::PI,
    "rad",
    0.001
);

/// The allowed posture, in words. The model has no joint stops (docs/model.md names none) and
/// its dynamics repeat every turn, so one turn, ±π, names every posture once; a wider range
/// would only add aliases (and `--start-q` motions that wind up a turn).
pub const POSTURE_ALLOWED: &str = "two angles q1,q2 in rad, each within ±π";

/// Checks a posture q = (q1, q2) [rad] (`--start-q`, `analyze --posture`, the API's
/// `posture`): both angles finite and within [`JOINT_ANGLE`]; the error names the angle.
pub fn check_posture(q: [f64; 2]) -> Result<[f64; 2], String> {
    match q.iter().position(|v| !JOINT_ANGLE.contains(*v)) {
        None => Ok(q),
        Some(j) => Err(format!(
            "q{} = {} is out of range; allowed: {POSTURE_ALLOWED}",
            j + 1,
            q[j]
        )),
    }
}

/// The paper's Kbd [1/s]: past this plant's stability limit (spec §10), kept as a reference.
pub const KBD_PAPER_LITERAL: f64 = 300.0;
/// Approximate Kbd stability limit of the nominal sampled loop at the end of the outbound
/// cubic [1/s] (spec §10; measured by `sweep`, it moves with posture, M̂, filter and plant).
pub const KBD_STABILITY_LIMIT_APPROX: f64 = 115.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_non_finite_and_out_of_range() {
        assert!(KBD.check(40.0).is_ok());
        assert!(KBD.check(f64::NAN).is_err());
        assert!(KBD.check(f64::INFINITY).is_err());
        assert!(KBD.check(-1.0).is_err());
        let msg = KBD.check(1e9).unwrap_err();
        assert!(msg.contains("kbd") && msg.contains("1000"), "{msg}");
    }

    #[test]
    fn a_posture_is_one_turn() {
        let pi = std::f64::consts::PI;
        assert_eq!(check_posture([pi, -pi]), Ok([pi, -pi]));
        assert!(check_posture([0.0, f64::NAN]).is_err());
        let msg = check_posture([1.0, 3.2]).unwrap_err();
        assert!(msg.contains("q2 = 3.2") && msg.contains("±π"), "{msg}");
    }
}
