//! A study's plan — a grid or a Monte Carlo over a base experiment — and its driver: the runs
//! of a shard (or all), built and run block by block so a study of 10⁶ runs streams in bounded
//! memory, printed as JSON lines in index order, then the summary line.

use std::io::Write;

use super::edge::{Edges, edges, linear_edges};
use super::engine;
use super::grid::{self, Axis, StudyError};
use super::monte_carlo::{MonteCarlo, Target};
use super::motion::MotionSet;
use super::output::{Row, RunLine};
use super::shard::Shard;
use super::summary::{Kind, StudyInfo, Summary, summarize};
use super::{Outcome, Point, run_motions};
use crate::experiment::Experiment;

/// Runs built and run at a time (a few hundred lockstep batches: every core stays busy).
pub const BLOCK: usize = 1024;

/// Grid or Monte Carlo.
#[derive(Debug, Clone, PartialEq)]
pub enum Design {
    /// The cartesian product of the axes.
    Grid(Vec<Axis>),
    /// Seeded samples of the spreads.
    MonteCarlo(MonteCarlo, Vec<Target>),
}

/// A validated study.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// What every run starts from.
    pub base: Experiment,
    /// What varies.
    pub design: Design,
    /// The motions each point runs (default: the base's one motion).
    pub motions: MotionSet,
}

impl Plan {
    /// A grid over `base` (validated).
    pub fn grid(base: Experiment, axes: Vec<Axis>) -> Result<Self, StudyError> {
        grid::validate(&axes, &base.settings)?;
        Ok(Self {
            motions: MotionSet::single(&base),
            base,
            design: Design::Grid(axes),
        })
    }

    /// A Monte Carlo study around `base` (validated).
    pub fn monte_carlo(base: Experiment, mc: MonteCarlo) -> Result<Self, StudyError> {
        let targets = mc.targets(&base.settings)?;
        Ok(Self {
            motions: MotionSet::single(&base),
            base,
            design: Design::MonteCarlo(mc, targets),
        })
    }

    /// The same study, each point run on every motion of `set`.
    pub fn with_motions(mut self, set: MotionSet) -> Result<Self, StudyError> {
        super::motion::validate(&set.motions, "motions")?;
        self.motions = set;
        Ok(self)
    }

    /// Simulation runs of the whole study: points × motions.
    pub fn evaluations(&self) -> usize {
        self.runs() * self.motions.motions.len()
    }

    /// True when a grid axis is Kbd.
    fn varies_kbd(&self) -> bool {
        matches!(&self.design, Design::Grid(a) if a.iter().any(|a| a.param == "kbd"))
    }

    /// The known Kbd limits of the base over the motions: linear and, when Kbd is varied,
    /// simulated (a scan; cached); `None` if cancelled.
    pub fn edges(&self, cancelled: &(dyn Fn() -> bool + Sync)) -> Option<Edges> {
        if self.varies_kbd() {
            edges(&self.base, &self.motions, cancelled)
        } else {
            Some(linear_edges(&self.base, &self.motions))
        }
    }

    /// Runs `points` on the study's motions and flags each past a limit of `known` (the
    /// base's limits hold for a point whose settings differ from the base's in Kbd only; a
    /// grid point with other settings gets its own linear limits; a Monte Carlo plant none).
    pub fn run_points(
        &self,
        points: &[Point],
        known: &Edges,
        progress: &(dyn Fn(usize) + Sync),
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Option<Vec<Outcome>> {
        let mut out = run_motions(points, &self.motions, progress, cancelled)?;
        for (o, p) in out.iter_mut().zip(points) {
            let s = p.experiment.settings;
            if !s.gains.damping {
                continue;
            }
            let mut same = self.base.settings;
            same.gains.kbd = s.gains.kbd;
            same.gains.damping = s.gains.damping;
            o.past_edge = if same == s {
                known.past(s.gains.kbd)
            } else if matches!(self.design, Design::Grid(_)) {
                linear_edges(&p.experiment, &self.motions).past(s.gains.kbd)
            } else {
                None
            };
        }
        Some(out)
    }

    /// Runs in the whole study.
    pub fn runs(&self) -> usize {
        match &self.design {
            Design::Grid(axes) => grid::runs(axes),
            Design::MonteCarlo(mc, _) => mc.runs,
        }
    }

    /// True for a one-axis grid (its lines carry today's `param` and `value`).
    pub fn one_axis(&self) -> bool {
        matches!(&self.design, Design::Grid(a) if a.len() == 1)
    }

    /// What the summary says the study is.
    pub fn info(&self) -> StudyInfo {
        match &self.design {
            Design::Grid(axes) => StudyInfo {
                kind: Kind::Grid,
                runs: self.runs(),
                vary: axes.clone(),
                monte_carlo: None,
                engine: engine::fingerprint().to_owned(),
            },
            Design::MonteCarlo(mc, _) => StudyInfo {
                kind: Kind::MonteCarlo,
                runs: self.runs(),
                vary: Vec::new(),
                monte_carlo: Some(mc.clone()),
                engine: engine::fingerprint().to_owned(),
            },
        }
    }

    /// Run `index` of the study.
    pub fn point(&self, index: usize) -> Point {
        match &self.design {
            Design::Grid(axes) => grid::point(&self.base, axes, index),
            Design::MonteCarlo(mc, targets) => mc.point(&self.base, targets, index),
        }
    }

    /// Runs the runs of `shard` (all when `None`), writes one line per run in index order and
    /// the summary line to `out`, and returns the summary. `progress(n)` is called as runs
    /// finish.
    pub fn execute(
        &self,
        shard: Option<Shard>,
        out: &mut dyn Write,
        progress: &(dyn Fn(usize) + Sync),
    ) -> std::io::Result<Summary> {
        self.execute_with(shard, out, progress, &mut |_| {})
    }

    /// [`Plan::execute`], also handing each finished run to `each` (in index order), e.g. to
    /// record the study in a run notebook.
    pub fn execute_with(
        &self,
        shard: Option<Shard>,
        out: &mut dyn Write,
        progress: &(dyn Fn(usize) + Sync),
        each: &mut dyn FnMut(&super::Outcome),
    ) -> std::io::Result<Summary> {
        let all = Shard { index: 0, count: 1 };
        let indices: Vec<usize> = shard.unwrap_or(all).indices(self.runs()).collect();
        let mut rows = Vec::with_capacity(indices.len());
        let never = || false;
        let known = self.edges(&never).expect("never cancelled");
        for block in indices.chunks(BLOCK) {
            let points: Vec<Point> = block.iter().map(|&i| self.point(i)).collect();
            let outcomes = self
                .run_points(&points, &known, progress, &never)
                .expect("never cancelled");
            for o in outcomes {
                each(&o);
                writeln!(out, "{}", RunLine::new(&o, self.one_axis()).to_json())?;
                rows.push(Row::of(&o));
            }
        }
        let summary = summarize(&self.info(), shard, &rows);
        writeln!(
            out,
            "{}",
            serde_json::to_string(&summary).expect("the summary serialises")
        )?;
        Ok(summary)
    }
}
