//! A study's plan — a grid or a Monte Carlo over a base experiment — and its driver: the runs
//! of a shard (or all), built and run block by block so a study of 10⁶ runs streams in bounded
//! memory, printed as JSON lines in index order, then the summary line.

use std::io::Write;

use super::grid::{self, Axis, StudyError};
use super::monte_carlo::{MonteCarlo, Target};
use super::output::{Row, RunLine};
use super::shard::Shard;
use super::summary::{Kind, StudyInfo, Summary, summarize};
use super::{Point, run};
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
}

impl Plan {
    /// A grid over `base` (validated).
    pub fn grid(base: Experiment, axes: Vec<Axis>) -> Result<Self, StudyError> {
        grid::validate(&axes, &base.settings)?;
        Ok(Self {
            base,
            design: Design::Grid(axes),
        })
    }

    /// A Monte Carlo study around `base` (validated).
    pub fn monte_carlo(base: Experiment, mc: MonteCarlo) -> Result<Self, StudyError> {
        let targets = mc.targets(&base.settings)?;
        Ok(Self {
            base,
            design: Design::MonteCarlo(mc, targets),
        })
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
            },
            Design::MonteCarlo(mc, _) => StudyInfo {
                kind: Kind::MonteCarlo,
                runs: self.runs(),
                vary: Vec::new(),
                monte_carlo: Some(mc.clone()),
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
        for block in indices.chunks(BLOCK) {
            let points: Vec<Point> = block.iter().map(|&i| self.point(i)).collect();
            for o in run(&points, progress) {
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
