//! The experiment flags (trajectory, duration, start posture, settings) shared by `simulate`,
//! `sweep` and `tune`; `simulate`'s own outputs; and `analyze`'s posture and locus.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::SettingsArgs;
use crate::control::TrajectoryKind;
use crate::experiment::Experiment;
use crate::limits;
use crate::settings::SettingsError;

/// Reference motions, as the CLI spells them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrajectoryArg {
    /// The paper's joint-space cubic (0,0) → (1,1) in 2 s.
    Cubic,
    /// The paper's Cartesian circle.
    Circle,
}

impl From<TrajectoryArg> for TrajectoryKind {
    fn from(t: TrajectoryArg) -> Self {
        match t {
            TrajectoryArg::Cubic => Self::Cubic,
            TrajectoryArg::Circle => Self::Circle,
        }
    }
}

fn duration(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number; allowed: {}", limits::DURATION.allowed()))?;
    limits::DURATION.check(x)
}

/// Parses a posture `Q1,Q2` [rad] (`--start-q`, `analyze --posture`), checked by
/// [`limits::check_posture`].
fn posture(s: &str) -> Result<[f64; 2], String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v.as_deref() {
        Ok(&[a, b]) => limits::check_posture([a, b]),
        _ => Err(format!(
            "not two numbers; allowed: {}",
            limits::POSTURE_ALLOWED
        )),
    }
}

/// Experiment flags shared by `simulate` and `sweep`; defaults are the spec's.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Reference motion (default: cubic; `sweep` and `tune` given neither this nor
    /// `--start-q` run the dashboard's cycle, see `--motions`).
    #[arg(long, value_enum)]
    pub trajectory: Option<TrajectoryArg>,
    /// Run length [s], 0.002 ≤ duration ≤ 3600.
    #[arg(long, default_value = "30", value_parser = duration)]
    pub duration: f64,
    /// Rest posture q1,q2 [rad] the motion starts from, each within ±π (default: the
    /// trajectory's start). `--start-q 1,1` runs the return cubic (1,1) → (0,0).
    #[arg(long, value_parser = posture, value_name = "Q1,Q2")]
    pub start_q: Option<[f64; 2]>,
    /// The settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
}

impl ExperimentArgs {
    /// The experiment these flags describe.
    pub fn experiment(&self) -> Result<Experiment, SettingsError> {
        Ok(Experiment {
            trajectory: self.trajectory.unwrap_or(TrajectoryArg::Cubic).into(),
            duration: self.duration,
            start_q: self.start_q,
            settings: self.settings.settings()?,
        })
    }
}

/// `simulate` flags.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// The experiment.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
    /// Write spec §9's CSV columns at 500 Hz to this file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write a Rerun recording (.rrd) of the run to this file.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Record the run in a run notebook too (as `serve` does): PATH, or no value for the
    /// default one in the user's data directory.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
}

/// `analyze` flags.
#[derive(Debug, Clone, Args)]
pub struct AnalyzeArgs {
    /// Hold posture `Q1,Q2` [rad] the loop is linearised about, each within ±π (default: the
    /// cubic's end).
    #[arg(long, value_parser = posture, default_value = "1,1")]
    pub posture: [f64; 2],
    /// Root locus of Kbd: `FROM:TO:N` [1/s], N ≤ 400.
    #[arg(long, value_parser = locus)]
    pub locus: Option<crate::analysis::LocusGrid>,
    /// Also scan the simulated Kbd edge of each dashboard motion (the `edges` key, as
    /// `GET /api/edges` gives it: ≈ 130 quantised runs of 30 s on every core).
    #[arg(long)]
    pub edges: bool,
    /// The settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
}

impl AnalyzeArgs {
    /// The analysis request these flags describe.
    pub fn request(&self) -> crate::analysis::Request {
        crate::analysis::Request {
            posture: self.posture,
            locus: self.locus.map(crate::analysis::Locus::Grid),
            along_paths: true,
        }
    }
}

fn locus(s: &str) -> Result<crate::analysis::LocusGrid, String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [from, to, n] = parts[..] else {
        return Err("expected FROM:TO:N, e.g. 0:200:41".into());
    };
    let num = |v: &str| -> Result<f64, String> {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("{v:?} is not a number"))?;
        limits::KBD.check(x)
    };
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("N = {n:?} is not a whole number"))?;
    if !(1..=crate::analysis::MAX_LOCUS_POINTS).contains(&n) {
        return Err(format!(
            "N = {n} is outside 1…{}",
            crate::analysis::MAX_LOCUS_POINTS
        ));
    }
    Ok(crate::analysis::LocusGrid {
        from: num(from)?,
        to: num(to)?,
        n,
    })
}
