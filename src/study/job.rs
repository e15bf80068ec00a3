//! A study job as the server queues it: its kind, its validated work over a base experiment,
//! the request it echoes (every default filled in) and the budget one server job stays within.
//! No I/O and no wire format: the server's body parser builds these from JSON.

use serde::Serialize;

use super::compare::{self, Candidate, CompareSpec};
use super::grid::{Axis, StudyError};
use super::monte_carlo::MonteCarlo;
use super::motion::{Aggregate, Motion, MotionSet};
use super::plan::Plan;
use super::tune::{self, TuneOptions, TuneSpec};
use crate::control::TrajectoryKind;
use crate::experiment::Experiment;
use crate::limits::Limit;
use crate::settings::Settings;

/// Most runs one server job may make (a grid's or Monte Carlo's runs, or the tuner's
/// evaluations at most): bounds the job's result memory.
pub const MAX_JOB_RUNS: usize = 10_000;
/// Most simulated seconds one server job may cost (runs × duration) [s].
pub const MAX_JOB_SIM_SECONDS: f64 = 500_000.0;
/// Run length of a server job's runs [s].
pub const JOB_DURATION: Limit = Limit {
    name: "duration",
    min: 0.002,
    max: 600.0,
    unit: "s",
    step: 1.0,
};
/// Run length of a server job's runs when none is asked for [s].
pub const DEFAULT_JOB_DURATION: f64 = 20.0;
/// Largest seed (2⁵³ − 1: every whole number up to it is exact in JSON's doubles).
pub const MAX_SEED: u64 = (1 << 53) - 1;
pub use super::monte_carlo::DEFAULT_SEED;
/// Most axes of a grid job.
pub const MAX_AXES: usize = 3;

/// What a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// A grid of one to three axes (a 1-D sweep is a one-axis grid).
    Grid,
    /// Monte Carlo samples around the base.
    MonteCarlo,
    /// The auto-tuner.
    Tune,
    /// Damping strategies side by side (`study::compare`).
    Compare,
}

impl JobKind {
    /// Every kind.
    pub const ALL: [Self; 4] = [Self::Grid, Self::MonteCarlo, Self::Tune, Self::Compare];

    /// Its name on the wire and in the notebook (`grid`, `monte_carlo`, `tune`, `compare`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Grid => "grid",
            Self::MonteCarlo => "monte_carlo",
            Self::Tune => "tune",
            Self::Compare => "compare",
        }
    }

    /// The kind named `name`.
    pub fn named(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// What the job runs.
#[derive(Debug, Clone, PartialEq)]
// One per job, built once and moved rarely: its size does not matter.
#[allow(clippy::large_enum_variant)]
pub enum Work {
    /// A grid or Monte Carlo study.
    Study(Plan),
    /// The tuner.
    Tune(TuneSpec),
    /// A comparison of candidates.
    Compare(CompareSpec),
}

/// The request as the job understood it: every default filled in, the full base settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobRequest {
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// Grid axes, or the tuner's ranges (`steps` = points per axis of its coarse grid).
    pub vary: Vec<Axis>,
    /// The Monte Carlo study, the tuner's robust plants, or a comparison's plants (`runs`
    /// 0: nominal only).
    pub monte_carlo: Option<MonteCarlo>,
    /// Run length [s].
    pub duration: f64,
    /// Reference motion.
    pub trajectory: TrajectoryKind,
    /// Rest posture the motion starts from [rad] (`null`: the trajectory's start).
    pub start_q: Option<[f64; 2]>,
    /// The motions every point runs (`trajectory` and `start_q` are the first one's).
    pub motions: Vec<Motion>,
    /// How the motions' results aggregate (worst or mean).
    pub aggregate: Aggregate,
    /// The base settings (the live settings when the job was posted, with the patch).
    pub settings: Settings,
    /// The tuner's options (tune jobs).
    pub tune: Option<TuneOptions>,
    /// The candidates (compare jobs only; the key is absent for the others).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidates: Option<Vec<Candidate>>,
}

/// A validated job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// What every run starts from.
    pub base: Experiment,
    /// What runs.
    pub work: Work,
    /// The request, normalised.
    pub request: JobRequest,
}

impl JobSpec {
    /// The job over `base`: a grid (`vary`), a Monte Carlo (`monte_carlo`) or, with `tune`,
    /// the tuner over the `vary` ranges (robustly over `monte_carlo`'s plants if given), each
    /// point on every motion of `motions`; checked against the settings' ranges and the
    /// server job's budget (runs × motions).
    pub fn new(
        base: Experiment,
        vary: Option<Vec<Axis>>,
        monte_carlo: Option<MonteCarlo>,
        tune: Option<TuneOptions>,
        motions: MotionSet,
    ) -> Result<Self, StudyError> {
        super::motion::validate(&motions.motions, "motions")?;
        let base = motions.motions[0].apply(&base);
        let with = |p: Plan| p.with_motions(motions.clone());
        let (kind, work) = match (tune, vary.clone(), monte_carlo.clone()) {
            (Some(t), Some(axes), robust) => {
                let spec = t.spec(axes, robust, motions.clone());
                spec.validate(&base)?;
                (JobKind::Tune, Work::Tune(spec))
            }
            (Some(_), None, _) => {
                return Err(StudyError::new(
                    "vary",
                    "a tune job needs vary (the ranges searched)",
                ));
            }
            (None, Some(_), Some(_)) => {
                return Err(StudyError::new(
                    "vary",
                    "give vary (a grid) or monte_carlo, not both (both only with tune)",
                ));
            }
            (None, Some(axes), None) => {
                (JobKind::Grid, Work::Study(with(Plan::grid(base, axes)?)?))
            }
            (None, None, Some(mc)) => (
                JobKind::MonteCarlo,
                Work::Study(with(Plan::monte_carlo(base, mc)?)?),
            ),
            (None, None, None) => {
                return Err(StudyError::new(
                    "vary",
                    "give vary (a grid), monte_carlo with spread, or tune",
                ));
            }
        };
        let request = JobRequest {
            kind,
            vary: vary.unwrap_or_default(),
            monte_carlo,
            duration: base.duration,
            trajectory: base.trajectory,
            start_q: base.start_q,
            motions: motions.motions.clone(),
            aggregate: motions.aggregate,
            settings: base.settings,
            tune,
            candidates: None,
        };
        let spec = Self {
            base,
            work,
            request,
        };
        spec.within_budget()?;
        Ok(spec)
    }

    /// A comparison over `base` (its settings and duration; each motion replaces its
    /// trajectory): every candidate must run in this build (`candidates[i]` names one that
    /// cannot), the plants' spreads must be valid, and the job within the server's budget
    /// (candidates × (1 + runs) × motions).
    pub fn compare(base: Experiment, spec: CompareSpec) -> Result<Self, StudyError> {
        super::motion::validate(&spec.motions.motions, "motions")?;
        let base = spec.motions.motions[0].apply(&base);
        if spec.candidates.is_empty() || spec.candidates.len() > compare::MAX_CANDIDATES {
            return Err(StudyError::new(
                "candidates",
                format!("give 1…{} candidates", compare::MAX_CANDIDATES),
            ));
        }
        for (i, c) in spec.candidates.iter().enumerate() {
            compare::candidate_settings(&base.settings, c)
                .map_err(|why| StudyError::new(&format!("candidates[{i}]"), why))?;
        }
        if spec.plants.runs > compare::MAX_COMPARE_RUNS {
            return Err(StudyError::new(
                "runs",
                format!(
                    "runs = {} is more than {}",
                    spec.plants.runs,
                    compare::MAX_COMPARE_RUNS
                ),
            ));
        }
        if spec.plants.runs > 0 {
            spec.plants.targets(&base.settings)?;
        }
        let request = JobRequest {
            kind: JobKind::Compare,
            vary: Vec::new(),
            monte_carlo: Some(spec.plants.clone()),
            duration: base.duration,
            trajectory: base.trajectory,
            start_q: base.start_q,
            motions: spec.motions.motions.clone(),
            aggregate: spec.motions.aggregate,
            settings: base.settings,
            tune: None,
            candidates: Some(spec.candidates.clone()),
        };
        let job = Self {
            base,
            work: Work::Compare(spec),
            request,
        };
        job.within_budget()?;
        Ok(job)
    }

    /// Grid, Monte Carlo, tune or compare.
    pub fn kind(&self) -> JobKind {
        self.request.kind
    }

    /// Simulation runs the job makes, points × motions (the tuner: at most, its limit scan
    /// aside).
    pub fn total(&self) -> usize {
        match &self.work {
            Work::Study(p) => p.evaluations(),
            Work::Tune(t) => tune::max_evaluations(t),
            Work::Compare(c) => compare::evaluations(&self.base.settings, c),
        }
    }

    /// At most [`MAX_JOB_RUNS`] runs and [`MAX_JOB_SIM_SECONDS`] simulated seconds.
    fn within_budget(&self) -> Result<(), StudyError> {
        let total = self.total();
        let duration = self.base.duration;
        if total > MAX_JOB_RUNS {
            let field = match self.kind() {
                JobKind::MonteCarlo => "monte_carlo",
                JobKind::Compare => "runs",
                _ => "vary",
            };
            return Err(StudyError::new(
                field,
                format!(
                    "the job would make {total} runs; a server job makes at most {MAX_JOB_RUNS} (use the CLI, or shards, for more)"
                ),
            )
            .allowing(format!("runs ≤ {MAX_JOB_RUNS}")));
        }
        if total as f64 * duration > MAX_JOB_SIM_SECONDS {
            return Err(StudyError::new(
                "duration",
                format!(
                    "the job would simulate {:.0} s ({total} runs × {duration} s); a server job simulates at most {MAX_JOB_SIM_SECONDS:.0} s",
                    total as f64 * duration
                ),
            )
            .allowing(format!("runs × duration ≤ {MAX_JOB_SIM_SECONDS:.0} s")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(steps: u32) -> Axis {
        Axis {
            param: "kbd".into(),
            from: 0.0,
            to: 100.0,
            steps,
        }
    }

    fn one() -> MotionSet {
        MotionSet::single(&Experiment::default())
    }

    #[test]
    fn the_budget_counts_every_motion() {
        let set = JobSpec::new(
            base(5.0),
            Some(vec![axis(3)]),
            None,
            None,
            MotionSet::default(),
        )
        .unwrap();
        assert_eq!(set.total(), 9);
        assert_eq!(set.request.motions.len(), 3);
        let e = JobSpec::new(
            base(100.0),
            Some(vec![axis(2000)]),
            None,
            None,
            MotionSet::default(),
        )
        .unwrap_err();
        assert_eq!(e.field, "duration");
    }

    fn base(duration: f64) -> Experiment {
        Experiment {
            duration,
            ..Default::default()
        }
    }

    #[test]
    fn the_kind_follows_what_is_given() {
        let grid = JobSpec::new(base(5.0), Some(vec![axis(3)]), None, None, one()).unwrap();
        assert_eq!((grid.kind(), grid.total()), (JobKind::Grid, 3));
        assert_eq!(grid.request.duration, 5.0);
        let tune = JobSpec::new(
            base(5.0),
            Some(vec![axis(9)]),
            None,
            Some(TuneOptions::default()),
            one(),
        )
        .unwrap();
        assert_eq!(tune.kind(), JobKind::Tune);
        assert_eq!(tune.request.tune.unwrap().margin, tune::DEFAULT_MARGIN);
        let none = JobSpec::new(base(5.0), None, None, None, one()).unwrap_err();
        assert_eq!(none.field, "vary");
    }

    #[test]
    fn a_comparison_counts_candidates_plants_and_motions_and_names_what_cannot_run() {
        let spec = CompareSpec::default();
        let job = JobSpec::compare(base(5.0), spec.clone()).unwrap();
        assert_eq!(job.kind(), JobKind::Compare);
        assert_eq!(job.total(), 5 * (1 + compare::DEFAULT_RUNS) * 3);
        let mut odd = spec.clone();
        odd.candidates[1].patch = serde_json::json!({"no_such_setting": 1});
        let e = JobSpec::compare(base(5.0), odd).unwrap_err();
        assert_eq!(e.field, "candidates[1]");
        let mut many = spec;
        many.plants.runs = 700;
        let e = JobSpec::compare(base(5.0), many).unwrap_err();
        assert_eq!(e.field, "runs");
    }

    #[test]
    fn the_budget_names_the_field_and_what_is_allowed() {
        let e = JobSpec::new(
            base(1.0),
            Some(vec![axis(200), {
                let mut a = axis(200);
                a.param = "kp1".into();
                a.from = 10.0;
                a.to = 40.0;
                a
            }]),
            None,
            None,
            one(),
        )
        .unwrap_err();
        assert_eq!(
            (e.field.as_str(), e.allowed.as_deref()),
            ("vary", Some("runs ≤ 10000"))
        );
        let e = JobSpec::new(base(100.0), Some(vec![axis(9000)]), None, None, one()).unwrap_err();
        assert_eq!(
            (e.field.as_str(), e.allowed.as_deref()),
            ("duration", Some("runs × duration ≤ 500000 s"))
        );
    }
}
