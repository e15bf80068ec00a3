//! The linear model of the sampled closed loop about a hold posture: the Jacobian of the real
//! 2 ms [`ClosedLoop::tick`] (RK4 with all substeps, difference operators, every filter state,
//! the torque memory, the controller in every option), taken by central differences so the
//! analysis can never drift from the simulation. Encoders unquantised, Coulomb friction left
//! out (its tanh is not smooth at the amplitudes of interest); viscous friction stays.

use nalgebra::DMatrix;

use crate::closed_loop::{ClosedLoop, LoopConfig, StateVar};
use crate::control::Gains;
use crate::settings::Settings;

/// What the linear model leaves out, for every report that uses it.
pub const ASSUMPTIONS: &str = "linearised about the hold posture (arm at rest at q_d = q, base at rest); \
encoders unquantised; Coulomb friction omitted (its tanh is not smooth at small amplitudes), viscous friction kept";

/// x_{k+1} = (A₀ + Kbd·B) x_k: the loop about one hold posture, affine in Kbd (Kbd enters the
/// law as a factor of the filtered base velocity, which is zero at the equilibrium).
#[derive(Debug, Clone)]
pub struct LinearLoop {
    /// One-tick state transition at Kbd = 0.
    pub a0: DMatrix<f64>,
    /// ∂A/∂Kbd [s].
    pub b: DMatrix<f64>,
    /// What each state is.
    pub vars: Vec<StateVar>,
}

impl LinearLoop {
    /// Linearises the loop of `settings` (validated) about the hold posture `q` [rad].
    pub fn at(settings: &Settings, q: [f64; 2]) -> Self {
        let cl = ClosedLoop::holding(linear_config(settings), q);
        let gains = settings.gains();
        let vars = cl.state_vars();
        let a0 = jacobian(&cl, &Gains { kbd: 0.0, ..gains }, |_| true);
        // Kbd multiplies the filtered base velocity, which only the base's states feed (y_b,
        // ẏ_b, y_{k−1}, the base filter); every other column of ∂A/∂Kbd is zero, so only
        // these are differentiated again (`the_model_is_affine_in_kbd` checks the whole matrix).
        let feeds_kbd = |i: usize| {
            matches!(
                vars[i],
                StateVar::BasePosition
                    | StateVar::BaseVelocity
                    | StateVar::BaseHistory
                    | StateVar::BaseFilter
            )
        };
        let a1 = jacobian(&cl, &Gains { kbd: 1.0, ..gains }, feeds_kbd);
        let mut b = DMatrix::zeros(a0.nrows(), a0.ncols());
        for i in (0..a0.ncols()).filter(|i| feeds_kbd(*i)) {
            b.set_column(i, &(a1.column(i) - a0.column(i)));
        }
        Self { a0, b, vars }
    }

    /// The one-tick transition at `kbd` [1/s].
    pub fn matrix(&self, kbd: f64) -> DMatrix<f64> {
        &self.a0 + &self.b * kbd
    }

    /// True when Kbd changes nothing (damping off).
    pub fn kbd_inert(&self) -> bool {
        self.b.iter().all(|v| *v == 0.0)
    }
}

/// The loop the linear model is taken of: `settings`' loop with unquantised encoders and no
/// Coulomb friction.
pub fn linear_config(settings: &Settings) -> LoopConfig {
    let mut config = settings.loop_config();
    config.quantize = false;
    config.plant.coulomb_friction = [0.0; 2];
    config
}

/// Central-difference Jacobian of one tick of `cl` about its current state; only the columns
/// `column(i)` selects are computed (the others stay zero).
pub fn jacobian(cl: &ClosedLoop, gains: &Gains, column: impl Fn(usize) -> bool) -> DMatrix<f64> {
    let x0 = cl.export_state();
    let n = x0.len();
    let mut j = DMatrix::zeros(n, n);
    let mut x = x0.clone();
    for i in (0..n).filter(|i| column(*i)) {
        let h = 1e-6 * x0[i].abs().max(1.0);
        x[i] = x0[i] + h;
        let plus = step(cl, &x, gains);
        x[i] = x0[i] - h;
        let minus = step(cl, &x, gains);
        x[i] = x0[i];
        for r in 0..n {
            j[(r, i)] = (plus[r] - minus[r]) / (2.0 * h);
        }
    }
    j
}

/// One nonlinear tick of `cl` from state `x`.
pub fn step(cl: &ClosedLoop, x: &[f64], gains: &Gains) -> Vec<f64> {
    let mut c = *cl;
    c.import_state(x);
    c.tick(gains);
    c.export_state()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hold_is_an_equilibrium() {
        let s = Settings::default();
        let cl = ClosedLoop::holding(linear_config(&s), [1.0, 1.0]);
        let x0 = cl.export_state();
        let x1 = step(&cl, &x0, &s.gains());
        for (a, b) in x0.iter().zip(&x1) {
            assert!((a - b).abs() < 1e-15, "{x0:?} → {x1:?}");
        }
    }

    #[test]
    fn one_tick_matches_the_nonlinear_tick_for_small_perturbations() {
        for s in [
            Settings::default(),
            Settings::default()
                .with_number("kbd", 90.0)
                .unwrap()
                .with_number("filter_order", 5.0)
                .unwrap(),
        ] {
            let q = [0.4, 0.7];
            let lin = LinearLoop::at(&s, q);
            let cl = ClosedLoop::holding(linear_config(&s), q);
            let x0 = cl.export_state();
            let a = lin.matrix(s.gains().kbd);
            let mut dx = nalgebra::DVector::zeros(x0.len());
            for (i, v) in dx.iter_mut().enumerate() {
                // A mixed perturbation: every state moves, by up to 1e-5 of its unit.
                *v = 1e-5 * ((i as f64 * 1.7).sin() + 0.3);
            }
            let x: Vec<f64> = x0.iter().zip(dx.iter()).map(|(a, b)| a + b).collect();
            let next = step(&cl, &x, &s.gains());
            let predicted = &a * &dx;
            for r in 0..x0.len() {
                let actual = next[r] - x0[r];
                let scale = actual.abs().max(1e-6);
                assert!(
                    (actual - predicted[r]).abs() / scale < 1e-4,
                    "state {r} ({:?}): nonlinear {actual:e}, linear {:e}",
                    lin.vars[r],
                    predicted[r]
                );
            }
        }
    }

    #[test]
    fn the_model_is_affine_in_kbd() {
        let patch = |v| crate::settings::SettingsPatch::from_json(&v, None).unwrap();
        let d = Settings::default();
        for s in [
            d,
            d.patched(&patch(
                serde_json::json!({"h12_arg": "q", "damping_sign": "paper"}),
            ))
            .unwrap(),
            d.patched(&patch(serde_json::json!({"tde": "raw", "filter_order": 6})))
                .unwrap(),
        ] {
            let q = [1.0, 0.3];
            let lin = LinearLoop::at(&s, q);
            let cl = ClosedLoop::holding(linear_config(&s), q);
            let direct = jacobian(
                &cl,
                &Gains {
                    kbd: 77.0,
                    ..s.gains()
                },
                |_| true,
            );
            let diff = (direct - lin.matrix(77.0)).abs().max();
            assert!(diff < 1e-6, "{diff}");
        }
    }

    #[test]
    fn damping_off_makes_kbd_inert() {
        let s = Settings::default()
            .patched(
                &crate::settings::SettingsPatch::from_json(
                    &serde_json::json!({"damping": false}),
                    None,
                )
                .unwrap(),
            )
            .unwrap();
        assert!(LinearLoop::at(&s, [1.0, 1.0]).kbd_inert());
        assert!(!LinearLoop::at(&Settings::default(), [1.0, 1.0]).kbd_inert());
    }
}
