//! Headless experiments: one closed-loop run from rest, its metrics and the report JSON of
//! spec §9. Pure and deterministic: the same experiment gives bit-identical rows.

use serde::Serialize;

use crate::closed_loop::{ClosedLoop, DT, Sample};
use crate::control::TrajectoryKind;
use crate::metrics::{Metrics, MetricsTracker};
use crate::settings::Settings;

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
    pub fn echo(&self) -> SettingsEcho {
        SettingsEcho {
            trajectory: self.trajectory,
            duration_s: self.duration,
            start_q: self.start_q,
            settings: self.settings,
        }
    }

    /// Number of rows the run records: samples k = 0 … N with t_N = duration.
    pub fn rows(&self) -> u64 {
        (self.duration / DT).round() as u64 + 1
    }

    /// Runs the experiment, calling `on_sample` for every recorded row, and returns the report.
    /// A divergence stops the run at that sample (the row is passed with `diverged` set).
    pub fn run(&self, mut on_sample: impl FnMut(&Sample)) -> Report {
        let config = self.settings.loop_config();
        let (mut cl, motion) = match self.start_q {
            None => {
                let cl = ClosedLoop::new(config, self.trajectory);
                (cl, *cl.motion())
            }
            Some(q) => {
                let mut cl = ClosedLoop::holding(config, q);
                let m = cl.start_motion(self.trajectory);
                (cl, m)
            }
        };
        let gains = self.settings.gains();
        let t_m = motion.duration();
        let circle = (self.trajectory == TrajectoryKind::Circle).then_some(motion.main_offset());
        let mut metrics = MetricsTracker::new(t_m, circle, DT);
        for _ in 0..self.rows() {
            let s = cl.tick(&gains);
            on_sample(&s);
            if s.diverged.is_some() {
                metrics.diverged(s.t);
                break;
            }
            metrics.push(&s.metrics_input(0.0));
        }
        Report {
            metrics: metrics.report(true),
            settings: self.echo(),
        }
    }
}

/// The CSV header of spec §9.
pub const CSV_HEADER: &str = "t,y_b,y_b_dot,q1,q2,q1_dot,q2_dot,tau1,tau2,q1_d,q2_d,tip_x,tip_y";

/// Appends one CSV row of spec §9 for `s` to `out` (full round-trip precision).
pub fn csv_row(s: &Sample, out: &mut String) {
    write_csv(&spec_columns(s), out);
}

/// The values of spec §9's CSV columns, in [`CSV_HEADER`] order.
pub fn spec_columns(s: &Sample) -> [f64; 13] {
    [
        s.t, s.y, s.y_dot, s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], s.tau[0], s.tau[1], s.q_d[0],
        s.q_d[1], s.tip[0], s.tip[1],
    ]
}

/// Appends `values` comma-separated (no newline) to `out`.
pub fn write_csv(values: &[f64], out: &mut String) {
    use std::fmt::Write;
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{v}");
    }
}
