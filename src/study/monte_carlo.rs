//! Monte Carlo over plant (or any) uncertainty: `--spread NAME=F,…` relative uniform spreads
//! around the base settings, sampled from a seeded ChaCha8 stream per run index, so run i's
//! sample is the same whatever else runs (shards draw exactly the unsharded samples) and the
//! same seed gives byte-identical output.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use super::Point;
use super::grid::StudyError;
use crate::experiment::Experiment;
use crate::settings::{Domain, Settings, numeric_target};

/// Most Monte Carlo runs.
pub const MAX_RUNS: usize = 10_000_000;
/// The Monte Carlo seed when none is given.
pub const DEFAULT_SEED: u64 = 0;

/// The plant uncertainty a robust tune draws from when none is given (and the page's
/// Monte Carlo form starts from): ±20 % base stiffness, ±10 % base mass, ±30 % M̂, ±50 %
/// friction.
pub const DEFAULT_SPREADS: [(&str, f64); 4] = [
    ("base_stiffness", 0.2),
    ("base_mass", 0.1),
    ("mhat", 0.3),
    ("friction_scale", 0.5),
];

/// [`DEFAULT_SPREADS`] as `--spread` text (`base_stiffness=0.2,…`).
pub fn default_spread_text() -> String {
    DEFAULT_SPREADS
        .iter()
        .map(|(name, f)| format!("{name}={f}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// One relative spread: the setting is drawn uniformly from nominal × [1 − F, 1 + F].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Setting name as given (a pair such as `mhat` spreads both joints independently).
    pub param: String,
    /// Relative half-width F, 0 ≤ F < 1.
    pub fraction: f64,
}

/// A Monte Carlo study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarlo {
    /// Number of samples.
    pub runs: usize,
    /// Seed of the sample streams.
    pub seed: u64,
    /// The spreads.
    pub spread: Vec<Spread>,
}

/// One sampled setting: its scalar name (`mhat1`), nominal value and relative spread.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// Scalar setting name.
    pub name: String,
    /// Base value (the setting's unit).
    pub nominal: f64,
    /// Relative half-width.
    pub fraction: f64,
}

/// Parses `NAME=F,NAME=F,…`.
pub fn parse_spread(s: &str) -> Result<Vec<Spread>, StudyError> {
    let mut out = Vec::new();
    for item in s.split(',').filter(|t| !t.trim().is_empty()) {
        let bad = |m: &str| {
            StudyError::new(
                "spread",
                format!("{item:?}: {m}; expected NAME=F with 0 ≤ F < 1"),
            )
        };
        let (name, f) = item.split_once('=').ok_or_else(|| bad("no '='"))?;
        let fraction: f64 = f
            .trim()
            .parse()
            .ok()
            .filter(|x: &f64| (0.0..1.0).contains(x))
            .ok_or_else(|| bad("F is not a number in [0, 1)"))?;
        out.push(Spread {
            param: name.trim().replace('-', "_"),
            fraction,
        });
    }
    if out.is_empty() {
        return Err(StudyError::new("spread", "give at least one NAME=F"));
    }
    Ok(out)
}

fn value_of(settings: &Settings, name: &str) -> Option<f64> {
    let (field, element) = numeric_target(name).ok()?;
    let v = &settings.to_json()[field.name];
    match element {
        Some(j) => v[j].as_f64(),
        None => v.as_f64(),
    }
}

impl MonteCarlo {
    /// The scalar settings sampled, checked: numeric and continuous, each at most once, and
    /// both extremes nominal × (1 ± F) inside the setting's range.
    pub fn targets(&self, base: &Settings) -> Result<Vec<Target>, StudyError> {
        if self.runs == 0 || self.runs > MAX_RUNS {
            return Err(StudyError::new(
                "monte_carlo",
                format!("allowed: 1 ≤ N ≤ {MAX_RUNS}"),
            ));
        }
        let mut out: Vec<Target> = Vec::new();
        for s in &self.spread {
            let names = match crate::settings::field_named(&s.param).map(|f| f.domain) {
                Some(Domain::Pair(_)) => vec![format!("{}1", s.param), format!("{}2", s.param)],
                _ => vec![s.param.clone()],
            };
            for name in names {
                let (field, _) = numeric_target(&name).map_err(|e| {
                    StudyError::new("spread", format!("{}; allowed: {}", e.message, e.allowed))
                })?;
                if matches!(field.domain, Domain::Integer(_)) {
                    return Err(StudyError::new(
                        "spread",
                        format!("{name} is an integer setting; spreads apply to continuous ones"),
                    ));
                }
                let nominal = value_of(base, &name).ok_or_else(|| {
                    StudyError::new("spread", format!("{name} is off; give it a value first"))
                })?;
                for x in [nominal * (1.0 - s.fraction), nominal * (1.0 + s.fraction)] {
                    base.with_number(&name, x).map_err(|e| {
                        StudyError::new(
                            "spread",
                            format!(
                                "{name} = {x} (nominal × (1 ± {})): {}; allowed: {}",
                                s.fraction, e.message, e.allowed
                            ),
                        )
                    })?;
                }
                if out.iter().any(|t| t.name == name) {
                    return Err(StudyError::new("spread", format!("{name} is spread twice")));
                }
                out.push(Target {
                    name,
                    nominal,
                    fraction: s.fraction,
                });
            }
        }
        Ok(out)
    }

    /// The sampled values of run `index`: target k gets nominal × (1 + F (2u − 1)), u the k-th
    /// uniform of ChaCha8 stream `index` under `seed` (53-bit, in [0, 1)).
    pub fn sample(&self, targets: &[Target], index: usize) -> Vec<(String, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index as u64);
        targets
            .iter()
            .map(|t| {
                let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
                (
                    t.name.clone(),
                    t.nominal * (1.0 + t.fraction * (2.0 * u - 1.0)),
                )
            })
            .collect()
    }

    /// The point of run `index` over `base` (targets from [`targets`](Self::targets)).
    pub fn point(&self, base: &Experiment, targets: &[Target], index: usize) -> Point {
        let vary = self.sample(targets, index);
        let mut e = *base;
        for (name, v) in &vary {
            e.settings = e
                .settings
                .with_number(name, *v)
                .expect("samples stay inside the ranges checked by targets()");
        }
        Point::new(index, vary, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mc(seed: u64) -> MonteCarlo {
        MonteCarlo {
            runs: 200,
            seed,
            spread: parse_spread(&default_spread_text()).unwrap(),
        }
    }

    #[test]
    fn samples_are_seeded_uniform_and_inside_the_spread() {
        let d = Settings::default();
        let m = mc(7);
        let t = m.targets(&d).unwrap();
        let names: Vec<&str> = t.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "base_stiffness",
                "base_mass",
                "mhat1",
                "mhat2",
                "friction_scale"
            ]
        );
        let mut lo: f64 = 1.0;
        let mut hi: f64 = 1.0;
        for i in 0..m.runs {
            let s = m.sample(&t, i);
            assert_eq!(s, m.sample(&t, i), "same index, same sample");
            let r = s[0].1 / d.base_stiffness;
            assert!((0.8..=1.2).contains(&r));
            lo = lo.min(r);
            hi = hi.max(r);
        }
        // 200 uniform draws cover most of ±20 %.
        assert!(lo < 0.83 && hi > 1.17, "{lo} {hi}");
        assert_ne!(m.sample(&t, 3), mc(8).sample(&t, 3));
        assert_ne!(m.sample(&t, 3), m.sample(&t, 4));
    }

    #[test]
    fn the_default_spreads_read_back_as_text() {
        assert_eq!(
            default_spread_text(),
            "base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5"
        );
        let parsed = parse_spread(&default_spread_text()).unwrap();
        let pairs: Vec<(&str, f64)> = parsed
            .iter()
            .map(|s| (s.param.as_str(), s.fraction))
            .collect();
        assert_eq!(pairs, DEFAULT_SPREADS);
    }

    #[test]
    fn rejects_bad_spreads() {
        let d = Settings::default();
        for s in ["kbd", "kbd=1.5", "kbd=x", ""] {
            assert!(parse_spread(s).is_err(), "{s}");
        }
        let bad = |s: &str| {
            MonteCarlo {
                runs: 10,
                seed: 1,
                spread: parse_spread(s).unwrap(),
            }
            .targets(&d)
            .unwrap_err()
        };
        assert!(bad("filter_order=0.2").message.contains("integer"));
        assert!(bad("tde=0.2").message.contains("not a numeric setting"));
        assert!(bad("torque_limit=0.2").message.contains("off"));
        assert!(bad("kbd=0.2,kbd=0.1").message.contains("twice"));
    }
}
