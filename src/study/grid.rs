//! Grids: `--vary NAME=FROM:TO:N` axes (any numeric setting of [`crate::settings::FIELDS`], or
//! one joint of a pair: `kp1`, `mhat2`, …), their validation against the settings' ranges and
//! the cartesian product of their values (first axis outermost).

use serde::{Deserialize, Serialize};

use super::Point;
use crate::experiment::Experiment;
use crate::settings::{Settings, numeric_target};

/// Most values one axis may have.
pub const MAX_STEPS: u32 = 10_000;
/// Most runs a grid may have.
pub const MAX_RUNS: usize = 10_000_000;

/// One varied setting, evenly spaced from `from` to `to` in `steps` values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Canonical setting name (`kbd`, `kp1`, `filter_hz`, …).
    pub param: String,
    /// First value (the setting's unit).
    pub from: f64,
    /// Last value (the setting's unit).
    pub to: f64,
    /// Number of values, 1 ≤ steps ≤ [`MAX_STEPS`].
    pub steps: u32,
}

/// A rejected study input: the field of the study it concerns, in the domain's (and the
/// JSON body's) names — `vary`, `vary[0].steps`, `spread`, `monte_carlo`, `seed`, `duration`,
/// `tune.margin`, `shard` — what is wrong and, where the rule is the study's, what is allowed.
/// The CLI names its flag for the field; the server answers the field as it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct StudyError {
    /// The field, e.g. `vary` or `tune.margin`.
    pub field: String,
    /// What is wrong (and, in the CLI's words, what is allowed).
    pub message: String,
    /// What is allowed, when the rule is the study's own (a job's budget); else `None` and the
    /// caller describes the field.
    pub allowed: Option<String>,
}

impl StudyError {
    /// An error about `field`.
    pub fn new(field: &str, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
            allowed: None,
        }
    }

    /// The same error, saying what is allowed.
    pub fn allowing(mut self, allowed: impl Into<String>) -> Self {
        self.allowed = Some(allowed.into());
        self
    }
}

impl Axis {
    /// Parses `NAME=FROM:TO:N`.
    pub fn parse(s: &str) -> Result<Self, StudyError> {
        let bad = |m: &str| StudyError::new("vary", format!("{s:?}: {m}; expected NAME=FROM:TO:N"));
        let (name, range) = s.split_once('=').ok_or_else(|| bad("no '='"))?;
        let parts: Vec<&str> = range.split(':').collect();
        if parts.len() != 3 {
            return Err(bad("the range needs FROM:TO:N"));
        }
        let num = |t: &str| t.trim().parse::<f64>().ok().filter(|x| x.is_finite());
        let from = num(parts[0]).ok_or_else(|| bad("FROM is not a finite number"))?;
        let to = num(parts[1]).ok_or_else(|| bad("TO is not a finite number"))?;
        let steps: u32 = parts[2]
            .trim()
            .parse()
            .ok()
            .filter(|n| (1..=MAX_STEPS).contains(n))
            .ok_or_else(|| bad(&format!("N must be an integer, 1 ≤ N ≤ {MAX_STEPS}")))?;
        Ok(Self {
            param: name.trim().replace('-', "_"),
            from,
            to,
            steps,
        })
    }

    /// The values, evenly spaced from `from` to `to`.
    pub fn values(&self) -> Vec<f64> {
        let n = self.steps as usize;
        if n == 1 {
            return vec![self.from];
        }
        (0..n)
            .map(|i| self.from + (self.to - self.from) * i as f64 / (n - 1) as f64)
            .collect()
    }

    /// Checks the name and every value against `base`'s ranges; `field` names the input.
    pub fn validate(&self, base: &Settings, field: &str) -> Result<(), StudyError> {
        numeric_target(&self.param).map_err(|e| {
            StudyError::new(field, format!("{}; allowed: {}", e.message, e.allowed))
        })?;
        for v in self.values() {
            base.with_number(&self.param, v).map_err(|e| {
                StudyError::new(
                    field,
                    format!(
                        "{} = {v}: {}; allowed: {}",
                        self.param, e.message, e.allowed
                    ),
                )
            })?;
        }
        Ok(())
    }
}

/// Checks the axes (at least one, no setting twice, at most [`MAX_RUNS`] runs).
pub fn validate(axes: &[Axis], base: &Settings) -> Result<(), StudyError> {
    if axes.is_empty() {
        return Err(StudyError::new(
            "vary",
            "give at least one axis NAME=FROM:TO:N",
        ));
    }
    for (i, a) in axes.iter().enumerate() {
        a.validate(base, "vary")?;
        if axes[..i].iter().any(|b| b.param == a.param) {
            return Err(StudyError::new(
                "vary",
                format!("{} is varied twice; each setting at most once", a.param),
            ));
        }
    }
    let runs = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.steps as usize));
    if runs.is_none_or(|n| n > MAX_RUNS) {
        return Err(StudyError::new(
            "vary",
            format!("the grid has more than {MAX_RUNS} runs"),
        ));
    }
    Ok(())
}

/// Number of runs of the grid.
pub fn runs(axes: &[Axis]) -> usize {
    axes.iter().map(|a| a.steps as usize).product()
}

/// The varied values of run `index` (row-major: the last axis changes fastest).
pub fn values_at(axes: &[Axis], index: usize) -> Vec<(String, f64)> {
    let mut rest = index;
    let mut out = vec![(String::new(), 0.0); axes.len()];
    for (k, a) in axes.iter().enumerate().rev() {
        let n = a.steps as usize;
        let i = rest % n;
        rest /= n;
        let v = if n == 1 {
            a.from
        } else {
            a.from + (a.to - a.from) * i as f64 / (n - 1) as f64
        };
        out[k] = (a.param.clone(), v);
    }
    out
}

/// The point of run `index` of the grid over `base` (axes validated).
pub fn point(base: &Experiment, axes: &[Axis], index: usize) -> Point {
    let vary = values_at(axes, index);
    let mut e = *base;
    for (name, v) in &vary {
        e.settings = e
            .settings
            .with_number(name, *v)
            .expect("grid values are validated before the run");
    }
    Point::new(index, vary, e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_orders_a_grid() {
        let axes = [
            Axis::parse("kbd=0:120:4").unwrap(),
            Axis::parse("kp1=20:40:3").unwrap(),
        ];
        validate(&axes, &Settings::default()).unwrap();
        assert_eq!(runs(&axes), 12);
        assert_eq!(axes[0].values(), [0.0, 40.0, 80.0, 120.0]);
        let v = values_at(&axes, 5);
        assert_eq!(v, [("kbd".into(), 40.0), ("kp1".into(), 40.0)]);
        let p = point(&crate::experiment::Experiment::default(), &axes, 5);
        assert_eq!(p.experiment.settings.gains.kbd, 40.0);
        assert_eq!(p.experiment.settings.gains.kp[0], 40.0);
    }

    #[test]
    fn rejects_bad_axes_naming_the_field() {
        for s in ["kbd", "kbd=0:1", "kbd=0:x:3", "kbd=0:1:0", "kbd=0:1:1.5"] {
            assert_eq!(Axis::parse(s).unwrap_err().field, "vary", "{s}");
        }
        let d = Settings::default();
        let e = validate(&[Axis::parse("kbd=-5:10:3").unwrap()], &d).unwrap_err();
        assert!(e.message.contains("allowed"), "{e}");
        let e = validate(&[Axis::parse("tde=0:1:2").unwrap()], &d).unwrap_err();
        assert!(e.message.contains("not a numeric setting"), "{e}");
        let twice = [
            Axis::parse("kbd=0:1:2").unwrap(),
            Axis::parse("kbd=0:1:2").unwrap(),
        ];
        assert!(validate(&twice, &d).unwrap_err().message.contains("twice"));
    }
}
