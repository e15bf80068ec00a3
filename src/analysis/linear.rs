//! The linear model of the sampled closed loop about a hold posture: the Jacobian of the real
//! 2 ms [`ClosedLoop::tick`] (RK4 with all substeps, difference operators, every filter state,
//! the torque memory, the controller in every option), taken by central differences of its
//! two halves (the controller's per state, the plant's RK4 step per plant state and torque,
//! joined by the chain rule) so the analysis can never drift from the simulation. Encoders unquantised, Coulomb friction left
//! out (its tanh is not smooth at the amplitudes of interest); viscous friction stays.

use nalgebra::DMatrix;

use crate::closed_loop::{ClosedLoop, DT, LoopConfig, StateVar};
use crate::control::Gains;
use crate::settings::Settings;
use crate::sim::PlantState;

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
        let (a0, b) = Split::of(&cl, &gains)
            .and_then(|split| split.linearise(&cl, &gains, feeds_kbd))
            .unwrap_or_else(|| {
                let a0 = jacobian(&cl, &Gains { kbd: 0.0, ..gains }, |_| true);
                let a1 = jacobian(&cl, &Gains { kbd: 1.0, ..gains }, feeds_kbd);
                let mut b = DMatrix::zeros(a0.nrows(), a0.ncols());
                for i in (0..a0.ncols()).filter(|i| feeds_kbd(*i)) {
                    b.set_column(i, &(a1.column(i) - a0.column(i)));
                }
                (a0, b)
            });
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

/// The tick taken apart by the chain rule, as [`ClosedLoop::tick`] composes it: the
/// controller's half ([`ClosedLoop::control`]: sensors, filters, torque memory, the torque τ)
/// is cheap and is differenced per state; the plant's RK4 step P(s, τ) is the cost and is
/// differenced only over its 6 states and 2 torques, so a column is
/// [P_s e_i + P_τ ∂τ/∂x_i; ∂controller/∂x_i] — 16 plant steps instead of two per state.
struct Split {
    x0: Vec<f64>,
    /// ∂P/∂s, row-major [6][6].
    p_s: [[f64; 6]; 6],
    /// ∂P/∂τ [6][2].
    p_tau: [[f64; 2]; 6],
}

/// One state's central difference through the controller's half.
struct HalfColumn {
    /// ∂τ/∂x_i.
    dtau: [f64; 2],
    /// ∂(controller and sensor state after the half)/∂x_i (entries 0..6 unused).
    dctrl: Vec<f64>,
}

impl Split {
    /// `None` when the controller's half stops the loop at the equilibrium (then the whole
    /// tick is differenced instead).
    fn of(cl: &ClosedLoop, gains: &Gains) -> Option<Self> {
        let x0 = cl.export_state();
        let (_, tau0) = half(cl, &x0, gains)?;
        let s0 = *cl.state();
        let flat = |p: &PlantState| [p.x[0], p.x[1], p.x[2], p.v[0], p.v[1], p.v[2]];
        let step = |s: &PlantState, tau: [f64; 2]| flat(&cl.plant().step(s, tau, DT));
        let s0v = flat(&s0);
        let mut p_s = [[0.0; 6]; 6];
        for j in 0..6 {
            let h = 1e-6 * s0v[j].abs().max(1.0);
            let mut sp = s0;
            let mut sm = s0;
            if j < 3 {
                sp.x[j] += h;
                sm.x[j] -= h;
            } else {
                sp.v[j - 3] += h;
                sm.v[j - 3] -= h;
            }
            let (p, m) = (step(&sp, tau0), step(&sm, tau0));
            for r in 0..6 {
                p_s[r][j] = (p[r] - m[r]) / (2.0 * h);
            }
        }
        let mut p_tau = [[0.0; 2]; 6];
        for j in 0..2 {
            let h = 1e-6 * tau0[j].abs().max(1.0);
            let (mut tp, mut tm) = (tau0, tau0);
            tp[j] += h;
            tm[j] -= h;
            let (p, m) = (step(&s0, tp), step(&s0, tm));
            for r in 0..6 {
                p_tau[r][j] = (p[r] - m[r]) / (2.0 * h);
            }
        }
        Some(Self { x0, p_s, p_tau })
    }

    /// A₀ and ∂A/∂Kbd (only the columns `feeds_kbd` selects), or `None` if a perturbed
    /// controller half stops the loop.
    fn linearise(
        &self,
        cl: &ClosedLoop,
        gains: &Gains,
        feeds_kbd: impl Fn(usize) -> bool,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let g0 = Gains { kbd: 0.0, ..*gains };
        let g1 = Gains { kbd: 1.0, ..*gains };
        let n = self.x0.len();
        let mut a0 = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, n);
        for i in 0..n {
            let c0 = self.column(cl, &g0, i)?;
            for r in 0..n {
                a0[(r, i)] = self.tick_entry(r, i, &c0);
            }
            if feeds_kbd(i) {
                // ∂A/∂Kbd from the controller's half alone (the plant's part is P_τ ∂τ/∂x),
                // so nothing cancels.
                let c1 = self.column(cl, &g1, i)?;
                let dtau = [c1.dtau[0] - c0.dtau[0], c1.dtau[1] - c0.dtau[1]];
                for r in 0..6 {
                    b[(r, i)] = self.p_tau[r][0] * dtau[0] + self.p_tau[r][1] * dtau[1];
                }
                for r in 6..n {
                    b[(r, i)] = c1.dctrl[r] - c0.dctrl[r];
                }
            }
        }
        Some((a0, b))
    }

    /// State `i`'s central difference through the controller's half under `gains`.
    fn column(&self, cl: &ClosedLoop, gains: &Gains, i: usize) -> Option<HalfColumn> {
        let h = 1e-6 * self.x0[i].abs().max(1.0);
        let mut x = self.x0.clone();
        x[i] = self.x0[i] + h;
        let (plus, tp) = half(cl, &x, gains)?;
        x[i] = self.x0[i] - h;
        let (minus, tm) = half(cl, &x, gains)?;
        let d = |p: f64, m: f64| (p - m) / (2.0 * h);
        Some(HalfColumn {
            dtau: [d(tp[0], tm[0]), d(tp[1], tm[1])],
            dctrl: plus.iter().zip(&minus).map(|(p, m)| d(*p, *m)).collect(),
        })
    }

    /// Entry (r, i) of the one-tick transition from state i's controller half `c`.
    fn tick_entry(&self, r: usize, i: usize, c: &HalfColumn) -> f64 {
        if r < 6 {
            let direct = if i < 6 { self.p_s[r][i] } else { 0.0 };
            direct + self.p_tau[r][0] * c.dtau[0] + self.p_tau[r][1] * c.dtau[1]
        } else {
            c.dctrl[r]
        }
    }
}

/// The controller's half of one tick of `cl` from state `x`: the state after it (plant part
/// still the old one) and the torque, or `None` if the loop stops.
fn half(cl: &ClosedLoop, x: &[f64], gains: &Gains) -> Option<(Vec<f64>, [f64; 2])> {
    let mut c = *cl;
    c.import_state(x);
    let (_, tau) = c.control(gains);
    Some((c.export_state(), tau?))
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
    fn the_chain_rule_gives_the_whole_ticks_jacobian() {
        let patch = |v| crate::settings::SettingsPatch::from_json(&v, None).unwrap();
        let d = Settings::default();
        for s in [
            d,
            d.patched(&patch(serde_json::json!({"law": "lqg"})))
                .unwrap(),
            d.patched(&patch(serde_json::json!({"law": "lqr_ideal"})))
                .unwrap(),
            d.patched(&patch(serde_json::json!({"tde": "raw", "filter_order": 6})))
                .unwrap(),
        ] {
            let q = [0.4, 1.3];
            let lin = LinearLoop::at(&s, q);
            let cl = ClosedLoop::holding(linear_config(&s), q);
            for kbd in [0.0, 60.0] {
                let whole = jacobian(&cl, &Gains { kbd, ..s.gains() }, |_| true);
                let split = lin.matrix(kbd);
                for i in 0..whole.ncols() {
                    let scale = 1.0 + whole.column(i).amax();
                    let diff = (whole.column(i) - split.column(i)).amax();
                    assert!(
                        diff <= 1e-7 * scale,
                        "column {i} ({:?}): {diff:e}",
                        lin.vars[i]
                    );
                }
            }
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
