//! The JSON lines a study prints: one per run (its index, the varied or sampled values, the
//! stability verdict, the metrics and the full settings echo), then one summary line; and the
//! few fields of a run line the summary reads back (so a merge of shards summarises exactly the
//! lines it was given).

use serde::Serialize;
use serde_json::{Map, Value};

use super::Outcome;
use super::edge::EdgeSource;
use super::motion::Motion;
use super::stability::Stability;
use crate::experiment::Report;
use crate::metrics::Status;

/// One run's line.
#[derive(Debug, Clone, Serialize)]
pub struct RunLine<'a> {
    /// Position in the whole study.
    pub index: usize,
    /// The swept setting of a one-axis sweep (today's `sweep --param` output), else absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub param: Option<&'a str>,
    /// Its value, with `param`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Every varied or sampled setting and its value.
    pub vary: Map<String, Value>,
    /// The trace-based verdict.
    pub stability: Stability,
    /// The known Kbd limit the point is past (`linear` at some motion's end posture, or
    /// `simulated`), absent when none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub past_edge: Option<EdgeSource>,
    /// Each motion's verdict and metrics (motion sets of more than one motion; the top level
    /// is then the worst motion's run).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub motions: Vec<MotionRow>,
    /// Metrics and the settings echo.
    #[serde(flatten)]
    pub report: &'a Report,
}

/// One motion's run of a point, in a run line or result row.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[schema(as = SweepMotionResult)]
pub struct MotionRow {
    /// The motion, e.g. `cubic@1,1`.
    #[schema(value_type = String, example = "cubic@1,1")]
    pub motion: Motion,
    /// Its verdict.
    pub stability: Stability,
    /// Its metrics.
    #[serde(flatten)]
    pub metrics: crate::metrics::Metrics,
}

fn motion_rows(o: &Outcome) -> Vec<MotionRow> {
    o.motions
        .iter()
        .map(|m| MotionRow {
            motion: m.motion,
            stability: m.stability,
            metrics: m.report.metrics,
        })
        .collect()
}

impl<'a> RunLine<'a> {
    /// The line of `o`; `one_axis` adds `param` and `value` (a 1-D sweep).
    pub fn new(o: &'a Outcome, one_axis: bool) -> Self {
        let vary = o
            .vary
            .iter()
            .map(|(k, v)| (k.clone(), Value::from(*v)))
            .collect();
        Self {
            index: o.index,
            param: one_axis.then(|| o.vary[0].0.as_str()),
            value: one_axis.then(|| o.vary[0].1),
            vary,
            stability: o.stability,
            past_edge: o.past_edge,
            motions: motion_rows(o),
            report: &o.report,
        }
    }

    /// The line as JSON text (no newline).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a run line serialises: numbers, strings, bools")
    }
}

/// One run in brief: its index, varied values, verdict and metrics (no settings echo) — a
/// server job's result row and what the run notebook stores of a study's runs.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[schema(as = SweepResult)]
pub struct ResultRow {
    /// Position in the study.
    pub index: usize,
    /// The varied (grid) or sampled (Monte Carlo) settings and their values.
    pub vary: std::collections::BTreeMap<String, f64>,
    /// The trace-based stability verdict.
    pub stability: Stability,
    /// The known Kbd limit the point is past, absent when none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub past_edge: Option<EdgeSource>,
    /// Each motion's verdict and metrics (motion sets of more than one motion; the fields
    /// here are then the worst motion's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub motions: Vec<MotionRow>,
    /// The run's metrics (as simulate prints them).
    #[serde(flatten)]
    pub metrics: crate::metrics::Metrics,
}

impl ResultRow {
    /// The row of an outcome.
    pub fn of(o: &Outcome) -> Self {
        Self {
            index: o.index,
            vary: o.vary.iter().cloned().collect(),
            stability: o.stability,
            past_edge: o.past_edge,
            motions: motion_rows(o),
            metrics: o.report.metrics,
        }
    }
}

/// What the summary needs from one run line.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Position in the study.
    pub index: usize,
    /// Varied values, in the line's (sorted-key) order.
    pub vary: Vec<(String, f64)>,
    /// Final status.
    pub status: Status,
    /// Stability verdict.
    pub stability: Stability,
    /// The known Kbd limit the run is past.
    pub past_edge: Option<EdgeSource>,
    /// Settling time [s], if settled.
    pub settling_time_s: Option<f64>,
    /// Peak |y_b| [m].
    pub peak_base_excursion_m: f64,
    /// RMS y_b after the motion [m].
    pub rms_base_after_motion_m: Option<f64>,
    /// Peak |τ| [N m].
    pub max_abs_tau_nm: f64,
    /// Largest tracking error of either joint [rad].
    pub max_track_err_rad: f64,
    /// Max tip deviation from the circle [m] (circle runs).
    pub max_tip_dev_from_circle_m: Option<f64>,
}

fn field<T: serde::de::DeserializeOwned>(v: &Value, key: &str) -> Result<T, String> {
    serde_json::from_value(v.get(key).cloned().unwrap_or(Value::Null))
        .map_err(|e| format!("field {key:?}: {e}"))
}

impl Row {
    /// Reads a run line.
    pub fn from_line(v: &Value) -> Result<Self, String> {
        let vary = v
            .get("vary")
            .and_then(Value::as_object)
            .ok_or("field \"vary\" missing")?
            .iter()
            .map(|(k, x)| {
                x.as_f64()
                    .map(|x| (k.clone(), x))
                    .ok_or(format!("vary.{k} is not a number"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let status: String = field(v, "status")?;
        let status = match status.as_str() {
            "settled" => Status::Settled,
            "not_settled" => Status::NotSettled,
            "diverged" => Status::Diverged,
            "running" => Status::Running,
            s => return Err(format!("unknown status {s:?}")),
        };
        let track: [f64; 2] = field(v, "max_track_err_rad")?;
        Ok(Self {
            index: field(v, "index")?,
            vary,
            status,
            stability: field(v, "stability")?,
            past_edge: field(v, "past_edge")?,
            settling_time_s: field(v, "settling_time_s")?,
            peak_base_excursion_m: field(v, "peak_base_excursion_m")?,
            rms_base_after_motion_m: field(v, "rms_base_after_motion_m")?,
            max_abs_tau_nm: field(v, "max_abs_tau_Nm")?,
            max_track_err_rad: track[0].max(track[1]),
            max_tip_dev_from_circle_m: field(v, "max_tip_dev_from_circle_m")?,
        })
    }

    /// The row of an outcome, read back from its printed text, so a run and a merge of its
    /// shards summarise exactly the same numbers.
    pub fn of(o: &Outcome) -> Self {
        let v: Value =
            serde_json::from_str(&RunLine::new(o, false).to_json()).expect("a run line is JSON");
        Self::from_line(&v).expect("a run line has every field the summary reads")
    }

    /// The value of the varied setting `name`.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.vary.iter().find(|(k, _)| k == name).map(|(_, v)| *v)
    }
}
