//! `GET /api/limits` (also `hello.limits`): every range, choice and default, all derived from
//! `settings::FIELDS`, `limits` and `Settings::default()`.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use crate::closed_loop::DT;
use crate::limits::{self, Limit};
use crate::metrics::SETTLED_HOLD_S;
use crate::settings::{Domain, FIELDS, Group, Settings};

/// One numeric setting's range in `GET /api/limits`, with its default (`paper`, the name the
/// first API gave it: the paper's value, or the spec's where the paper's is unusable).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct LimitEntry {
    /// The range.
    #[serde(flatten)]
    pub limit: Limit,
    /// The default (`Settings::default()`): a number, a per-joint pair, or `null` (off).
    #[schema(value_type = Value)]
    pub paper: Value,
}

/// Facts from the paper and the spec next to the ranges.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct PaperFacts {
    /// Default M̂ [kg m²].
    pub mhat: [f64; 2],
    /// Default Kp [N m/rad].
    pub kp: [f64; 2],
    /// Default Kd [N m s/rad].
    pub kd: [f64; 2],
    /// The paper's Kbd [1/s] (past the limit).
    pub kbd_paper_literal: f64,
    /// Approximate Kbd stability limit of the nominal loop [1/s].
    pub kbd_stability_limit_approx: f64,
}

/// `GET /api/limits` body (also `limits` in `hello`).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Limits {
    /// Ranges of the numeric gains.
    pub gains: BTreeMap<&'static str, LimitEntry>,
    /// Ranges of the numeric configuration fields.
    pub config: BTreeMap<&'static str, LimitEntry>,
    /// Kick impulse range.
    pub impulse_ns: Limit,
    /// Step ticks range.
    pub step_ticks: Limit,
    /// The options of every choice.
    pub enums: BTreeMap<&'static str, Vec<&'static str>>,
    /// Paper facts.
    pub paper: PaperFacts,
    /// Every default setting (flat).
    pub defaults: Settings,
    /// Sample period [s].
    pub dt: f64,
    /// How long a run stays in its band after the motion before it counts as settled [s].
    pub settled_hold_s: f64,
}

impl Limits {
    /// The limits, all derived from `settings::FIELDS`, `limits` and `Settings::default()`.
    pub fn new() -> Self {
        let d = Settings::default();
        let dv = d.to_json();
        let mut gains = BTreeMap::new();
        let mut config = BTreeMap::new();
        let mut enums = BTreeMap::new();
        for f in &FIELDS {
            if let Domain::Choice(options) = f.domain {
                enums.insert(f.name, options.to_vec());
            }
            if let Some(limit) = f.domain.limit() {
                let e = LimitEntry {
                    limit,
                    paper: dv[f.name].clone(),
                };
                match f.group {
                    Group::Gains => gains.insert(f.name, e),
                    Group::Config => config.insert(f.name, e),
                };
            }
        }
        enums.insert("trajectory", vec!["cubic", "circle"]);
        Self {
            gains,
            config,
            impulse_ns: limits::IMPULSE,
            step_ticks: limits::STEP_TICKS,
            enums,
            paper: PaperFacts {
                mhat: d.controller.mhat,
                kp: d.gains.kp,
                kd: d.gains.kd,
                kbd_paper_literal: limits::KBD_PAPER_LITERAL,
                kbd_stability_limit_approx: limits::KBD_STABILITY_LIMIT_APPROX,
            },
            defaults: d,
            dt: DT,
            settled_hold_s: SETTLED_HOLD_S,
        }
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self::new()
    }
}
