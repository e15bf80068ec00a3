//! Physical parameters of the compliant-base 2R arm (spec §2): their validation, and the
//! constants of M(q) derived from them (used by both the scalar and the batched integrator).

use thiserror::Error;

/// Nominal plant parameters, SI units. `Default` gives the spec §2 values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Link 1 length [m] (default: 0.285).
    pub l1: f64,
    /// Link 2 length [m] (default: 0.285).
    pub l2: f64,
    /// Link 1 lumped mass incl. the elbow motor [kg] (default: 0.60).
    pub m1: f64,
    /// Distance shoulder → link 1 centre of mass [m] (default: 0.11375).
    pub lc1: f64,
    /// Link 1 inertia about its centre of mass [kg m²] (default: 0.0025637).
    pub i1: f64,
    /// Link 2 mass [kg] (default: 0.156).
    pub m2: f64,
    /// Distance elbow → link 2 centre of mass [m] (default: 0.1425).
    pub lc2: f64,
    /// Link 2 inertia about its centre of mass [kg m²] (default: 0.0010559).
    pub i2: f64,
    /// Gear ratio [-] (default: 19.7).
    pub gear_ratio: f64,
    /// Rotor + pinion inertia, motor side [kg m²] (default: 2.0e-6).
    pub rotor_inertia: f64,
    /// Base carriage mass [kg] (default: 4.0).
    pub base_mass: f64,
    /// Base spring stiffness [N/m] (default: 38.67).
    pub base_stiffness: f64,
    /// Base viscous damping [N s/m] (default: 1.35).
    pub base_damping: f64,
    /// Joint viscous friction, joint side [N m s/rad] (default: (0.010, 0.005)).
    pub viscous_friction: [f64; 2],
    /// Joint Coulomb friction [N m] (default: (0.060, 0.040)).
    pub coulomb_friction: [f64; 2],
    /// tanh smoothing velocity of the Coulomb term [rad/s] (default: 0.02).
    pub coulomb_smoothing: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            l1: 0.285,
            l2: 0.285,
            m1: 0.60,
            lc1: 0.11375,
            i1: 0.0025637,
            m2: 0.156,
            lc2: 0.1425,
            i2: 0.0010559,
            gear_ratio: 19.7,
            rotor_inertia: 2.0e-6,
            base_mass: 4.0,
            base_stiffness: 38.67,
            base_damping: 1.35,
            viscous_friction: [0.010, 0.005],
            coulomb_friction: [0.060, 0.040],
            coulomb_smoothing: 0.02,
        }
    }
}

/// A parameter outside its physical range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{name} = {value} is outside the allowed range {allowed}")]
pub struct ParamError {
    /// Name of the offending parameter.
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
    /// Human-readable allowed range.
    pub allowed: &'static str,
}

impl PlantParams {
    /// The plant with every friction term multiplied by `scale` (a what-if knob).
    pub fn with_friction_scale(mut self, scale: f64) -> Self {
        for j in 0..2 {
            self.viscous_friction[j] *= scale;
            self.coulomb_friction[j] *= scale;
        }
        self
    }

    /// The plant with all dissipation removed (for energy-conservation checks).
    pub fn frictionless(mut self) -> Self {
        self.base_damping = 0.0;
        self.viscous_friction = [0.0; 2];
        self.coulomb_friction = [0.0; 2];
        self
    }

    /// Total mass moving along y, M_yy = m_b + m1 + m2 [kg].
    pub fn m_yy(&self) -> f64 {
        self.base_mass + self.m1 + self.m2
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("l1", self.l1),
            ("l2", self.l2),
            ("m1", self.m1),
            ("m2", self.m2),
            ("i1", self.i1),
            ("i2", self.i2),
            ("gear_ratio", self.gear_ratio),
            ("base_mass", self.base_mass),
            ("base_stiffness", self.base_stiffness),
            ("coulomb_smoothing", self.coulomb_smoothing),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError {
                    name,
                    value,
                    allowed: "finite and > 0",
                });
            }
        }
        let non_negative = [
            ("lc1", self.lc1),
            ("lc2", self.lc2),
            ("rotor_inertia", self.rotor_inertia),
            ("base_damping", self.base_damping),
            ("viscous_friction[0]", self.viscous_friction[0]),
            ("viscous_friction[1]", self.viscous_friction[1]),
            ("coulomb_friction[0]", self.coulomb_friction[0]),
            ("coulomb_friction[1]", self.coulomb_friction[1]),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamError {
                    name,
                    value,
                    allowed: "finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

/// The constants of M(q) derived from the parameters (the table at the top of `dynamics.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Derived {
    pub m_yy: f64,
    pub a1: f64,
    pub a2: f64,
    pub beta: f64,
    pub a11: f64,
    pub a12: f64,
    pub a22: f64,
}

impl Derived {
    pub fn of(p: &PlantParams) -> Self {
        let armature = p.gear_ratio * p.gear_ratio * p.rotor_inertia;
        Self {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_spec_constants() {
        let p = PlantParams::default();
        p.validate().unwrap();
        approx::assert_abs_diff_eq!(p.m_yy(), 4.756, epsilon = 1e-12);
    }

    #[test]
    fn rejects_nan_and_negative() {
        let p = PlantParams {
            base_stiffness: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "base_stiffness");
        let p = PlantParams {
            base_damping: -1.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "base_damping");
    }
}
