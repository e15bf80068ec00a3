//! `compare` flags: the candidates (settings patches, default the five of
//! [`crate::study::compare::DEFAULT_CANDIDATES`]), the Monte Carlo plants and the motion set,
//! turned into a [`CompareSpec`]. The driver (table, JSON answer, notebook) is
//! `study_run::compare`.

use clap::Args;

use super::ExperimentArgs;
use super::study_args::MotionArgs;
use crate::experiment::Experiment;
use crate::study::compare::{self, CompareSpec};
use crate::study::job::DEFAULT_SEED;
use crate::study::monte_carlo::{MonteCarlo, parse_spread};

fn default_spread() -> String {
    compare::DEFAULT_SPREADS
        .iter()
        .map(|(n, f)| format!("{n}={f}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// `compare` flags.
#[derive(Debug, Clone, Args)]
pub struct CompareArgs {
    /// A candidate NAME={JSON settings patch}, e.g. `pd={"damping": false}`; repeatable.
    /// Default: Lew–Moon at its tuned Kbd, scheduled Lew–Moon, LQG, ZV + PD only, ZVD + Lew–Moon.
    #[arg(long = "candidate", value_name = "NAME=JSON")]
    pub candidates: Vec<String>,
    /// Monte Carlo plants per candidate (0: nominal only).
    #[arg(long, default_value_t = compare::DEFAULT_RUNS)]
    pub runs: usize,
    /// Spreads of the plants NAME=F,…
    #[arg(long, value_name = "NAME=F,…", default_value_t = default_spread())]
    pub spread: String,
    /// Seed of the plants.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// The motion set.
    #[command(flatten)]
    pub motion_set: MotionArgs,
    /// Record the comparison in a run notebook too (as server jobs are): PATH, or no value for
    /// the default one in the user's data directory.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
    /// The base experiment (the candidates patch its settings).
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl CompareArgs {
    /// The comparison over `base`: `Err((flag, message))` on bad input.
    pub fn spec(&self, base: &Experiment) -> Result<CompareSpec, (String, String)> {
        let candidates = if self.candidates.is_empty() {
            compare::default_candidates()
        } else {
            self.candidates
                .iter()
                .map(|s| compare::parse_candidate(s))
                .collect::<Result<_, _>>()
                .map_err(|e| ("--candidate".to_string(), e.message))?
        };
        let spread = parse_spread(&self.spread).map_err(|e| ("--spread".into(), e.message))?;
        Ok(CompareSpec {
            candidates,
            motions: self.motion_set.set(&self.experiment, base)?,
            plants: MonteCarlo {
                runs: self.runs,
                seed: self.seed,
                spread,
            },
        })
    }
}
