//! The tuner's staged robust evaluation: a grid's robust points run on their Monte Carlo plants
//! in stages, each stopping once it cannot beat the best point known, with the answer of
//! running every point on all its plants. It declares the [`Candidate`] it hands back and the
//! [`Rules`] it judges runs by, so that it needs nothing from the search in `tune.rs` (which
//! calls it): the two do not import each other.

use crate::study::monte_carlo::{MonteCarlo, Target};
use crate::study::motion::MotionSet;
use crate::study::summary::{percentiles, rank};
use crate::study::{Outcome, Point, run_motions};

/// One evaluated candidate.
#[derive(Debug, Clone)]
pub(super) struct Candidate {
    pub(super) values: Vec<(String, f64)>,
    pub(super) nominal: Outcome,
    pub(super) objective: Option<f64>,
    /// Robust and run on every plant: each plant's objective (∞ for none), by plant index.
    pub(super) plants: Option<Vec<f64>>,
}

/// How the tuner judges a point's runs (its spec implements it): the motions each run makes,
/// whether a run keeps within the constraints, and a run's objective (`None`: none).
pub(super) trait Rules {
    /// The motions every run makes.
    fn motions(&self) -> &MotionSet;
    /// Whether the run keeps within the constraints.
    fn within(&self, o: &Outcome) -> bool;
    /// The run's objective, aggregated over its motions.
    fn objective(&self, o: &Outcome) -> Option<f64>;
}

/// Monte Carlo plants each robust point runs first; every later stage runs four times as many.
const FIRST_STAGE: usize = 2;

/// A robust point under evaluation: its nominal run and the Monte Carlo plants run so far.
struct Staged {
    point: Point,
    targets: Vec<Target>,
    nominal: Option<Outcome>,
    /// The plants run, by index, each with its objective (∞ for none).
    samples: Vec<(usize, Outcome, f64)>,
    /// Plants it should have run after the next stage.
    goal: usize,
    /// `Some(objective)` once decided: the p95 over all its plants, or `None` (outside the
    /// constraints, or provably not better than a point already known).
    decided: Option<Option<f64>>,
}

/// The robust candidates of `fresh` (in grid order), evaluated in stages so that the answer
/// is the one running every point on all its plants gives, with fewer runs.
///
/// First every nominal run and a few plants of every point. A point stops as soon as a run
/// leaves the constraints (its objective is then none whatever the others give), or as soon
/// as enough of its plants are slower than a known objective `b`: the nearest-rank p95 of
/// `n` plants exceeds `b` once `n − rank` of them do, so the point cannot be strictly better —
/// and cannot win a tie either when `b` belongs to a point the search looks at before it
/// (an earlier round's `best`, or a point earlier in this grid), where reaching `b` suffices.
/// Plants run slowest first as the best point so far saw them (`best`'s plants): a neighbour
/// that is worse is worse on those plants first. While no objective is known, the most
/// promising point runs all its plants alone to give one.
pub(super) fn robust(
    rules: &impl Rules,
    mc: &MonteCarlo,
    fresh: Vec<Point>,
    evaluations: &mut usize,
    best: Option<(f64, &[f64])>,
    staged: bool,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Option<Vec<Candidate>> {
    let n = mc.runs;
    let enough = n - rank(0.95, n);
    let earlier = best.map(|b| b.0);
    // Plant indices slowest first at the best point known.
    let order_of = |plants: Option<&[f64]>| -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        if let Some(p) = plants {
            order.sort_by(|&a, &b| p[b].total_cmp(&p[a]).then(a.cmp(&b)));
        }
        order
    };
    let mut order = order_of(best.map(|b| b.1));
    // Each plant's objective (∞ for none) by plant index, of a point run on all its plants.
    let plants_of = |s: &Staged| {
        let mut plants = vec![0.0; n];
        for x in &s.samples {
            plants[x.0] = x.2;
        }
        plants
    };
    // This grid's finished points: (position in `fresh`, objective).
    let mut found: Vec<(usize, f64)> = Vec::new();
    let mut st: Vec<Staged> = fresh
        .into_iter()
        .map(|point| Staged {
            targets: mc
                .targets(&point.experiment.settings)
                .expect("validated against the base; the search stays inside the ranges"),
            point,
            nominal: None,
            samples: Vec::new(),
            goal: if staged {
                FIRST_STAGE.max(enough).min(n)
            } else {
                n
            },
            decided: None,
        })
        .collect();
    loop {
        let mut runs: Vec<Point> = Vec::new();
        let mut owner: Vec<(usize, Option<usize>)> = Vec::new();
        for (i, s) in st.iter().enumerate().filter(|(_, s)| s.decided.is_none()) {
            if s.nominal.is_none() {
                runs.push(s.point.clone());
                owner.push((i, None));
            }
            let todo = order
                .iter()
                .filter(|&&j| !s.samples.iter().any(|x| x.0 == j))
                .take(s.goal - s.samples.len());
            for &j in todo {
                runs.push(mc.point(&s.point.experiment, &s.targets, j));
                owner.push((i, Some(j)));
            }
        }
        if runs.is_empty() {
            break;
        }
        // One parallel call per stage, so that the lane batches and the threads stay full.
        let outcomes = run_motions(&runs, rules.motions(), |_| {}, cancelled)?;
        *evaluations += runs.len() * rules.motions().motions.len();
        for ((i, plant), o) in owner.into_iter().zip(outcomes) {
            match plant {
                None => st[i].nominal = Some(o),
                Some(j) => {
                    let v = rules.objective(&o).unwrap_or(f64::INFINITY);
                    st[i].samples.push((j, o, v));
                }
            }
        }
        for (i, s) in st.iter_mut().enumerate() {
            if s.decided.is_some() {
                continue;
            }
            let ok = s.nominal.as_ref().is_some_and(|o| rules.within(o))
                && s.samples.iter().all(|x| rules.within(&x.1));
            let before = found
                .iter()
                .filter(|f| f.0 < i)
                .map(|f| f.1)
                .chain(earlier)
                .reduce(f64::min);
            let any = found.iter().map(|f| f.1).chain(earlier).reduce(f64::min);
            let slower = |pass: &dyn Fn(f64) -> bool| {
                s.samples.iter().filter(|x| pass(x.2)).count() >= enough
            };
            if !ok {
                s.decided = Some(None);
            } else if s.samples.len() == n {
                let vals: Vec<Option<f64>> = s
                    .samples
                    .iter()
                    .map(|x| Some(x.2).filter(|v| v.is_finite()))
                    .collect();
                let p95 = percentiles(&vals).p95;
                if let Some(v) = p95 {
                    if any.is_none_or(|a| v < a) {
                        order = order_of(Some(&plants_of(s)));
                    }
                    found.push((i, v));
                }
                s.decided = Some(p95);
            } else if staged
                && (any.is_some_and(|a| slower(&|v| v > a))
                    || before.is_some_and(|b| slower(&|v| v >= b)))
            {
                s.decided = Some(None);
            }
        }
        if found.is_empty() && earlier.is_none() {
            // The open point whose slowest plant so far is the fastest.
            let score = |s: &Staged| s.samples.iter().map(|x| x.2).fold(0.0, f64::max);
            if let Some(s) = st
                .iter_mut()
                .filter(|s| s.decided.is_none())
                .min_by(|a, b| score(a).total_cmp(&score(b)))
            {
                s.goal = n;
            }
        } else {
            for s in st.iter_mut().filter(|s| s.decided.is_none()) {
                s.goal = (4 * s.samples.len()).min(n);
            }
        }
    }
    Some(
        st.into_iter()
            .map(|s| Candidate {
                plants: s.decided.flatten().map(|_| plants_of(&s)),
                values: s.point.vary,
                nominal: s
                    .nominal
                    .expect("every point's nominal runs in the first stage"),
                objective: s.decided.flatten(),
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use crate::experiment::Experiment;
    use crate::study::grid::Axis;
    use crate::study::monte_carlo::MonteCarlo;
    use crate::study::motion::{Aggregate, Motion, MotionSet};
    use crate::study::tune::{Objective, TuneSpec, search};

    fn axis(param: &str, from: f64, to: f64, steps: u32) -> Axis {
        Axis {
            param: param.into(),
            from,
            to,
            steps,
        }
    }

    /// Staged robust evaluation gives exactly the answer of running every point on all its
    /// plants (the JSON equal apart from the run counts), with fewer runs: one axis on one
    /// motion, and two axes (Kbd with its edge) on a motion set.
    #[test]
    fn staged_robust_search_gives_the_exhaustive_answer() {
        let base = Experiment {
            duration: 4.0,
            ..Experiment::default()
        };
        let mc = |runs, seed| MonteCarlo {
            runs,
            seed,
            spread: crate::study::monte_carlo::parse_spread(
                &crate::study::monte_carlo::default_spread_text(),
            )
            .unwrap(),
        };
        let motions = |m: &[&str], aggregate| MotionSet {
            motions: m
                .iter()
                .map(|t| Motion::parse_list(t, "motions").unwrap()[0])
                .collect(),
            aggregate,
        };
        let specs = [
            TuneSpec {
                axes: vec![axis("kp1", 10.0, 60.0, 6)],
                objective: Objective::Peak,
                max_tau: None,
                max_tip_dev: None,
                margin: 0.2,
                robust: Some(mc(8, 3)),
                rounds: 2,
                motions: MotionSet::single(&base),
            },
            TuneSpec {
                axes: vec![axis("kp1", 15.0, 45.0, 3), axis("kbd", 20.0, 60.0, 3)],
                objective: Objective::SettlingTime,
                max_tau: Some(3.0),
                max_tip_dev: None,
                margin: 0.2,
                robust: Some(mc(5, 11)),
                rounds: 1,
                motions: motions(&["cubic@0,0", "cubic@1,1"], Aggregate::Mean),
            },
        ];
        for (k, spec) in specs.iter().enumerate() {
            // Long enough for the motion set's runs to settle.
            let base = Experiment {
                duration: [4.0, 24.0][k],
                ..base
            };
            spec.validate(&base).unwrap();
            let run = |staged| {
                let r = search(&base, spec, |_, _, _, _| {}, &|| false, staged).unwrap();
                let mut v = serde_json::to_value(&r).unwrap();
                let runs = v["evaluations"].take().as_u64().unwrap();
                // The edge scan is cached per settings: only the first search runs it.
                v["limit_evaluations"].take();
                (v, runs)
            };
            let (all, all_runs) = run(false);
            let (staged, staged_runs) = run(true);
            assert!(all["best"].is_object(), "{all}");
            assert_eq!(staged, all);
            assert!(
                staged_runs < all_runs,
                "{staged_runs} runs staged, {all_runs} exhaustive"
            );
        }
    }
}
