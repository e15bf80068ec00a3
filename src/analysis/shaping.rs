//! The mode an input shaper is designed for: the base mode of the nominal plant (the true-plant
//! what-ifs reset to nominal, since a controller designs from what it knows) under the
//! settings' own law and gains, linearised at a hold posture. The closed-loop layer below
//! never computes it (control stays pure); the experiment layer asks here.

use super::linear::LinearLoop;
use super::modes;
use crate::settings::Settings;
use crate::sim::PlantParams;

/// The base mode's damped frequency ω_d [rad/s] and damping ratio ζ of the nominal plant under
/// `settings` (validated) at the hold posture `q` [rad]; `None` if the loop has no oscillatory
/// base mode there (the eigenvalue iteration failed, or the mode is overdamped).
pub fn shaper_mode(settings: &Settings, q: [f64; 2]) -> Option<(f64, f64)> {
    let p = PlantParams::default();
    let nominal = Settings {
        base_stiffness: p.base_stiffness,
        base_mass: p.base_mass,
        base_damping: p.base_damping,
        friction_scale: 1.0,
        ..*settings
    };
    let lin = LinearLoop::at(&nominal, q);
    let gains = nominal.gains();
    let kbd = if gains.damping { gains.kbd } else { 0.0 };
    let modes = modes::modes(&lin.matrix(kbd), &lin.vars)?;
    let base = modes::base_mode(&modes)?;
    match (base.damped_freq_rad_s, base.zeta) {
        (Some(wd), Some(zeta)) if wd > 0.0 && zeta < 1.0 => Some((wd, zeta.max(0.0))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nominal_base_mode_ignores_the_true_plant_what_ifs() {
        let pd = Settings {
            gains: crate::control::Gains {
                damping: false,
                ..Default::default()
            },
            ..Default::default()
        };
        let (wd, zeta) = shaper_mode(&pd, [1.0, 1.0]).unwrap();
        // The base alone rings at √(k_b/m_yy) ≈ 2.85 rad/s; with the arm on PD, near that.
        assert!((2.0..4.0).contains(&wd), "{wd}");
        assert!((0.0..0.3).contains(&zeta), "{zeta}");
        let stiff = Settings {
            base_stiffness: 60.0,
            ..pd
        };
        assert_eq!(shaper_mode(&stiff, [1.0, 1.0]), Some((wd, zeta)));
        // Lew–Moon damps the same mode more.
        let (_, z_lm) = shaper_mode(&Settings::default(), [1.0, 1.0]).unwrap();
        assert!(z_lm > zeta, "{z_lm} vs {zeta}");
    }
}
