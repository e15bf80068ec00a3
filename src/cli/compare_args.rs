//! `compare` flags: the candidates (settings patches, default the five of
//! [`crate::study::compare::DEFAULT_CANDIDATES`]), the Monte Carlo plants and the motion set,
//! turned into a [`CompareSpec`]; and the command's driver (table, then the JSON answer).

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

/// `compare`: runs it, prints the table, then the answer as one JSON line (the last line).
pub fn run(base: &Experiment, spec: &CompareSpec) -> anyhow::Result<()> {
    let r = compare::compare(base, spec).map_err(|e| anyhow::anyhow!("{e}"))?;
    print!("{}", compare::table(&r));
    for row in r.rows.iter().filter(|r| r.unavailable.is_none()) {
        println!("# {} ({}):", row.candidate.name, row.candidate.label);
        for c in row.commands.iter().chain(&row.sweep_command) {
            println!("#   {c}");
        }
    }
    println!("{}", serde_json::to_string(&r)?);
    Ok(())
}
