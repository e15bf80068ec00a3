//! Headless experiments: one closed-loop run from rest, its metrics and the report JSON of
//! spec §9, and the `simulate` command line that reproduces a run. Pure and deterministic: the
//! same experiment gives bit-identical rows.

use serde::Serialize;
use serde_json::Value;

use crate::closed_loop::{ClosedLoop, DT, LoopConfig, Motion, Sample};
use crate::control::{Gains, TrajectoryKind};
use crate::limits;
use crate::metrics::{Metrics, MetricsTracker};
use crate::settings::{FIELDS, Settings};
use crate::sim::PlantState;

/// One headless run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Experiment {
    /// Reference motion (default: cubic).
    pub trajectory: TrajectoryKind,
    /// Run length [s] (default: 30).
    pub duration: f64,
    /// Joint angles the arm holds at rest before the motion starts [rad] (default `None`: the
    /// trajectory's own start). From (1, 1) the cubic goes back to (0, 0), as the live
    /// server's second *cubic* does; elsewhere a transfer cubic brings the arm to the
    /// trajectory's start first, as live.
    pub start_q: Option<[f64; 2]>,
    /// Every gain, controller option and plant what-if (default: the spec's).
    pub settings: Settings,
}

impl Default for Experiment {
    fn default() -> Self {
        Self {
            trajectory: TrajectoryKind::Cubic,
            duration: 30.0,
            start_q: None,
            settings: Settings::default(),
        }
    }
}

/// The settings echoed with the metrics, so a report says what produced it: the run's own
/// two fields and every field of [`Settings`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SettingsEcho {
    /// Trajectory name.
    pub trajectory: TrajectoryKind,
    /// Run length [s].
    pub duration_s: f64,
    /// The rest posture the motion started from [rad] (`null`: the trajectory's start).
    pub start_q: Option<[f64; 2]>,
    /// Every setting.
    #[serde(flatten)]
    pub settings: Settings,
}

/// Metrics plus the settings echo: the JSON line `simulate` prints (spec §9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Report {
    /// The metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// The settings that produced them.
    pub settings: SettingsEcho,
}

impl Experiment {
    /// The settings echo of this experiment.
    pub(crate) fn echo(&self) -> SettingsEcho {
        SettingsEcho {
            trajectory: self.trajectory,
            duration_s: self.duration,
            start_q: self.start_q,
            settings: self.settings,
        }
    }

    /// The closed-loop configuration of this experiment: the settings' loop, its input shaper
    /// designed (where `shaper_wd` / `shaper_zeta` are left to the analysis) from the nominal
    /// plant's base mode at the posture the motion ends in.
    pub fn loop_config(&self) -> LoopConfig {
        let mut config = crate::analysis::schedule::loop_config(&self.settings);
        if self.settings.shaper_needs_mode() {
            let end = self.closed_loop_with(config).0.hold();
            let mode = crate::analysis::shaper_mode(&self.settings, end);
            config.shaper = self.settings.shaper_design(mode);
        }
        config
    }

    /// The loop at tick 0 and the motion it runs.
    pub(crate) fn closed_loop(&self) -> (ClosedLoop, Motion) {
        self.closed_loop_with(self.loop_config())
    }

    fn closed_loop_with(&self, config: LoopConfig) -> (ClosedLoop, Motion) {
        // From rest at the trajectory's start, or (`start_q`) from a hold, as the live server
        // runs it: the return cubic from (1, 1), a transfer cubic first where needed.
        match self.start_q {
            None => {
                let cl = ClosedLoop::new(config, self.trajectory);
                (cl, *cl.motion())
            }
            Some(q) => {
                let mut cl = ClosedLoop::holding(config, q);
                let m = cl.start_motion(self.trajectory);
                (cl, m)
            }
        }
    }

    /// Number of rows the run records: samples k = 0 … N with t_N = duration.
    pub(crate) fn rows(&self) -> u64 {
        (self.duration / DT).round() as u64 + 1
    }

    /// Runs the experiment, calling `on_sample` for every recorded row, and returns the report.
    /// A divergence stops the run at that sample (the row is passed with `diverged` set).
    pub fn run(&self, mut on_sample: impl FnMut(&Sample)) -> Report {
        let mut run = Run::new(self);
        while !run.is_done() {
            on_sample(&run.tick());
        }
        run.report()
    }
}

/// One experiment under way: its closed loop, gains, metrics and the rows still to record.
/// [`Experiment::run`] drives it one tick at a time; `lockstep` drives several at once,
/// integrating their plants as the lanes of one batch.
#[derive(Debug, Clone)]
pub(crate) struct Run {
    cl: ClosedLoop,
    gains: Gains,
    metrics: MetricsTracker,
    rows_left: u64,
    echo: SettingsEcho,
}

impl Run {
    /// The experiment at rest at tick 0.
    pub fn new(e: &Experiment) -> Self {
        let (cl, motion) = e.closed_loop();
        let t_m = motion.duration();
        let circle = (e.trajectory == TrajectoryKind::Circle).then_some(motion.main_offset());
        Self {
            cl,
            gains: e.settings.gains(),
            metrics: MetricsTracker::new(t_m, circle, DT)
                .with_abs_band(e.settings.settling_band_abs_mm * 1e-3),
            rows_left: e.rows(),
            echo: e.echo(),
        }
    }

    /// True once every row is recorded or the run diverged.
    pub fn is_done(&self) -> bool {
        self.rows_left == 0
    }

    /// Records the next row (sensors and controller) and returns it with the torque to hold
    /// over the sample, or `None` when this row was the last (the run is done).
    pub fn control(&mut self) -> (Sample, Option<[f64; 2]>) {
        let (s, tau) = self.cl.control(&self.gains);
        self.rows_left -= 1;
        if s.diverged.is_some() {
            self.metrics.diverged(s.t);
            self.rows_left = 0;
        } else {
            self.metrics.push(&s.metrics_input(0.0));
        }
        (s, if self.is_done() { None } else { tau })
    }

    /// The plant state the next sample integrates from.
    pub fn state(&self) -> &PlantState {
        self.cl.state()
    }

    /// Moves on to the plant state one sample later.
    pub fn advance(&mut self, state: PlantState) {
        self.cl.advance(state);
    }

    /// One whole tick with the scalar plant.
    pub fn tick(&mut self) -> Sample {
        let (s, tau) = self.control();
        if let Some(tau) = tau {
            let next = self.cl.plant().step(self.cl.state(), tau, DT);
            self.cl.advance(next);
        }
        s
    }

    /// The report of the rows recorded so far (final once [`is_done`](Self::is_done)).
    pub fn report(&self) -> Report {
        Report {
            metrics: self.metrics.report(true),
            settings: self.echo,
        }
    }
}

/// The CSV header of spec §9.
pub(crate) const CSV_HEADER: &str =
    "t,y_b,y_b_dot,q1,q2,q1_dot,q2_dot,tau1,tau2,q1_d,q2_d,tip_x,tip_y";

/// Appends one CSV row of spec §9 for `s` to `out` (full round-trip precision).
pub(crate) fn csv_row(s: &Sample, out: &mut String) {
    write_csv(&spec_columns(s), out);
}

/// The values of spec §9's CSV columns, in [`CSV_HEADER`] order.
pub(crate) fn spec_columns(s: &Sample) -> [f64; 13] {
    [
        s.t, s.y, s.y_dot, s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], s.tau[0], s.tau[1], s.q_d[0],
        s.q_d[1], s.tip[0], s.tip[1],
    ]
}

/// Appends `values` comma-separated (no newline) to `out`.
pub(crate) fn write_csv(values: &[f64], out: &mut String) {
    use std::fmt::Write;
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{v}");
    }
}

/// The `active-damping simulate …` command line of a run: the trajectory, the duration, the
/// posture it started from (`--start-q`, so a return cubic reproduces as one) and every
/// setting as its flag (all of them, so a later change of a default cannot change what it
/// reproduces). The run notebook's experiment card prints it; a test parses it back.
pub(crate) fn simulate_command(
    trajectory: TrajectoryKind,
    duration: f64,
    start_q: Option<[f64; 2]>,
    settings: &Settings,
) -> String {
    let traj = match trajectory {
        TrajectoryKind::Cubic => "cubic",
        TrajectoryKind::Circle => "circle",
    };
    // Whole ticks, inside the flag's range.
    let ticks = (duration / DT).round().max(1.0);
    let duration = ((ticks * DT) * 1e3).round() / 1e3;
    let duration = duration.clamp(limits::DURATION.min, limits::DURATION.max);
    let mut cmd = format!("active-damping simulate --trajectory {traj} --duration {duration}");
    if let Some(q) = start_q {
        cmd.push_str(&format!(" --start-q {},{}", q[0], q[1]));
    }
    let v = settings.to_json();
    for f in &FIELDS {
        cmd.push_str(&format!(
            " --{} {}",
            f.name.replace('_', "-"),
            cli_value(&v[f.name])
        ));
    }
    cmd
}

/// How a setting's value reads on the command line (pairs as `A,B`, booleans as on/off).
pub(crate) fn cli_value(v: &Value) -> String {
    match v {
        Value::Array(a) => a.iter().map(cli_value).collect::<Vec<_>>().join(","),
        Value::Bool(b) => if *b { "on" } else { "off" }.into(),
        Value::Null => "off".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
