//! The Lew & Moon (2001) active damping law (spec §6.2–6.4), one sample at a time.
//!
//! ```text
//! e      = q_d − q_meas,   ė = q̇_d − q̇_meas
//! u_fast = Kp e + Kd ė + M̂ q̈_d
//! u_slow = σ · H12⁺(q_d) · Kbd · ẏ_f                     ẏ_f = F[ẏ_raw]
//! tde = filtered (default):  N̂ = F[τ_prev − M̂ q̈_raw]
//! tde = raw (paper literal): N̂ = τ_prev − M̂ F[q̈_raw]
//! τ = N̂ + u_fast + u_slow          (optionally clipped to ±τ_max; τ_prev holds the clipped τ)
//!
//! H11 = 1/M_yy,  H12 = −H11 · M_br(q) · M̂⁻¹ = −(1/M_yy) [M_y1/M̂11, M_y2/M̂22]
//! H12⁺ = H12ᵀ / max(‖H12‖², ε²),  ε = 0.05 1/(kg m)
//! ```
//! σ = +1 (`damping_sign = flipped`, default) damps the base; the paper's σ = −1 removes
//! damping with this model. The controller knows only M̂ and the nominal M_yy, M_br(q).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::fmath;

use super::filter::{Butterworth, Iir, MAX_ORDER};
use super::lqg::{LqgDesign, LqgState, LqgWeights, NX};
use super::schedule::KbdSchedule;
use super::sensors::Measurement;
use super::trajectory::Reference;

/// Guard of the pseudo-inverse, ε [1/(kg m)] (spec §6.4).
pub const H12_EPSILON: f64 = 0.05;

/// Gains that may change every tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// Proportional gains [N m/rad] (default: (30, 30)).
    pub kp: [f64; 2],
    /// Derivative gains [N m s/rad] (default: (0.8, 0.6)).
    pub kd: [f64; 2],
    /// Base damping rate Kbd [1/s] (default: 40; the paper's 300 is past the stability limit).
    pub kbd: f64,
    /// Base damping on/off; off means u_slow = 0 whatever Kbd is (default: on).
    pub damping: bool,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            kp: [30.0, 30.0],
            kd: [0.8, 0.6],
            kbd: 40.0,
            damping: true,
        }
    }
}

/// How the time-delay estimate uses its filter (spec §6.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tde {
    /// N̂ = F[τ_prev − M̂ q̈_raw] (default, a disturbance-observer form; stable).
    Filtered,
    /// N̂ = τ_prev − M̂ F[q̈_raw] (paper literal; unstable with a 4 Hz filter).
    Raw,
}

/// Sign σ of the base damping term (spec §6.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DampingSign {
    /// σ = +1 (default): adds damping to the base.
    Flipped,
    /// σ = −1 (paper literal): removes damping with this model.
    Paper,
}

/// Which joint angles H12 is evaluated at (spec §6.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum H12Arg {
    /// Desired angles q_d (default: noise-free, checkable offline).
    Qd,
    /// Measured angles q (the paper's final law).
    Q,
}

/// Which control law computes the torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// The Lew & Moon law of spec §6.2 (default).
    LewMoon,
    /// LQR on a steady-state Kalman estimate from the encoders (`control::lqg`).
    Lqg,
    /// The same LQR fed the true state: a bound, not realisable.
    LqrIdeal,
    /// Lew & Moon with Kbd scheduled by posture: min(Kbd, (1 − margin) × the linear limit at
    /// q_d) from a [`KbdSchedule`].
    Scheduled,
}

/// Controller options; `Default` is the spec's default configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Time-delay estimate variant (default: filtered).
    pub tde: Tde,
    /// Sign of the damping term (default: flipped).
    pub damping_sign: DampingSign,
    /// Argument of H12 (default: q_d).
    pub h12_arg: H12Arg,
    /// Butterworth cutoff [Hz] of both filters (default: 4).
    pub filter_hz: f64,
    /// Butterworth order (default: 3).
    pub filter_order: usize,
    /// Estimated inertia diagonal M̂ [kg m²] (default: (0.028, 0.005)).
    pub mhat: [f64; 2],
    /// Optional symmetric torque limit τ_max [N m] (default: none).
    pub torque_limit: Option<f64>,
    /// The control law (default: lew_moon).
    pub law: Law,
    /// LQG cost weights (used by lqg and lqr_ideal).
    #[serde(flatten)]
    pub lqg: LqgWeights,
    /// Margin of the scheduled law below the linear Kbd limit, as a fraction [-] (default: 0.2).
    pub schedule_margin: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            tde: Tde::Filtered,
            damping_sign: DampingSign::Flipped,
            h12_arg: H12Arg::Qd,
            filter_hz: 4.0,
            filter_order: 3,
            mhat: [0.028, 0.005],
            torque_limit: None,
            law: Law::LewMoon,
            lqg: LqgWeights::default(),
            schedule_margin: 0.2,
        }
    }
}

/// The nominal model the controller knows (spec §6.4): M_yy and the coupling coefficients.
/// The closed-loop layer builds it from the nominal plant, never from a what-if plant: the
/// controller must not learn the true base mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerModel {
    /// Nominal moving mass along y, M_yy = m_b + m1 + m2 [kg] (nominal: 4.756).
    pub m_yy: f64,
    /// a1 = m1 lc1 + m2 l1 [kg m] (nominal: 0.11271).
    pub a1: f64,
    /// a2 = m2 lc2 [kg m] (nominal: 0.02223).
    pub a2: f64,
}

/// A controller option outside its allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value} is outside the allowed range {allowed}")]
pub struct ConfigError {
    /// Name of the offending field.
    pub field: &'static str,
    /// The rejected value.
    pub value: f64,
    /// The allowed range.
    pub allowed: &'static str,
}

impl ControllerConfig {
    /// Checks the options against the sampling rate `sample_hz`.
    pub fn validate(&self, sample_hz: f64) -> Result<(), ConfigError> {
        let nyquist_guard = 0.45 * sample_hz;
        if !(self.filter_hz.is_finite() && self.filter_hz > 0.0 && self.filter_hz < nyquist_guard) {
            return Err(ConfigError {
                field: "filter_hz",
                value: self.filter_hz,
                allowed: "0 < filter_hz < 0.45 × sample rate [Hz]",
            });
        }
        if !(1..=MAX_ORDER).contains(&self.filter_order) {
            return Err(ConfigError {
                field: "filter_order",
                value: self.filter_order as f64,
                allowed: "1 ≤ filter_order ≤ 8",
            });
        }
        for (j, m) in self.mhat.iter().enumerate() {
            if !(m.is_finite() && *m > 0.0) {
                return Err(ConfigError {
                    field: if j == 0 { "mhat[0]" } else { "mhat[1]" },
                    value: *m,
                    allowed: "finite and > 0 [kg m²]",
                });
            }
        }
        if let Some(t) = self.torque_limit
            && !(t.is_finite() && t > 0.0)
        {
            return Err(ConfigError {
                field: "torque_limit",
                value: t,
                allowed: "finite and > 0 [N m]",
            });
        }
        Ok(())
    }
}

/// What one controller sample produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Torque to apply over the next sample [N m].
    pub tau: [f64; 2],
    /// ‖H12‖ at the H12 argument [1/(kg m)]; the guard acts below [`H12_EPSILON`].
    pub sigma_h12: f64,
    /// True when the torque limit clipped either joint.
    pub clipped: bool,
}

/// What the layer above gives the laws besides the measurement: the reference's feedforward
/// torque and, for `lqr_ideal` only, the true state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawInput {
    /// Feedforward torque of the reference for the LQG laws [N m].
    pub tau_ff: [f64; 2],
    /// The true plant state (y, q1, q2, ẏ, q̇1, q̇2) — `lqr_ideal` only (not realisable).
    pub truth: Option<[f64; NX]>,
}

/// The controller with its filter states and the one-sample torque memory.
#[derive(Debug, Clone, Copy)]
pub struct Controller {
    config: ControllerConfig,
    model: ControllerModel,
    tde_filter: [Iir; 2],
    base_filter: Iir,
    tau_prev: [f64; 2],
    lqg: Option<LqgDesign>,
    lqg_state: LqgState,
    schedule: Option<KbdSchedule>,
}

impl Controller {
    /// A controller at rest for sampling period `dt` [s]; `config` must be validated.
    pub fn new(config: ControllerConfig, model: ControllerModel, dt: f64) -> Self {
        let coeffs = Butterworth::lowpass(config.filter_order, config.filter_hz, 1.0 / dt);
        Self {
            config,
            model,
            tde_filter: [Iir::new(coeffs); 2],
            base_filter: Iir::new(coeffs),
            tau_prev: [0.0; 2],
            lqg: None,
            lqg_state: LqgState::at_rest([0.0; 2]),
            schedule: None,
        }
    }

    /// Installs the LQG design (lqg, lqr_ideal); without one those laws fall back to Lew & Moon.
    pub fn set_lqg(&mut self, design: Option<LqgDesign>) {
        self.lqg = design;
    }

    /// The installed LQG design.
    pub fn lqg_design(&self) -> Option<LqgDesign> {
        self.lqg
    }

    /// Switches the law (the layer above installs or removes its design to match).
    pub fn set_law(&mut self, law: Law) {
        self.config.law = law;
    }

    /// Puts the LQG estimate at rest at `q` [rad] (at construction).
    pub fn reset_estimate(&mut self, q: [f64; 2]) {
        self.lqg_state = LqgState::at_rest(q);
    }

    /// Installs the Kbd schedule (scheduled); without one that law uses the Kbd setting.
    pub fn set_schedule(&mut self, schedule: Option<KbdSchedule>) {
        self.schedule = schedule;
    }

    /// True when the LQG estimate is part of the state (lqg and lqr_ideal with a design).
    fn estimates(&self) -> bool {
        self.lqg.is_some() && matches!(self.config.law, Law::Lqg | Law::LqrIdeal)
    }

    /// The active options.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Replaces the options that do not need a filter redesign (tde, sign, H12 argument, M̂,
    /// torque limit); filter cutoff/order changes need a new controller.
    pub fn set_live_options(&mut self, config: ControllerConfig) {
        let c = self.config;
        self.config = ControllerConfig {
            filter_hz: c.filter_hz,
            filter_order: c.filter_order,
            law: c.law,
            lqg: c.lqg,
            schedule_margin: c.schedule_margin,
            ..config
        };
    }

    /// Number of state variables: both TDE filters, the base filter and the torque memory,
    /// then the LQG estimate when the law has one.
    pub fn state_len(&self) -> usize {
        let lqg = if self.estimates() { NX } else { 0 };
        self.tde_filter[0].state_len() * 2 + self.base_filter.state_len() + 2 + lqg
    }

    /// Length of the LQG estimate in the state (0 when the law has none).
    pub fn estimate_len(&self) -> usize {
        if self.estimates() { NX } else { 0 }
    }

    /// Appends the state variables (TDE filters, base filter, τ_prev) to `out` (for
    /// linearisation; not for the loop).
    pub fn export_state(&self, out: &mut Vec<f64>) {
        for f in &self.tde_filter {
            f.export_state(out);
        }
        self.base_filter.export_state(out);
        out.extend(self.tau_prev);
        if self.estimates() {
            out.extend(self.lqg_state.xhat);
        }
    }

    /// Reads the state variables back in [`Controller::export_state`]'s order.
    pub fn import_state(&mut self, values: &mut impl Iterator<Item = f64>) {
        for f in &mut self.tde_filter {
            f.import_state(values);
        }
        self.base_filter.import_state(values);
        for t in &mut self.tau_prev {
            *t = values.next().unwrap_or(0.0);
        }
        if self.estimates() {
            for x in &mut self.lqg_state.xhat {
                *x = values.next().unwrap_or(0.0);
            }
        }
    }

    /// H12(q) = −(1/M_yy) [M_y1/M̂11, M_y2/M̂22] (1×2) [1/(kg m)].
    pub fn h12(&self, q: [f64; 2]) -> [f64; 2] {
        let c1 = fmath::sin_cos(q[0]).1;
        let c12 = fmath::sin_cos(q[0] + q[1]).1;
        let my1 = self.model.a1 * c1 + self.model.a2 * c12;
        let my2 = self.model.a2 * c12;
        let h11 = 1.0 / self.model.m_yy;
        [
            -h11 * my1 / self.config.mhat[0],
            -h11 * my2 / self.config.mhat[1],
        ]
    }

    /// One sample: measurement `m`, reference `r`, `gains`. The sample period is the one the
    /// filters were designed for in [`Controller::new`]; the differences live in the sensors.
    pub fn step(&mut self, m: &Measurement, r: &Reference, gains: &Gains) -> Output {
        self.step_law(m, r, gains, &LawInput::default())
    }

    /// One sample of the configured law (`step` is this with no feedforward and no truth).
    /// The Lew & Moon filters run under every law, so the state layout stays one; the LQG laws
    /// then replace the torque.
    pub fn step_law(
        &mut self,
        m: &Measurement,
        r: &Reference,
        gains: &Gains,
        input: &LawInput,
    ) -> Output {
        let c = &self.config;
        let mhat = c.mhat;

        let ydot_f = self.base_filter.filter(m.ydot_raw);
        let h12_q = match c.h12_arg {
            H12Arg::Qd => r.q,
            H12Arg::Q => m.q,
        };
        let h12 = self.h12(h12_q);
        let norm2 = h12[0] * h12[0] + h12[1] * h12[1];
        let sigma = match c.damping_sign {
            DampingSign::Flipped => 1.0,
            DampingSign::Paper => -1.0,
        };
        let kbd = match (c.law, &self.schedule) {
            (Law::Scheduled, Some(s)) => gains.kbd.min(s.at(r.q)),
            _ => gains.kbd,
        };
        let kbd = if gains.damping { kbd } else { 0.0 };
        let scale = sigma * kbd * ydot_f / norm2.max(H12_EPSILON * H12_EPSILON);

        let mut out = Output {
            sigma_h12: norm2.sqrt(),
            ..Default::default()
        };
        for j in 0..2 {
            let e = r.q[j] - m.q[j];
            let ed = r.qd[j] - m.qdot[j];
            let u_fast = gains.kp[j] * e + gains.kd[j] * ed + mhat[j] * r.qdd[j];
            let u_slow = h12[j] * scale;
            let n_hat = match c.tde {
                Tde::Filtered => {
                    self.tde_filter[j].filter(self.tau_prev[j] - mhat[j] * m.qddot_raw[j])
                }
                Tde::Raw => self.tau_prev[j] - mhat[j] * self.tde_filter[j].filter(m.qddot_raw[j]),
            };
            out.tau[j] = n_hat + u_fast + u_slow;
        }
        if let Some(d) = self.lqg.as_ref().filter(|_| self.estimates()) {
            let x_ref = [0.0, r.q[0], r.q[1], 0.0, r.qd[0], r.qd[1]];
            let truth = match c.law {
                Law::LqrIdeal => input.truth,
                _ => None,
            };
            let z = [m.y, m.q[0], m.q[1]];
            out.tau = self
                .lqg_state
                .step(d, z, x_ref, input.tau_ff, self.tau_prev, truth);
        }
        for j in 0..2 {
            let mut tau = out.tau[j];
            if let Some(limit) = c.torque_limit
                && tau.abs() > limit
            {
                tau = tau.clamp(-limit, limit);
                out.clipped = true;
            }
            out.tau[j] = tau;
        }
        self.tau_prev = out.tau;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    /// The nominal model of spec §2 (the closed loop derives the same from `PlantParams`).
    fn model() -> ControllerModel {
        ControllerModel {
            m_yy: 4.756,
            a1: 0.60 * 0.11375 + 0.156 * 0.285,
            a2: 0.156 * 0.1425,
        }
    }

    #[test]
    fn h12_at_zero_matches_spec() {
        let c = Controller::new(ControllerConfig::default(), model(), 0.002);
        let h = c.h12([0.0, 0.0]);
        let norm = (h[0] * h[0] + h[1] * h[1]).sqrt();
        // ε ≈ 4 % of the q = 0 value.
        assert_abs_diff_eq!(H12_EPSILON / norm, 0.04, epsilon = 0.005);
        assert!(h[0] < 0.0 && h[1] < 0.0);
    }

    #[test]
    fn pseudo_inverse_gives_unit_loop_gain() {
        // H12 · H12⁺ = 1 away from the singularity: u_slow projected by H12 equals σ Kbd ẏ_f.
        let mut c = Controller::new(ControllerConfig::default(), model(), 0.002);
        let q = [0.4, 0.9];
        let h = c.h12(q);
        let gains = Gains {
            kp: [0.0; 2],
            kd: [0.0; 2],
            kbd: 10.0,
            damping: true,
        };
        let m = Measurement {
            q,
            ydot_raw: 1.0,
            ..Default::default()
        };
        let r = Reference {
            q,
            ..Default::default()
        };
        // Filtered tde with zero history: N̂ = F[0] = 0, so τ = u_slow.
        let out = c.step(&m, &r, &gains);
        let ydot_f = Butterworth::lowpass(3, 4.0, 500.0).b[0];
        assert_abs_diff_eq!(
            h[0] * out.tau[0] + h[1] * out.tau[1],
            10.0 * ydot_f,
            epsilon = 1e-12
        );
    }

    #[test]
    fn torque_limit_clips_and_is_remembered() {
        let cfg = ControllerConfig {
            torque_limit: Some(0.1),
            ..Default::default()
        };
        let mut c = Controller::new(cfg, model(), 0.002);
        let m = Measurement::default();
        let r = Reference {
            q: [1.0, -1.0],
            ..Default::default()
        };
        let out = c.step(&m, &r, &Gains::default());
        assert!(out.clipped);
        assert_eq!(out.tau, [0.1, -0.1]);
        assert_eq!(c.tau_prev, [0.1, -0.1]);
    }

    #[test]
    fn validate_rejects_bad_options() {
        let bad = ControllerConfig {
            filter_hz: f64::NAN,
            ..Default::default()
        };
        assert_eq!(bad.validate(500.0).unwrap_err().field, "filter_hz");
        let bad = ControllerConfig {
            filter_order: 0,
            ..Default::default()
        };
        assert_eq!(bad.validate(500.0).unwrap_err().field, "filter_order");
        let bad = ControllerConfig {
            mhat: [0.028, -1.0],
            ..Default::default()
        };
        assert_eq!(bad.validate(500.0).unwrap_err().field, "mhat[1]");
        let bad = ControllerConfig {
            torque_limit: Some(f64::INFINITY),
            ..Default::default()
        };
        assert_eq!(bad.validate(500.0).unwrap_err().field, "torque_limit");
        ControllerConfig::default().validate(500.0).unwrap();
    }

    proptest! {
        #[test]
        fn any_finite_measurement_gives_a_finite_torque(
            q1 in -10.0..10.0f64, q2 in -10.0..10.0f64,
            qd1 in -100.0..100.0f64, qdd1 in -1e4..1e4f64, ydot in -10.0..10.0f64,
            kbd in 0.0..1000.0f64,
        ) {
            let mut c = Controller::new(ControllerConfig::default(), model(), 0.002);
            let m = Measurement { q: [q1, q2], qdot: [qd1, -qd1], qddot_raw: [qdd1, qdd1], y: 0.0, ydot_raw: ydot };
            let r = Reference { q: [q2, q1], ..Default::default() };
            let gains = Gains { kbd, ..Default::default() };
            for _ in 0..3 {
                let out = c.step(&m, &r, &gains);
                prop_assert!(out.tau.iter().all(|t| t.is_finite()));
            }
        }
    }
}
