//! One tick of the closed loop: sensors(plant) → controller → plant over one 2 ms sample.
//! Owns the tick count (sim time = tick × [`DT`], never the wall clock), the motion plan and
//! the divergence rule of spec §10. Both the live server and the headless runner drive this.

pub mod lqg_design;

use crate::control::lqg::LQG_POSTURES;
use crate::control::{
    Controller, ControllerConfig, ControllerModel, Gains, KbdSchedule, Law, LawInput, LqgTable,
    Reference, Sensors, Shaper, Trajectory, TrajectoryKind,
};
use crate::metrics::MetricsInput;
use crate::sim::{Plant, PlantParams, PlantState};
use lqg_design::design_params;

/// Controller sample period [s] (500 Hz). Every rate and interval in the program derives
/// from this one constant.
pub const DT: f64 = 0.002;
/// Sample rate [Hz].
pub const SAMPLE_HZ: f64 = 1.0 / DT;
/// Ticks per simulated second.
pub const TICKS_PER_SECOND: u64 = (SAMPLE_HZ + 0.5) as u64;
/// The sample period as a `Duration`, for the live loop's deadlines.
pub const PERIOD: std::time::Duration = std::time::Duration::from_nanos((DT * 1e9 + 0.5) as u64);

/// Divergence limits (spec §10).
pub const MAX_BASE_EXCURSION: f64 = 0.5;
/// |q̇| limit [rad/s].
pub const MAX_JOINT_RATE: f64 = 100.0;
/// |τ| limit [N m].
pub const MAX_TORQUE: f64 = 50.0;

/// Everything that configures a loop except the gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Controller options.
    pub controller: ControllerConfig,
    /// Quantise the encoders (default: on).
    pub quantize: bool,
    /// True plant parameters (what-ifs change these; the controller keeps its nominal model).
    pub plant: PlantParams,
    /// Input shaper every motion's reference goes through (default: none), unless
    /// `hold_shapers` has one for the posture the motion ends in.
    pub shaper: Shaper,
    /// Shapers designed ahead of time for the motions ending at given postures [rad] (the live
    /// server's, each from the base mode where its motion ends); `None` entries are unused.
    pub hold_shapers: [Option<([f64; 2], Shaper)>; LQG_POSTURES],
    /// The Kbd table of the scheduled law, built above this layer (`analysis::schedule`);
    /// `None` for the other laws (and then the scheduled law uses the Kbd setting).
    pub schedule: Option<KbdSchedule>,
    /// The LQG laws' designs per hold posture ([`complete_designs`]), built ahead of time;
    /// a loop built without them designs the missing ones at construction (off the loop).
    pub lqg: LqgTable,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            controller: ControllerConfig::default(),
            quantize: true,
            plant: PlantParams::default(),
            shaper: Shaper::none(),
            hold_shapers: [None; LQG_POSTURES],
            schedule: None,
            lqg: LqgTable::default(),
        }
    }
}

impl LoopConfig {
    /// The shaper of a motion ending at `end` [rad]: its entry in `hold_shapers`, else `shaper`.
    pub fn shaper_for(&self, end: [f64; 2]) -> Shaper {
        self.hold_shapers
            .iter()
            .flatten()
            .find(|(q, _)| (q[0] - end[0]).abs() <= 1e-6 && (q[1] - end[1]).abs() <= 1e-6)
            .map_or(self.shaper, |(_, sh)| *sh)
    }
}

/// Why a run was stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// A state or torque became NaN or infinite.
    NonFinite,
    /// |y_b| > 0.5 m.
    BaseExcursion,
    /// |q̇| > 100 rad/s.
    JointRate,
    /// |τ| > 50 N m.
    Torque,
}

impl Divergence {
    /// A human-readable reason.
    pub fn describe(self) -> &'static str {
        match self {
            Self::NonFinite => "state or torque became non-finite",
            Self::BaseExcursion => "|y_b| exceeded 0.5 m",
            Self::JointRate => "|q̇| exceeded 100 rad/s",
            Self::Torque => "|τ| exceeded 50 N m",
        }
    }
}

/// One recorded row: the true state at t_k and the torque applied over [t_k, t_k+1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Tick index since the loop was built or reset.
    pub tick: u64,
    /// Simulation time tick × DT [s].
    pub t: f64,
    /// Base displacement [m].
    pub y: f64,
    /// Base velocity [m/s].
    pub y_dot: f64,
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub q_dot: [f64; 2],
    /// Applied torques [N m].
    pub tau: [f64; 2],
    /// Desired joint angles [rad].
    pub q_d: [f64; 2],
    /// World-frame tip [m].
    pub tip: [f64; 2],
    /// ‖H12‖ at the H12 argument [1/(kg m)].
    pub sigma_h12: f64,
    /// Whether the torque limit clipped this sample.
    pub clipped: bool,
    /// Set on the sample where the divergence rule fired.
    pub diverged: Option<Divergence>,
}

impl Sample {
    /// The metrics' view of this row, with time measured from `t0` [s].
    pub fn metrics_input(&self, t0: f64) -> MetricsInput {
        MetricsInput {
            t: self.t - t0,
            y: self.y,
            q: self.q,
            q_d: self.q_d,
            tip: self.tip,
            tau: self.tau,
            clipped: self.clipped,
        }
    }
}

/// The current motion: an optional transfer to the trajectory's start, then the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Which reference motion, `None` for a plain hold.
    pub kind: Option<TrajectoryKind>,
    /// Tick the motion started at.
    pub start_tick: u64,
    /// Transfer from the previous hold to the trajectory's start, if one was needed.
    pub transfer: Option<Trajectory>,
    /// The trajectory proper.
    pub main: Trajectory,
    /// The input shaper on the whole reference (transfer and trajectory): the motion ends
    /// [`Shaper::duration`] later.
    pub shaper: Shaper,
}

impl Motion {
    /// Time from the motion start to the end of the moving part [s] (the metrics' t_m).
    pub fn duration(&self) -> f64 {
        self.transfer.map_or(0.0, |t| t.duration()) + self.main.duration() + self.shaper.duration()
    }

    /// Time from the start of the motion to the start of the main trajectory [s].
    pub fn main_offset(&self) -> f64 {
        self.transfer.map_or(0.0, |t| t.duration())
    }

    fn eval(&self, t: f64) -> Reference {
        self.shaper.shape(t, |t| self.eval_unshaped(t))
    }

    fn eval_unshaped(&self, t: f64) -> Reference {
        match self.transfer {
            Some(tr) if t < tr.duration() => tr.eval(t),
            _ => self.main.eval(t - self.main_offset()),
        }
    }
}

/// One entry of the loop's state vector ([`ClosedLoop::export_state`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateVar {
    /// Base displacement y_b [m].
    BasePosition,
    /// Base velocity ẏ_b [m/s].
    BaseVelocity,
    /// Joint angle q_j [rad].
    JointAngle(usize),
    /// Joint rate q̇_j [rad/s].
    JointRate(usize),
    /// Joint j's encoder history q_{k−1}, q_{k−2} [rad] (for the differences).
    JointHistory(usize),
    /// The base encoder's history y_{k−1} [m].
    BaseHistory,
    /// A state of joint j's time-delay-estimate filter.
    TdeFilter(usize),
    /// A state of the base-velocity filter.
    BaseFilter,
    /// The one-sample torque memory τ_prev [N m].
    TorqueMemory,
    /// A component of the LQG state estimate (y, q1, q2, ẏ, q̇1, q̇2).
    Estimate(usize),
}

/// Length of the transfer cubic that brings the arm to a trajectory's start [s].
pub const TRANSFER_DURATION: f64 = 1.5;

/// The closed loop: plant, sensors, controller, motion plan and tick count.
#[derive(Debug, Clone, Copy)]
pub struct ClosedLoop {
    config: LoopConfig,
    plant: Plant,
    state: PlantState,
    sensors: Sensors,
    controller: Controller,
    /// The nominal plant without Coulomb friction: the LQG laws' design model and feedforward.
    design_plant: Plant,
    /// The posture of the installed LQG design (the LQG laws' schedule).
    design_hold: Option<[f64; 2]>,
    motion: Motion,
    tick: u64,
    diverged: Option<(u64, Divergence)>,
}

impl ClosedLoop {
    /// A loop at rest at the start of `kind`, already running it from tick 0 (the headless
    /// experiment of the spec). `config` must be validated.
    pub fn new(config: LoopConfig, kind: TrajectoryKind) -> Self {
        let main = Trajectory::of_kind(kind, [config.plant.l1, config.plant.l2]);
        let motion = Motion {
            kind: Some(kind),
            start_tick: 0,
            transfer: None,
            main,
            shaper: config.shaper,
        };
        Self::at_rest(config, motion)
    }

    /// A loop at rest holding `q` [rad].
    pub fn holding(config: LoopConfig, q: [f64; 2]) -> Self {
        let motion = Motion {
            kind: None,
            start_tick: 0,
            transfer: None,
            main: Trajectory::Hold { q },
            shaper: config.shaper,
        };
        Self::at_rest(config, motion)
    }

    /// At rest at the motion's start. For the LQG laws the designs the configuration lacks
    /// for the postures this loop can hold are designed here (none when the configuration
    /// came complete from [`complete_designs`], as the live loop's does): motion starts only
    /// look a design up.
    fn at_rest(mut config: LoopConfig, motion: Motion) -> Self {
        let q0 = motion.eval(0.0).q;
        complete_designs(&mut config, q0);
        let state = PlantState::at_rest(q0);
        let model = nominal_model();
        let mut controller = Controller::new(config.controller, model, DT);
        controller.set_schedule(config.schedule);
        controller.reset_estimate(q0);
        let mut cl = Self {
            config,
            plant: Plant::new(config.plant),
            state,
            sensors: Sensors::new(config.quantize, q0, 0.0),
            controller,
            design_plant: Plant::new(design_params()),
            design_hold: None,
            motion,
            tick: 0,
            diverged: None,
        };
        cl.schedule_design(match config.controller.law {
            Law::LqrIdeal => q0,
            _ => cl.hold(),
        });
        cl
    }

    /// Installs the table's design nearest to `q` [rad] when it is not the one installed — a
    /// copy out of the configuration's table, never a design. `lqg` uses the design at the
    /// posture the motion holds (set at construction and motion start); `lqr_ideal` (not
    /// realisable) is scheduled by the reference posture q_d every tick: the base's coupling to
    /// joint 2, M_y2 = a2 cos(q1 + q2), changes sign between (0, 0) and (1, 1), and the (1, 1)
    /// gains fed the true state drive the base unstable at (0, 0) (docs/laws.md). `lqg` is
    /// stable with the hold's design (its filter's low-pass) and a switch mid-motion would kick
    /// its torque past 3 N m.
    fn schedule_design(&mut self, q: [f64; 2]) {
        if !matches!(self.config.controller.law, Law::Lqg | Law::LqrIdeal) {
            return;
        }
        let Some(d) = self.config.lqg.nearest(q) else {
            return;
        };
        if self.design_hold != Some(d.hold) {
            self.controller.set_lqg(Some(d));
            self.design_hold = Some(d.hold);
        }
    }

    /// The feedforward of the LQG laws: the nominal model's joint torques along the reference
    /// with the base at rest, M_r(q_d) q̈_d + h_r(q_d, q̇_d) (Coriolis and viscous friction).
    fn feedforward(&self, r: &Reference) -> [f64; 2] {
        let p = &self.design_plant;
        let mut s = PlantState::at_rest(r.q);
        s.v[1] = r.qd[0];
        s.v[2] = r.qd[1];
        let m = p.mass_matrix(r.q);
        let h = p.bias(&s);
        [
            m[(1, 1)] * r.qdd[0] + m[(1, 2)] * r.qdd[1] + h[1],
            m[(2, 1)] * r.qdd[0] + m[(2, 2)] * r.qdd[1] + h[2],
        ]
    }

    /// The damping-off comparison's loop from this one's exact state: the same loop under the
    /// Lew & Moon law (with `damping = false` gains it is PD plus acceleration feedback,
    /// whatever law this loop runs; the Lew & Moon filters run under every law, so their state
    /// carries over).
    pub fn pd_twin(&self) -> Self {
        let mut t = *self;
        t.config.controller.law = Law::LewMoon;
        t.config.schedule = None;
        t.config.lqg = LqgTable::default();
        t.controller.set_law(Law::LewMoon);
        t.controller.set_lqg(None);
        t.design_hold = None;
        t.controller.set_schedule(None);
        t
    }

    /// The configuration.
    pub fn config(&self) -> &LoopConfig {
        &self.config
    }

    /// Applies options that need no reset (tde, sign, H12 argument, M̂, torque limit,
    /// quantisation). The caller rebuilds the loop for filter or plant changes.
    pub fn set_live_config(&mut self, config: LoopConfig) {
        self.controller.set_live_options(config.controller);
        self.config.controller = *self.controller.config();
        self.config.quantize = config.quantize;
        // The next motion's reference goes through it (the one under way keeps its own).
        self.config.shaper = config.shaper;
        self.config.hold_shapers = config.hold_shapers;
        // The encoder model switches on the next read; its history is kept.
        self.sensors.set_quantize(config.quantize);
    }

    /// Ticks since the loop was built.
    pub fn tick_count(&self) -> u64 {
        self.tick
    }

    /// Simulation time of the next sample [s].
    pub fn time(&self) -> f64 {
        self.tick as f64 * DT
    }

    /// The current plant state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The current motion plan.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// The tick and reason of the divergence, if the run diverged.
    pub fn divergence(&self) -> Option<(u64, Divergence)> {
        self.diverged
    }

    /// The plant model.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The posture the current motion ends in and holds (the next motion starts from it) [rad].
    pub fn hold(&self) -> [f64; 2] {
        self.motion
            .eval(self.motion_time().max(self.motion.duration()))
            .q
    }

    /// Time since the current motion started [s]: where its reference is at the next sample.
    fn motion_time(&self) -> f64 {
        self.time() - self.motion.start_tick as f64 * DT
    }

    /// Starts `kind` now from the current hold; if the arm is not at the trajectory's start, a
    /// [`TRANSFER_DURATION`] cubic brings it there first. Started while a motion still moves,
    /// the transfer begins where that motion's reference is now, at its velocity (a
    /// [`Trajectory::Hermite`]), so the reference never jumps. Returns the new motion.
    pub fn start_motion(&mut self, kind: TrajectoryKind) -> Motion {
        let hold = self.hold();
        let l = [self.config.plant.l1, self.config.plant.l2];
        let main = next_trajectory(kind, hold, l);
        let start = main.eval(0.0).q;
        let t = self.motion_time();
        let transfer = if t < self.motion.duration() {
            let now = self.motion.eval(t);
            Some(Trajectory::Hermite {
                q0: now.q,
                v0: now.qd,
                qf: start,
                tf: TRANSFER_DURATION,
            })
        } else {
            let far = (start[0] - hold[0]).abs().max((start[1] - hold[1]).abs()) > 1e-6;
            far.then_some(Trajectory::Cubic {
                q0: hold,
                qf: start,
                tf: TRANSFER_DURATION,
            })
        };
        self.motion = Motion {
            kind: Some(kind),
            start_tick: self.tick,
            transfer,
            main,
            shaper: self.config.shaper_for(main.eval(main.duration()).q),
        };
        if self.config.controller.law == Law::Lqg {
            self.schedule_design(self.hold());
        }
        self.motion
    }

    /// The loop's whole discrete state as one vector, in the order of [`StateVar`]s given by
    /// [`ClosedLoop::state_vars`]: plant positions and velocities, the sensors' difference
    /// history, then the controller's filters and torque memory. The linear analysis
    /// differentiates [`ClosedLoop::tick`] over it.
    pub fn export_state(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.state_len());
        out.extend(self.state.x.iter().chain(self.state.v.iter()));
        self.sensors.export_state(&mut out);
        self.controller.export_state(&mut out);
        out
    }

    /// Replaces the loop's state by `values` (in [`ClosedLoop::export_state`]'s order).
    pub fn import_state(&mut self, values: &[f64]) {
        let mut it = values.iter().copied();
        for c in self.state.x.iter_mut().chain(self.state.v.iter_mut()) {
            *c = it.next().unwrap_or(0.0);
        }
        self.sensors.import_state(&mut it);
        self.controller.import_state(&mut it);
    }

    /// Length of the state vector.
    pub fn state_len(&self) -> usize {
        6 + Sensors::STATE_LEN + self.controller.state_len()
    }

    /// What each entry of the state vector is.
    pub fn state_vars(&self) -> Vec<StateVar> {
        let order = self.config.controller.filter_order;
        let mut v = vec![
            StateVar::BasePosition,
            StateVar::JointAngle(0),
            StateVar::JointAngle(1),
            StateVar::BaseVelocity,
            StateVar::JointRate(0),
            StateVar::JointRate(1),
        ];
        v.extend([
            StateVar::JointHistory(0),
            StateVar::JointHistory(1),
            StateVar::JointHistory(0),
            StateVar::JointHistory(1),
            StateVar::BaseHistory,
        ]);
        v.extend(std::iter::repeat_n(StateVar::TdeFilter(0), order));
        v.extend(std::iter::repeat_n(StateVar::TdeFilter(1), order));
        v.extend(std::iter::repeat_n(StateVar::BaseFilter, order));
        v.extend([StateVar::TorqueMemory; 2]);
        v.extend((0..self.controller.estimate_len()).map(StateVar::Estimate));
        v
    }

    /// Adds `dv` [m/s] to the base velocity (a disturbance).
    pub fn kick(&mut self, dv: f64) {
        self.state.v[0] += dv;
    }

    /// Runs one sample with `gains` and returns its row. After a divergence the loop stays
    /// stopped and returns the last row again with the divergence set.
    pub fn tick(&mut self, gains: &Gains) -> Sample {
        let (sample, tau) = self.control(gains);
        if let Some(tau) = tau {
            self.advance(self.plant.step(&self.state, tau, DT));
        }
        sample
    }

    /// The first half of [`tick`](Self::tick): sensors and controller. Returns the row and the
    /// torque to hold over the sample, or `None` when the loop has stopped (diverged); then the
    /// caller integrates the plant (alone, or as one lane of a batch) and calls
    /// [`advance`](Self::advance) with the new state.
    pub fn control(&mut self, gains: &Gains) -> (Sample, Option<[f64; 2]>) {
        let t = self.time();
        let reference = self.motion.eval(self.motion_time());
        let m = self.sensors.read(self.state.q(), self.state.y(), DT);
        let out = match self.config.controller.law {
            Law::LewMoon | Law::Scheduled => self.controller.step(&m, &reference, gains),
            Law::Lqg | Law::LqrIdeal => {
                if self.config.controller.law == Law::LqrIdeal {
                    self.schedule_design(reference.q);
                }
                let s = &self.state;
                let input = LawInput {
                    tau_ff: self.feedforward(&reference),
                    truth: Some([s.x[0], s.x[1], s.x[2], s.v[0], s.v[1], s.v[2]]),
                };
                self.controller.step_law(&m, &reference, gains, &input)
            }
        };
        let s = &self.state;
        let mut sample = Sample {
            tick: self.tick,
            t,
            y: s.x[0],
            y_dot: s.v[0],
            q: s.q(),
            q_dot: s.qdot(),
            tau: out.tau,
            q_d: reference.q,
            tip: self.plant.tip(s),
            sigma_h12: out.sigma_h12,
            clipped: out.clipped,
            diverged: None,
        };
        if let Some((_, why)) = self.diverged {
            sample.diverged = Some(why);
            return (sample, None);
        }
        if let Some(why) = check_divergence(s, out.tau) {
            self.diverged = Some((self.tick, why));
            sample.diverged = Some(why);
            return (sample, None);
        }
        (sample, Some(out.tau))
    }

    /// The second half of [`tick`](Self::tick): the plant state one sample after the row
    /// [`control`](Self::control) returned a torque for.
    pub fn advance(&mut self, state: PlantState) {
        self.state = state;
        self.tick += 1;
    }
}

/// The trajectory a motion of `kind` runs from the hold posture `hold` [rad] (link lengths `l`
/// [m]): the paper's cubic goes (0,0) → (1,1) and, from (1,1), back, so repeated presses
/// alternate and each one is the same kind of experiment; the circle is always the same.
pub fn next_trajectory(kind: TrajectoryKind, hold: [f64; 2], l: [f64; 2]) -> Trajectory {
    let main = Trajectory::of_kind(kind, l);
    let back = (hold[0] - 1.0).abs() < 1e-6 && (hold[1] - 1.0).abs() < 1e-6;
    if kind == TrajectoryKind::Cubic && back {
        Trajectory::Cubic {
            q0: [1.0, 1.0],
            qf: [0.0, 0.0],
            tf: crate::control::CUBIC_DURATION,
        }
    } else {
        main
    }
}

/// The model the controller knows: the nominal plant of `PlantParams::default()`, whatever
/// the what-ifs make the true plant (spec §6.4).
pub fn nominal_model() -> ControllerModel {
    let p = PlantParams::default();
    ControllerModel {
        m_yy: p.m_yy(),
        a1: p.m1 * p.lc1 + p.m2 * p.l1,
        a2: p.m2 * p.lc2,
    }
}

/// Every posture a loop holding `q` [rad] can come to rest in (links `l` [m]): `q` and the ends
/// of the motions from there, closed under the motions (the cubic out to (1,1) and back to
/// (0,0), the circle's end). At most [`LQG_POSTURES`]; returns them and how many there are.
pub fn reachable_holds(q: [f64; 2], l: [f64; 2]) -> ([[f64; 2]; LQG_POSTURES], usize) {
    let mut holds = [[0.0; 2]; LQG_POSTURES];
    holds[0] = q;
    let mut n = 1;
    let mut i = 0;
    while i < n {
        for kind in [TrajectoryKind::Cubic, TrajectoryKind::Circle] {
            let t = next_trajectory(kind, holds[i], l);
            let end = t.eval(t.duration()).q;
            let known = holds[..n]
                .iter()
                .any(|h| (h[0] - end[0]).abs() <= 1e-6 && (h[1] - end[1]).abs() <= 1e-6);
            if !known && n < LQG_POSTURES {
                holds[n] = end;
                n += 1;
            }
        }
        i += 1;
    }
    (holds, n)
}

/// For the LQG laws, designs into `config.lqg` what it lacks for every posture a loop starting
/// at `q0` [rad] can hold ([`reachable_holds`]); returns how many designs that took (0 for the
/// other laws, or when the table is complete). Allocation-free but slow (two Riccati solves
/// per posture): the live server calls it in the hand-off, off the loop thread.
pub fn complete_designs(config: &mut LoopConfig, q0: [f64; 2]) -> usize {
    if !matches!(config.controller.law, Law::Lqg | Law::LqrIdeal) {
        return 0;
    }
    let (holds, n) = reachable_holds(q0, [config.plant.l1, config.plant.l2]);
    lqg_design::complete(&mut config.lqg, &config.controller.lqg, &holds[..n], DT)
}

fn check_divergence(s: &PlantState, tau: [f64; 2]) -> Option<Divergence> {
    if !s.is_finite() || !tau.iter().all(|t| t.is_finite()) {
        Some(Divergence::NonFinite)
    } else if s.x[0].abs() > MAX_BASE_EXCURSION {
        Some(Divergence::BaseExcursion)
    } else if s.v[1].abs() > MAX_JOINT_RATE || s.v[2].abs() > MAX_JOINT_RATE {
        Some(Divergence::JointRate)
    } else if tau[0].abs() > MAX_TORQUE || tau[1].abs() > MAX_TORQUE {
        Some(Divergence::Torque)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A motion started while another moves takes over its reference where it is, at its
    /// velocity: no jump, and the LQ laws (which a 1 rad reference step drove past 50 N m,
    /// the divergence rule) ride it out as Lew & Moon does.
    #[test]
    fn a_motion_started_mid_motion_continues_the_reference() {
        for law in [Law::LewMoon, Law::Lqg, Law::LqrIdeal] {
            for kind in [TrajectoryKind::Cubic, TrajectoryKind::Circle] {
                if (law, kind) == (Law::LqrIdeal, TrajectoryKind::Circle) {
                    // lqr_ideal trips the torque rule on the circle however it starts.
                    continue;
                }
                let mut config = LoopConfig::default();
                config.controller.law = law;
                let mut cl = ClosedLoop::holding(config, [0.0, 0.0]);
                let g = Gains::default();
                cl.start_motion(TrajectoryKind::Cubic);
                let mut last = cl.tick(&g);
                let mut steepest = 0.0_f64;
                for k in 0..3500 {
                    if k == 250 {
                        // Half a second into the outbound cubic, moving.
                        let now = cl.motion.eval(cl.time());
                        assert!(now.qd[0] > 0.3, "{now:?}");
                        cl.start_motion(kind);
                    }
                    let s = cl.tick(&g);
                    let step = (s.q_d[0] - last.q_d[0])
                        .abs()
                        .max((s.q_d[1] - last.q_d[1]).abs());
                    if k == 250 {
                        // Before: a jump to the old motion's end, 0.5 rad here.
                        assert!(
                            step < 0.01,
                            "{law:?} {kind:?}: the reference jumps {step} rad"
                        );
                    }
                    steepest = steepest.max(step);
                    last = s;
                }
                assert!(
                    cl.divergence().is_none(),
                    "{law:?} then {kind:?}: {:?}",
                    cl.divergence()
                );
                assert!(
                    steepest < 0.01,
                    "{law:?} {kind:?}: {steepest} rad in one tick"
                );
            }
        }
    }

    #[test]
    fn a_live_shaper_change_shapes_the_next_motion() {
        let mut cl = ClosedLoop::holding(LoopConfig::default(), [0.0, 0.0]);
        let plain = cl.start_motion(TrajectoryKind::Cubic).duration();
        let mut cl = ClosedLoop::holding(LoopConfig::default(), [0.0, 0.0]);
        let shaper = Shaper::design(crate::control::ShaperKind::Zvd, 5.0, 0.05);
        cl.set_live_config(LoopConfig {
            shaper,
            ..LoopConfig::default()
        });
        let shaped = cl.start_motion(TrajectoryKind::Cubic).duration();
        assert!(
            (shaped - plain - shaper.duration()).abs() < 1e-9,
            "{plain} + {} != {shaped}",
            shaper.duration()
        );
    }

    #[test]
    fn a_complete_lqg_table_covers_every_motion_so_the_loop_never_designs() {
        for law in [Law::Lqg, Law::LqrIdeal] {
            let mut config = LoopConfig::default();
            config.controller.law = law;
            // Held at (0, 0): (0, 0), (1, 1) and the circle's end.
            assert_eq!(complete_designs(&mut config, [0.0, 0.0]), 3);
            assert_eq!(complete_designs(&mut config, [0.0, 0.0]), 0);
            let mut cl = ClosedLoop::holding(config, [0.0, 0.0]);
            assert_eq!(cl.config().lqg, config.lqg, "construction designed nothing");
            let g = Gains::default();
            for kind in [
                TrajectoryKind::Cubic,
                TrajectoryKind::Cubic,
                TrajectoryKind::Circle,
                TrajectoryKind::Cubic,
                TrajectoryKind::Circle,
                TrajectoryKind::Cubic,
                TrajectoryKind::Cubic,
            ] {
                cl.start_motion(kind);
                let hold = cl.hold();
                assert!(config.lqg.get(hold).is_some(), "{kind:?} ends at {hold:?}");
                // Through the motion, the design in use is the hold's (lqg) or the table's
                // nearest to q_d (lqr_ideal).
                for k in 0..3000 {
                    let q_d = cl.tick(&g).q_d;
                    let want = match law {
                        Law::Lqg => config.lqg.get(hold),
                        _ => config.lqg.nearest(q_d),
                    };
                    if k % 100 == 0 {
                        assert_eq!(cl.controller.lqg_design(), want, "{law:?} at {q_d:?}");
                    }
                }
                assert_eq!(cl.config().lqg, config.lqg, "no design on the way");
            }
        }
        // Other laws design nothing.
        let mut config = LoopConfig::default();
        assert_eq!(complete_designs(&mut config, [0.0, 0.0]), 0);
        assert!(config.lqg.is_empty());
    }

    #[test]
    fn a_loop_built_without_designs_designs_its_holds_at_construction() {
        let mut config = LoopConfig::default();
        config.controller.law = Law::Lqg;
        let cl = ClosedLoop::holding(config, [0.3, 0.4]);
        // Its own posture, (1, 1), (0, 0) and the circle's end.
        assert_eq!(cl.config().lqg.len(), 4);
        assert!(cl.config().lqg.get([0.3, 0.4]).is_some());
    }

    #[test]
    fn rates_derive_from_dt() {
        assert_eq!(TICKS_PER_SECOND, 500);
        assert_eq!(PERIOD, std::time::Duration::from_millis(2));
        let m = nominal_model();
        approx::assert_abs_diff_eq!(m.m_yy, 4.756, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(m.a1, 0.11271, epsilon = 1e-5);
        approx::assert_abs_diff_eq!(m.a2, 0.02223, epsilon = 1e-5);
    }

    #[test]
    fn sim_time_is_tick_times_dt() {
        let mut cl = ClosedLoop::new(LoopConfig::default(), TrajectoryKind::Cubic);
        let g = Gains::default();
        for k in 0..10 {
            let s = cl.tick(&g);
            assert_eq!(s.tick, k);
            assert_eq!(s.t, k as f64 * DT);
        }
    }

    #[test]
    fn first_row_is_at_rest_at_q_d0() {
        let exact = LoopConfig {
            quantize: false,
            ..Default::default()
        };
        let mut cl = ClosedLoop::new(exact, TrajectoryKind::Circle);
        let s = cl.tick(&Gains::default());
        assert_eq!(s.q, s.q_d);
        assert_eq!(s.y, 0.0);
        assert_eq!(s.tau, [0.0, 0.0]);
        // Quantised, the first reading is off by up to half a count: a tiny torque, no more.
        let mut cl = ClosedLoop::new(LoopConfig::default(), TrajectoryKind::Circle);
        let s = cl.tick(&Gains::default());
        assert!(
            s.tau
                .iter()
                .all(|t| t.abs() < 30.0 * crate::control::JOINT_QUANTUM),
            "{:?}",
            s.tau
        );
    }

    #[test]
    fn cubic_alternates_and_circle_transfers() {
        let mut cl = ClosedLoop::holding(LoopConfig::default(), [0.0, 0.0]);
        let g = Gains::default();
        let m = cl.start_motion(TrajectoryKind::Cubic);
        assert!(m.transfer.is_none());
        for _ in 0..600 {
            cl.tick(&g);
        }
        let m = cl.start_motion(TrajectoryKind::Cubic);
        assert_eq!(m.main.eval(0.0).q, [1.0, 1.0]);
        assert_eq!(m.main.eval(2.0).q, [0.0, 0.0]);
        let m = cl.start_motion(TrajectoryKind::Circle);
        assert!(m.transfer.is_some());
        assert!((m.duration() - (TRANSFER_DURATION + 5.0)).abs() < 1e-12);
    }

    #[test]
    fn divergence_rule() {
        let mut s = PlantState::at_rest([0.0, 0.0]);
        assert_eq!(check_divergence(&s, [0.0, 0.0]), None);
        assert_eq!(check_divergence(&s, [51.0, 0.0]), Some(Divergence::Torque));
        assert_eq!(
            check_divergence(&s, [f64::NAN, 0.0]),
            Some(Divergence::NonFinite)
        );
        s.x[0] = 0.6;
        assert_eq!(
            check_divergence(&s, [0.0, 0.0]),
            Some(Divergence::BaseExcursion)
        );
        s.x[0] = 0.0;
        s.v[2] = -101.0;
        assert_eq!(
            check_divergence(&s, [0.0, 0.0]),
            Some(Divergence::JointRate)
        );
    }
}
