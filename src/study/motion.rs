//! Motion sets: the motions every point of a study is evaluated on (a trajectory and the rest
//! posture it starts from), the default — the dashboard's own cycle — and how a point's runs
//! on the set aggregate into one verdict and objective. No running here: [`super::run_motions`].

use serde::{Deserialize, Serialize};

use super::grid::StudyError;
use crate::control::TrajectoryKind;
use crate::experiment::Experiment;

/// One motion: a trajectory run from rest at a posture (`None`: the trajectory's own start).
/// Written `cubic@0,0` (the cubic (0,0) → (1,1)), `cubic@1,1` (the return cubic (1,1) →
/// (0,0), as the dashboard's second *cubic*), `circle@0,0` (the circle with its transfer move
/// from (0,0)), or just `cubic` / `circle`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// The reference motion.
    pub trajectory: TrajectoryKind,
    /// The rest posture it starts from [rad] (`None`: the trajectory's start).
    pub start_q: Option<[f64; 2]>,
}

/// The dashboard's cycle, the default motion set: cubic (0,0) → (1,1), cubic (1,1) → (0,0),
/// circle from (0,0).
pub const DASHBOARD_CYCLE: [Motion; 3] = [
    Motion {
        trajectory: TrajectoryKind::Cubic,
        start_q: Some([0.0, 0.0]),
    },
    Motion {
        trajectory: TrajectoryKind::Cubic,
        start_q: Some([1.0, 1.0]),
    },
    Motion {
        trajectory: TrajectoryKind::Circle,
        start_q: Some([0.0, 0.0]),
    },
];

/// The default set as the CLI and the API write it.
pub const DEFAULT_MOTIONS_TEXT: &str = "cubic@0,0,cubic@1,1,circle@0,0";

/// Most motions in a set.
pub const MAX_MOTIONS: usize = 8;

fn kind_name(k: TrajectoryKind) -> &'static str {
    match k {
        TrajectoryKind::Cubic => "cubic",
        TrajectoryKind::Circle => "circle",
    }
}

fn fmt_q(x: f64) -> String {
    format!("{x}")
}

impl Motion {
    /// The motion of an experiment (its trajectory and start posture).
    pub fn of(e: &Experiment) -> Self {
        Self {
            trajectory: e.trajectory,
            start_q: e.start_q,
        }
    }

    /// `e` with this motion.
    pub fn apply(&self, e: &Experiment) -> Experiment {
        Experiment {
            trajectory: self.trajectory,
            start_q: self.start_q,
            ..*e
        }
    }

    /// Its name: `cubic@1,1`, `circle@0,0`, `cubic`.
    pub fn name(&self) -> String {
        match self.start_q {
            None => kind_name(self.trajectory).into(),
            Some(q) => format!(
                "{}@{},{}",
                kind_name(self.trajectory),
                fmt_q(q[0]),
                fmt_q(q[1])
            ),
        }
    }

    /// In words: `cubic (0,0) → (1,1)`, `cubic back to (0,0)`, `circle from (0,0)`.
    pub fn describe(&self) -> String {
        let l = {
            let p = crate::sim::PlantParams::default();
            [p.l1, p.l2]
        };
        let hold = self.start_q.unwrap_or_else(|| {
            crate::control::Trajectory::of_kind(self.trajectory, l)
                .eval(0.0)
                .q
        });
        let main = crate::closed_loop::next_trajectory(self.trajectory, hold, l);
        let end = main.eval(main.duration()).q;
        let q = |v: [f64; 2]| format!("({},{})", fmt_q(v[0]), fmt_q(v[1]));
        match self.trajectory {
            TrajectoryKind::Cubic if self.start_q == Some([1.0, 1.0]) => {
                format!("cubic back to {}", q(end))
            }
            TrajectoryKind::Cubic => format!("cubic {} → {}", q(hold), q(end)),
            TrajectoryKind::Circle => format!("circle from {}", q(hold)),
        }
    }

    /// Parses a list `cubic@0,0,cubic@1,1,circle@0,0` (the posture's comma belongs to its
    /// motion); `field` names the input in errors.
    pub fn parse_list(s: &str, field: &str) -> Result<Vec<Self>, StudyError> {
        let bad = |m: String| {
            StudyError::new(
                field,
                format!("{s:?}: {m}; expected e.g. {DEFAULT_MOTIONS_TEXT} (TRAJECTORY[@Q1,Q2],…)"),
            )
        };
        let kind = |t: &str| match t.trim() {
            "cubic" => Ok(TrajectoryKind::Cubic),
            "circle" => Ok(TrajectoryKind::Circle),
            other => Err(bad(format!(
                "unknown trajectory {other:?} (cubic | circle)"
            ))),
        };
        let num = |t: Option<&str>| {
            t.and_then(|t| t.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad("a posture needs two numbers Q1,Q2".into()))
        };
        let mut out = Vec::new();
        let mut tokens = s.split(',');
        while let Some(tok) = tokens.next() {
            let m = match tok.split_once('@') {
                None => Motion {
                    trajectory: kind(tok)?,
                    start_q: None,
                },
                Some((k, q1)) => {
                    let q = [num(Some(q1))?, num(tokens.next())?];
                    crate::limits::check_posture(q).map_err(bad)?;
                    Motion {
                        trajectory: kind(k)?,
                        start_q: Some(q),
                    }
                }
            };
            out.push(m);
        }
        validate(&out, field)?;
        Ok(out)
    }
}

/// At least one motion, at most [`MAX_MOTIONS`].
pub fn validate(motions: &[Motion], field: &str) -> Result<(), StudyError> {
    if motions.is_empty() || motions.len() > MAX_MOTIONS {
        return Err(StudyError::new(
            field,
            format!("give 1…{MAX_MOTIONS} motions"),
        ));
    }
    Ok(())
}

impl Serialize for Motion {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for Motion {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        let list = Motion::parse_list(&s, "motions")
            .map_err(|e| serde::de::Error::custom(e.to_string()))?;
        match list.as_slice() {
            [m] => Ok(*m),
            _ => Err(serde::de::Error::custom("expected one motion")),
        }
    }
}

/// How a point's runs on the motions of its set make one objective.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    clap::ValueEnum,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// The worst motion's value (default).
    #[default]
    Worst,
    /// The mean over the motions.
    Mean,
}

impl Aggregate {
    /// The aggregate of `values` (`None` if any is `None`, or none given).
    pub fn of(self, values: &[Option<f64>]) -> Option<f64> {
        let v: Option<Vec<f64>> = values.iter().copied().collect();
        let v = v.filter(|v| !v.is_empty())?;
        Some(match self {
            Self::Worst => v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            Self::Mean => v.iter().sum::<f64>() / v.len() as f64,
        })
    }
}

/// The motions a study evaluates each point on, and how they aggregate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionSet {
    /// The motions, in order.
    pub motions: Vec<Motion>,
    /// Worst (default) or mean.
    pub aggregate: Aggregate,
}

impl Default for MotionSet {
    /// The dashboard's cycle, worst over it.
    fn default() -> Self {
        Self {
            motions: DASHBOARD_CYCLE.to_vec(),
            aggregate: Aggregate::Worst,
        }
    }
}

impl MotionSet {
    /// The one motion of `e`.
    pub fn single(e: &Experiment) -> Self {
        Self {
            motions: vec![Motion::of(e)],
            aggregate: Aggregate::Worst,
        }
    }

    /// True when the set is more than one motion.
    pub fn is_multi(&self) -> bool {
        self.motions.len() > 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_default_cycle_and_names_it_back() {
        let m = Motion::parse_list(DEFAULT_MOTIONS_TEXT, "motions").unwrap();
        assert_eq!(m, DASHBOARD_CYCLE);
        let names: Vec<String> = m.iter().map(Motion::name).collect();
        assert_eq!(names.join(","), DEFAULT_MOTIONS_TEXT);
        assert_eq!(m[0].describe(), "cubic (0,0) → (1,1)");
        assert_eq!(m[1].describe(), "cubic back to (0,0)");
        assert_eq!(m[2].describe(), "circle from (0,0)");
        let one = Motion::parse_list("circle", "motions").unwrap();
        assert_eq!(one[0].start_q, None);
    }

    #[test]
    fn rejects_bad_lists_naming_the_field() {
        for s in ["", "line@0,0", "cubic@0", "cubic@0,x", "cubic@9,0"] {
            assert_eq!(
                Motion::parse_list(s, "motions").unwrap_err().field,
                "motions",
                "{s}"
            );
        }
    }

    #[test]
    fn worst_and_mean() {
        let v = [Some(1.0), Some(3.0)];
        assert_eq!(Aggregate::Worst.of(&v), Some(3.0));
        assert_eq!(Aggregate::Mean.of(&v), Some(2.0));
        assert_eq!(Aggregate::Worst.of(&[Some(1.0), None]), None);
    }
}
