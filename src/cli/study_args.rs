//! The study flags: `sweep` (one axis, a grid or a Monte Carlo, sharded), `merge` and `tune`,
//! turned into a validated [`crate::study::plan::Plan`] or [`crate::study::tune::TuneSpec`].

use std::path::PathBuf;

use clap::Args;

use super::ExperimentArgs;
use crate::experiment::Experiment;
use crate::settings::Settings;
use crate::study::grid::{MAX_STEPS, StudyError};
use crate::study::job::DEFAULT_SEED;
use crate::study::tune::{DEFAULT_MARGIN, DEFAULT_ROUNDS, MAX_ROUNDS};

/// The flag of a study's `field` (`vary[0].steps` → `--vary`, `tune.margin` → `--margin`);
/// `monte_carlo` is `plants`' flag (`--monte-carlo` for sweep, `--robust` for tune).
fn flag_of(field: &str, plants: &str) -> String {
    let top = field.split(['.', '[']).next().unwrap_or(field);
    match top {
        "tune" => format!("--{}", field.trim_start_matches("tune.").replace('_', "-")),
        "monte_carlo" => plants.into(),
        t => format!("--{}", t.replace('_', "-")),
    }
}

/// `e` as `(flag, message)` for a usage error.
fn usage(e: StudyError, plants: &str) -> (String, String) {
    (flag_of(&e.field, plants), e.message)
}

/// The motion-set flags of `sweep` and `tune`.
#[derive(Debug, Clone, Args)]
pub struct MotionArgs {
    /// The motions every point runs, TRAJECTORY[@Q1,Q2],… (`cubic@0,0`: (0,0) → (1,1);
    /// `cubic@1,1`: the return cubic; `circle@0,0`: the circle with its transfer move).
    /// Default: the dashboard's cycle cubic@0,0,cubic@1,1,circle@0,0 — unless --trajectory or
    /// --start-q is given, which names the one motion.
    #[arg(long, value_name = "MOTIONS", conflicts_with_all = ["trajectory", "start_q"])]
    pub motions: Option<String>,
    /// How a point's motions make one objective: the worst motion's, or the mean.
    #[arg(long, value_enum, default_value = "worst")]
    pub aggregate: crate::study::motion::Aggregate,
}

impl MotionArgs {
    /// The motion set: `--motions`, else the one motion `--trajectory`/`--start-q` name,
    /// else the dashboard's cycle.
    pub fn set(
        &self,
        experiment: &ExperimentArgs,
        base: &Experiment,
    ) -> Result<crate::study::motion::MotionSet, (String, String)> {
        use crate::study::motion::{Motion, MotionSet};
        let motions = match &self.motions {
            Some(s) => Motion::parse_list(s, "motions").map_err(|e| usage(e, "--motions"))?,
            None if experiment.trajectory.is_some() || experiment.start_q.is_some() => {
                vec![Motion::of(base)]
            }
            None => MotionSet::default().motions,
        };
        Ok(MotionSet {
            motions,
            aggregate: self.aggregate,
        })
    }
}

/// `sweep` flags: one axis (`--param/--from/--to/--steps`, the shorthand of one `--vary`), a
/// grid (`--vary` repeated) or a Monte Carlo (`--monte-carlo N --spread … --seed S`); any of
/// them sharded with `--shard I/N`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Setting to vary: any numeric setting (kbd, filter_hz, base_stiffness, …) or one joint of
    /// a pair (kp1, kp2, kd1, kd2, mhat1, mhat2); kebab-case works too.
    #[arg(long, requires_all = ["from", "to", "steps"], conflicts_with_all = ["vary", "monte_carlo"])]
    pub param: Option<String>,
    /// First value (inside the setting's range).
    #[arg(long, requires = "param")]
    pub from: Option<f64>,
    /// Last value (inside the setting's range).
    #[arg(long, requires = "param")]
    pub to: Option<f64>,
    /// Number of values, 1 ≤ steps ≤ 10000.
    #[arg(long, requires = "param", value_parser = clap::value_parser!(u32).range(1..=MAX_STEPS as i64))]
    pub steps: Option<u32>,
    /// A grid axis NAME=FROM:TO:N (same names as --param); repeat for a grid, e.g.
    /// `--vary kbd=0:120:4 --vary kp1=20:40:3` (12 runs, the last axis fastest).
    #[arg(long, value_name = "NAME=FROM:TO:N", conflicts_with = "monte_carlo")]
    pub vary: Vec<String>,
    /// Monte Carlo: N runs with the settings of --spread drawn around the base.
    #[arg(long, value_name = "N", requires = "spread")]
    pub monte_carlo: Option<usize>,
    /// Relative uniform spreads NAME=F,… (0 ≤ F < 1; a pair such as mhat spreads both joints),
    /// e.g. base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5.
    #[arg(long, value_name = "NAME=F,…", requires = "monte_carlo")]
    pub spread: Option<String>,
    /// Seed of the Monte Carlo samples (same seed, byte-identical output).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Run only slice I of N (0 ≤ I < N): runs whose index is I mod N; `merge` joins the slices.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Record the study in a run notebook too (as server jobs are): PATH, or no value for the
    /// default one in the user's data directory.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
    /// The motion set.
    #[command(flatten)]
    pub motion_set: MotionArgs,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl SweepArgs {
    /// Checks the shorthand `--param`, `--from` and `--to` against `base`: `Err((flag, message))`.
    fn validate_shorthand(
        &self,
        base: &Settings,
        param: &str,
    ) -> Result<(), (&'static str, String)> {
        crate::settings::numeric_target(param)
            .map_err(|e| ("--param", format!("{}; allowed: {}", e.message, e.allowed)))?;
        for (flag, v) in [("--from", self.from), ("--to", self.to)] {
            base.with_number(param, v.unwrap_or_default())
                .map_err(|e| (flag, format!("{}; allowed: {}", e.message, e.allowed)))?;
        }
        Ok(())
    }

    /// The study these flags describe over `base`: `Err((flag, message))` on bad input.
    pub fn plan(&self, base: Experiment) -> Result<crate::study::plan::Plan, (String, String)> {
        let set = self.motion_set.set(&self.experiment, &base)?;
        let base = set.motions[0].apply(&base);
        let plan = self.plan_of(base)?;
        plan.with_motions(set)
            .map_err(|e| usage(e, "--monte-carlo"))
    }

    fn plan_of(&self, base: Experiment) -> Result<crate::study::plan::Plan, (String, String)> {
        use crate::study::grid::Axis;
        use crate::study::monte_carlo::{MonteCarlo, parse_spread};
        use crate::study::plan::Plan;
        let err = |e: StudyError| usage(e, "--monte-carlo");
        if let Some(n) = self.monte_carlo {
            let spread = parse_spread(self.spread.as_deref().unwrap_or_default()).map_err(err)?;
            let mc = MonteCarlo {
                runs: n,
                seed: self.seed,
                spread,
            };
            return Plan::monte_carlo(base, mc).map_err(err);
        }
        let axes = match &self.param {
            Some(p) => {
                let param = p.replace('-', "_");
                self.validate_shorthand(&base.settings, &param)
                    .map_err(|(f, m)| (f.to_string(), m))?;
                let axis = Axis {
                    param,
                    from: self.from.unwrap_or_default(),
                    to: self.to.unwrap_or_default(),
                    steps: self.steps.unwrap_or(1),
                };
                // Every value in between too (an integer setting needs whole steps).
                axis.validate(&base.settings, "steps").map_err(err)?;
                vec![axis]
            }
            None if self.vary.is_empty() => {
                return Err((
                    "--vary".into(),
                    "give --vary NAME=FROM:TO:N (repeatable), --param/--from/--to/--steps, or --monte-carlo N --spread …".into(),
                ));
            }
            None => self
                .vary
                .iter()
                .map(|s| Axis::parse(s))
                .collect::<Result<Vec<_>, _>>()
                .map_err(err)?,
        };
        Plan::grid(base, axes).map_err(err)
    }

    /// The `--shard` slice, if given.
    pub fn shard(&self) -> Result<Option<crate::study::shard::Shard>, (String, String)> {
        self.shard
            .as_deref()
            .map(crate::study::shard::Shard::parse)
            .transpose()
            .map_err(|e| usage(e, "--monte-carlo"))
    }
}

/// `merge` arguments.
#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The shard outputs (`sweep --shard I/N` stdout), in any order.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// `tune` flags.
#[derive(Debug, Clone, Args)]
pub struct TuneArgs {
    /// A searched range NAME=FROM:TO[:N] (N points in the coarse grid, default 33 for one axis,
    /// 9 each for more); repeatable, e.g.
    /// `--vary kbd=0:200 --vary kp1=20:40:5`.
    #[arg(long, value_name = "NAME=FROM:TO[:N]", required = true)]
    pub vary: Vec<String>,
    /// What to minimise.
    #[arg(long, value_enum, default_value = "settling_time")]
    pub objective: crate::study::tune::Objective,
    /// Largest allowed max |τ| [N m].
    #[arg(long, value_name = "N·m")]
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m] (circle runs).
    #[arg(long, value_name = "m")]
    pub max_tip_dev: Option<f64>,
    /// Keep Kbd at least this fraction below the stability limit, 0 ≤ F < 1 (0: to the edge).
    #[arg(long, default_value_t = DEFAULT_MARGIN)]
    pub margin: f64,
    /// Optimise the p95 over N Monte Carlo plants (spreads from --spread).
    #[arg(long, value_name = "N")]
    pub robust: Option<usize>,
    /// Spreads of the robust plants NAME=F,…
    #[arg(
        long,
        value_name = "NAME=F,…",
        default_value_t = crate::study::monte_carlo::default_spread_text()
    )]
    pub spread: String,
    /// Seed of the robust plants.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Refinement rounds after the coarse grid, 0 ≤ rounds ≤ 20.
    #[arg(long, default_value_t = DEFAULT_ROUNDS, value_parser = clap::value_parser!(u32).range(0..=MAX_ROUNDS as i64))]
    pub rounds: u32,
    /// Record the study in a run notebook too (as server jobs are): PATH, or no value for the
    /// default one in the user's data directory.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
    /// The motion set.
    #[command(flatten)]
    pub motion_set: MotionArgs,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl TuneArgs {
    /// The tuner's spec over `base`, validated: `Err((flag, message))` on bad input.
    pub fn spec(
        &self,
        base: &Experiment,
    ) -> Result<crate::study::tune::TuneSpec, (String, String)> {
        use crate::study::grid::Axis;
        use crate::study::monte_carlo::{MonteCarlo, parse_spread};
        let err = |e: StudyError| usage(e, "--robust");
        let default_points = crate::study::tune::default_points(self.vary.len());
        let axes = self
            .vary
            .iter()
            .map(|s| {
                let full = if s.matches(':').count() == 1 {
                    format!("{s}:{default_points}")
                } else {
                    s.clone()
                };
                Axis::parse(&full)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(err)?;
        for (flag, v) in [
            ("--max-tau", self.max_tau),
            ("--max-tip-dev", self.max_tip_dev),
        ] {
            if v.is_some_and(|x| !(x.is_finite() && x > 0.0)) {
                return Err((flag.into(), "allowed: a finite number > 0".into()));
            }
        }
        let robust = match self.robust {
            Some(n) => Some(MonteCarlo {
                runs: n,
                seed: self.seed,
                spread: parse_spread(&self.spread).map_err(err)?,
            }),
            None => None,
        };
        let spec = crate::study::tune::TuneOptions {
            objective: self.objective,
            max_tau: self.max_tau,
            max_tip_dev: self.max_tip_dev,
            margin: self.margin,
            rounds: self.rounds as usize,
        }
        .spec(axes, robust, self.motion_set.set(&self.experiment, base)?);
        spec.validate(base).map_err(err)?;
        Ok(spec)
    }
}

#[cfg(test)]
mod tests {
    use super::flag_of;

    #[test]
    fn a_study_field_names_its_flag() {
        for (field, plants, flag) in [
            ("vary", "--monte-carlo", "--vary"),
            ("vary[0].steps", "--monte-carlo", "--vary"),
            ("steps", "--monte-carlo", "--steps"),
            ("spread", "--robust", "--spread"),
            ("monte_carlo", "--monte-carlo", "--monte-carlo"),
            ("monte_carlo", "--robust", "--robust"),
            ("tune.margin", "--robust", "--margin"),
            ("tune.max_tau", "--robust", "--max-tau"),
            ("shard", "--monte-carlo", "--shard"),
        ] {
            assert_eq!(flag_of(field, plants), flag, "{field}");
        }
    }
}
