//! The wire format of the HTTP API and the WebSocket stream (documented in
//! `docs/protocol.md`, mirrored in `web/js/protocol.js`), and the validation of every field.

use serde::Serialize;
use serde_json::{Map, Value};
use utoipa::ToSchema;

use crate::closed_loop::LoopConfig;
use crate::control::{ControllerConfig, DampingSign, Gains, H12Arg, Tde, TrajectoryKind};
use crate::limits::{self, Limit};
use crate::metrics::Metrics;
use crate::sim::PlantParams;

/// A rejected request: 4xx with a JSON body naming the field and its allowed range.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FieldError {
    /// What is wrong.
    pub error: String,
    /// The offending field, if the error concerns one.
    pub field: Option<String>,
    /// The allowed values.
    pub allowed: Option<String>,
}

impl FieldError {
    /// An error about `field` with its allowed values.
    pub fn new(field: &str, error: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: Some(field.to_string()),
            allowed: Some(allowed.into()),
        }
    }

    /// An error that concerns no single field.
    pub fn general(error: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: None,
            allowed: None,
        }
    }
}

/// Gains on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct GainsDto {
    /// Kp1, Kp2 [N m/rad], 0 ≤ kp ≤ 500.
    pub kp: [f64; 2],
    /// Kd1, Kd2 [N m s/rad], 0 ≤ kd ≤ 20.
    pub kd: [f64; 2],
    /// Kbd [1/s], 0 ≤ kbd ≤ 1000.
    pub kbd: f64,
    /// Base damping on/off.
    pub damping: bool,
}

impl From<Gains> for GainsDto {
    fn from(g: Gains) -> Self {
        Self {
            kp: g.kp,
            kd: g.kd,
            kbd: g.kbd,
            damping: g.damping,
        }
    }
}

/// The server's configuration: controller options and plant what-ifs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct ConfigDto {
    /// `filtered` (default) or `raw` (paper literal; diverges).
    #[schema(value_type = String)]
    pub tde: Tde,
    /// `flipped` (default) or `paper` (σ = −1; anti-damping).
    #[schema(value_type = String)]
    pub damping_sign: DampingSign,
    /// `qd` (default) or `q`.
    #[schema(value_type = String)]
    pub h12_arg: H12Arg,
    /// Butterworth cutoff [Hz], 0.5 ≤ f ≤ 100.
    pub filter_hz: f64,
    /// Butterworth order, 1 ≤ n ≤ 8.
    pub filter_order: usize,
    /// M̂11, M̂22 [kg m²], 1e-4 ≤ m ≤ 1.
    pub mhat: [f64; 2],
    /// Torque limit [N m], null = off, else 0.01 ≤ τ ≤ 50.
    pub torque_limit: Option<f64>,
    /// Encoder quantisation.
    pub quantize: bool,
    /// Base stiffness [N/m], 1 ≤ k ≤ 10000.
    pub base_stiffness: f64,
    /// Base carriage mass [kg], 0.1 ≤ m ≤ 100.
    pub base_mass: f64,
    /// Base damping [N s/m], 0 ≤ c ≤ 1000.
    pub base_damping: f64,
    /// Joint friction multiplier, 0 ≤ s ≤ 10.
    pub friction_scale: f64,
}

impl Default for ConfigDto {
    fn default() -> Self {
        let c = ControllerConfig::default();
        let p = PlantParams::default();
        Self {
            tde: c.tde,
            damping_sign: c.damping_sign,
            h12_arg: c.h12_arg,
            filter_hz: c.filter_hz,
            filter_order: c.filter_order,
            mhat: c.mhat,
            torque_limit: c.torque_limit,
            quantize: true,
            base_stiffness: p.base_stiffness,
            base_mass: p.base_mass,
            base_damping: p.base_damping,
            friction_scale: 1.0,
        }
    }
}

impl ConfigDto {
    /// The closed-loop configuration this describes.
    pub fn loop_config(&self) -> LoopConfig {
        let plant = PlantParams {
            base_stiffness: self.base_stiffness,
            base_mass: self.base_mass,
            base_damping: self.base_damping,
            ..PlantParams::default()
        }
        .with_friction_scale(self.friction_scale);
        LoopConfig {
            controller: ControllerConfig {
                tde: self.tde,
                damping_sign: self.damping_sign,
                h12_arg: self.h12_arg,
                filter_hz: self.filter_hz,
                filter_order: self.filter_order,
                mhat: self.mhat,
                torque_limit: self.torque_limit,
            },
            quantize: self.quantize,
            plant,
        }
    }

    /// True when going from `self` to `next` needs the run to be reset (new filters or plant).
    pub fn needs_reset(&self, next: &ConfigDto) -> bool {
        self.filter_hz != next.filter_hz
            || self.filter_order != next.filter_order
            || self.base_stiffness != next.base_stiffness
            || self.base_mass != next.base_mass
            || self.base_damping != next.base_damping
            || self.friction_scale != next.friction_scale
    }
}

/// Settings the loop thread follows, sent through a `watch` channel (last value wins).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Settings {
    /// Gains.
    pub gains: Gains,
    /// Configuration.
    pub config: ConfigDto,
}

fn number(field: &str, v: &Value, l: Limit) -> Result<f64, FieldError> {
    let allowed = l.allowed();
    let x = v.as_f64().ok_or_else(|| {
        FieldError::new(field, format!("{field} must be a number"), allowed.clone())
    })?;
    if !l.contains(x) {
        return Err(FieldError::new(
            field,
            format!("{field} = {x} is out of range"),
            allowed,
        ));
    }
    Ok(x)
}

fn pair(field: &str, v: &Value, l: Limit) -> Result<[f64; 2], FieldError> {
    let allowed = format!("[a, b] with {}", l.allowed());
    match v.as_array().map(|a| a.as_slice()) {
        Some([a, b]) => Ok([
            number(&format!("{field}[0]"), a, l).map_err(|e| FieldError {
                allowed: Some(allowed.clone()),
                ..e
            })?,
            number(&format!("{field}[1]"), b, l).map_err(|e| FieldError {
                allowed: Some(allowed.clone()),
                ..e
            })?,
        ]),
        _ => Err(FieldError::new(
            field,
            format!("{field} must be an array of two numbers"),
            allowed,
        )),
    }
}

fn boolean(field: &str, v: &Value) -> Result<bool, FieldError> {
    v.as_bool().ok_or_else(|| {
        FieldError::new(
            field,
            format!("{field} must be true or false"),
            "true | false",
        )
    })
}

fn choice<T: Copy>(field: &str, v: &Value, options: &[(&str, T)]) -> Result<T, FieldError> {
    let names: Vec<&str> = options.iter().map(|o| o.0).collect();
    let allowed = names.join(" | ");
    let s = v.as_str().ok_or_else(|| {
        FieldError::new(field, format!("{field} must be a string"), allowed.clone())
    })?;
    options
        .iter()
        .find(|o| o.0 == s)
        .map(|o| o.1)
        .ok_or_else(|| {
            FieldError::new(
                field,
                format!("{field} = {s:?} is not one of the options"),
                allowed,
            )
        })
}

/// The body as a JSON object, or a 422-style error.
pub fn object(body: &Value) -> Result<&Map<String, Value>, FieldError> {
    body.as_object()
        .ok_or_else(|| FieldError::general("the body must be a JSON object"))
}

const GAIN_FIELDS: [&str; 4] = ["kp", "kd", "kbd", "damping"];

/// Applies a gains patch (some fields) or, with `whole`, a full replacement to `g`.
/// Unknown fields, wrong types and out-of-range values are errors and leave `g` unusable
/// (callers patch a copy).
pub fn apply_gains(g: &mut Gains, body: &Value, whole: bool) -> Result<(), FieldError> {
    let obj = object(body)?;
    for k in obj.keys() {
        if !GAIN_FIELDS.contains(&k.as_str()) {
            return Err(FieldError::new(
                k,
                format!("unknown field {k:?}"),
                GAIN_FIELDS.join(", "),
            ));
        }
    }
    if whole && let Some(missing) = GAIN_FIELDS.iter().find(|f| !obj.contains_key(**f)) {
        return Err(FieldError::new(
            missing,
            format!("{missing} is required by PUT"),
            GAIN_FIELDS.join(", "),
        ));
    }
    for (k, v) in obj {
        match k.as_str() {
            "kp" => g.kp = pair("kp", v, limits::KP)?,
            "kd" => g.kd = pair("kd", v, limits::KD)?,
            "kbd" => g.kbd = number("kbd", v, limits::KBD)?,
            "damping" => g.damping = boolean("damping", v)?,
            _ => unreachable!("checked above"),
        }
    }
    Ok(())
}

const CONFIG_FIELDS: [&str; 12] = [
    "tde",
    "damping_sign",
    "h12_arg",
    "filter_hz",
    "filter_order",
    "mhat",
    "torque_limit",
    "quantize",
    "base_stiffness",
    "base_mass",
    "base_damping",
    "friction_scale",
];

/// Applies a config patch to `c` (a copy; on error the caller drops it).
pub fn apply_config(c: &mut ConfigDto, body: &Value) -> Result<(), FieldError> {
    let obj = object(body)?;
    for (k, v) in obj {
        match k.as_str() {
            "tde" => c.tde = choice(k, v, &[("filtered", Tde::Filtered), ("raw", Tde::Raw)])?,
            "damping_sign" => {
                c.damping_sign = choice(
                    k,
                    v,
                    &[
                        ("flipped", DampingSign::Flipped),
                        ("paper", DampingSign::Paper),
                    ],
                )?
            }
            "h12_arg" => c.h12_arg = choice(k, v, &[("qd", H12Arg::Qd), ("q", H12Arg::Q)])?,
            "filter_hz" => c.filter_hz = number(k, v, limits::FILTER_HZ)?,
            "filter_order" => {
                let n = number(k, v, limits::FILTER_ORDER)?;
                if n.fract() != 0.0 {
                    return Err(FieldError::new(
                        k,
                        "filter_order must be an integer",
                        limits::FILTER_ORDER.allowed(),
                    ));
                }
                c.filter_order = n as usize;
            }
            "mhat" => c.mhat = pair(k, v, limits::MHAT)?,
            "torque_limit" => {
                c.torque_limit = if v.is_null() {
                    None
                } else {
                    Some(number(k, v, limits::TORQUE_LIMIT)?)
                }
            }
            "quantize" => c.quantize = boolean(k, v)?,
            "base_stiffness" => c.base_stiffness = number(k, v, limits::BASE_STIFFNESS)?,
            "base_mass" => c.base_mass = number(k, v, limits::BASE_MASS)?,
            "base_damping" => c.base_damping = number(k, v, limits::BASE_DAMPING)?,
            "friction_scale" => c.friction_scale = number(k, v, limits::FRICTION_SCALE)?,
            _ => {
                return Err(FieldError::new(
                    k,
                    format!("unknown field {k:?}"),
                    CONFIG_FIELDS.join(", "),
                ));
            }
        }
    }
    Ok(())
}

/// `POST /api/motion` body (schema for the OpenAPI document).
#[derive(Debug, ToSchema)]
pub struct MotionBody {
    /// `cubic` or `circle`.
    pub trajectory: String,
}

/// `POST /api/step` body.
#[derive(Debug, ToSchema)]
pub struct StepBody {
    /// Ticks to advance, 1 ≤ ticks ≤ 5000.
    pub ticks: u32,
}

/// `POST /api/kick` body.
#[derive(Debug, ToSchema)]
pub struct KickBody {
    /// Impulse along y [N s], −5 ≤ impulse_ns ≤ 5.
    pub impulse_ns: f64,
}

/// `POST /api/motion` body.
pub fn parse_motion(body: &Value) -> Result<TrajectoryKind, FieldError> {
    let obj = object(body)?;
    if let Some(k) = obj.keys().find(|k| *k != "trajectory") {
        return Err(FieldError::new(
            k,
            format!("unknown field {k:?}"),
            "trajectory",
        ));
    }
    let v = obj
        .get("trajectory")
        .ok_or_else(|| FieldError::new("trajectory", "trajectory is required", "cubic | circle"))?;
    choice(
        "trajectory",
        v,
        &[
            ("cubic", TrajectoryKind::Cubic),
            ("circle", TrajectoryKind::Circle),
        ],
    )
}

/// A one-number body `{"<field>": x}` checked against `l`.
pub fn parse_single(body: &Value, l: Limit) -> Result<f64, FieldError> {
    let obj = object(body)?;
    if let Some(k) = obj.keys().find(|k| *k != l.name) {
        return Err(FieldError::new(k, format!("unknown field {k:?}"), l.name));
    }
    let v = obj
        .get(l.name)
        .ok_or_else(|| FieldError::new(l.name, format!("{} is required", l.name), l.allowed()))?;
    number(l.name, v, l)
}

/// One sample on the wire (the loop thread's output, `Copy` so it fits a lock-free ring).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WireSample {
    /// Contiguous sequence number since the server started.
    pub seq: u64,
    /// Simulation time of the current run [s].
    pub t: f64,
    /// Base displacement [m].
    pub y_b: f64,
    /// Base velocity [m/s].
    pub y_b_dot: f64,
    /// Joint angles [rad].
    pub q: [f64; 2],
    /// Joint rates [rad/s].
    pub q_dot: [f64; 2],
    /// Desired joint angles [rad].
    pub q_d: [f64; 2],
    /// Applied torques [N m].
    pub tau: [f64; 2],
    /// World-frame tip [m].
    pub tip: [f64; 2],
    /// Twin (damping off) base displacement [m].
    pub y_b_twin: f64,
    /// ‖H12‖ [1/(kg m)].
    pub sigma_h12: f64,
    /// Torque limit clipped this tick.
    pub clipped: bool,
    /// Start-time lateness of this tick [µs] (period jitter).
    pub jitter_us: f32,
}

/// A fault: the run diverged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct Fault {
    /// Simulation time of the divergence [s].
    pub t: f64,
    /// Why (the divergence rule that fired).
    pub reason: &'static str,
    /// Gains at the time.
    pub gains: GainsDto,
    /// Configuration at the time.
    pub config: ConfigDto,
}

/// Running metrics of the live loop and the twin, and the improvement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricsReport {
    /// The current motion, if any has started since the last reset.
    pub motion: Option<TrajectoryKind>,
    /// Simulation time the motion started at [s].
    pub motion_start_t: Option<f64>,
    /// Time since the motion started [s].
    pub t_motion_s: f64,
    /// Live loop (damping as set).
    pub live: Metrics,
    /// Twin (damping off).
    pub twin: Metrics,
    /// 100·(twin − live)/twin per metric.
    pub improvement_pct: Improvement,
}

/// Improvements of the live loop over the twin [%].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Improvement {
    /// Settling time.
    pub settling_time: Option<f64>,
    /// RMS base displacement after motion.
    pub rms_base: Option<f64>,
    /// Peak base excursion.
    pub peak: Option<f64>,
}

/// Loop health.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, ToSchema)]
pub struct LoopHealth {
    /// Achieved tick rate over the last second [Hz].
    pub rate_hz: f64,
    /// Ticks since start.
    pub ticks: u64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Simulation time of the current run [s].
    pub sim_time_s: f64,
    /// Simulated seconds per wall second over the last second (1.0 = real time).
    pub realtime_factor: f64,
    /// Period jitter percentiles since start [µs].
    pub jitter_us: Jitter,
    /// Samples dropped because a consumer was slow.
    pub dropped: u64,
    /// Connected stream clients.
    pub clients: u64,
    /// Loop paused.
    pub paused: bool,
}

/// Jitter percentiles [µs].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, ToSchema)]
pub struct Jitter {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Appends the columnar JSON of `batch` (every Sample key but `seq`) to `out`.
pub fn samples_columns(batch: &[WireSample], out: &mut String) {
    use std::fmt::Write;
    type Col = (&'static str, fn(&WireSample) -> f64);
    const COLS: [Col; 17] = [
        ("t", |s| s.t),
        ("y_b", |s| s.y_b),
        ("y_b_dot", |s| s.y_b_dot),
        ("q1", |s| s.q[0]),
        ("q2", |s| s.q[1]),
        ("q1_dot", |s| s.q_dot[0]),
        ("q2_dot", |s| s.q_dot[1]),
        ("q1_d", |s| s.q_d[0]),
        ("q2_d", |s| s.q_d[1]),
        ("tau1", |s| s.tau[0]),
        ("tau2", |s| s.tau[1]),
        ("tip_x", |s| s.tip[0]),
        ("tip_y", |s| s.tip[1]),
        ("y_b_twin", |s| s.y_b_twin),
        ("sigma_h12", |s| s.sigma_h12),
        ("clipped", |s| if s.clipped { 1.0 } else { 0.0 }),
        ("jitter_us", |s| s.jitter_us as f64),
    ];
    out.push('{');
    for (i, (name, get)) in COLS.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "\"{name}\":[");
        for (j, s) in batch.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            let v = get(s);
            if v.is_finite() {
                let _ = write!(out, "{v}");
            } else {
                out.push_str("null");
            }
        }
        out.push(']');
    }
    out.push('}');
}

/// The CSV header of `GET /api/history` (spec §9 plus the twin).
pub const HISTORY_HEADER: &str =
    "t,y_b,y_b_dot,q1,q2,q1_dot,q2_dot,tau1,tau2,q1_d,q2_d,tip_x,tip_y,y_b_twin";

/// One CSV row of `GET /api/history`.
pub fn history_row(s: &WireSample, out: &mut String) {
    use std::fmt::Write;
    let _ = writeln!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.t,
        s.y_b,
        s.y_b_dot,
        s.q[0],
        s.q[1],
        s.q_dot[0],
        s.q_dot[1],
        s.tau[0],
        s.tau[1],
        s.q_d[0],
        s.q_d[1],
        s.tip[0],
        s.tip[1],
        s.y_b_twin
    );
}

/// `GET /api/limits` body.
pub fn limits_json() -> Value {
    let to_map = |ls: &[Limit]| -> Map<String, Value> {
        ls.iter()
            .map(|l| {
                (
                    l.name.to_string(),
                    serde_json::to_value(l).unwrap_or(Value::Null),
                )
            })
            .collect()
    };
    let mut gains = to_map(&limits::GAINS);
    let mut config = to_map(&limits::CONFIG);
    // Per-joint defaults, and "off" for the torque limit, rather than the scalar `paper`.
    let d = Gains::default();
    let c = ControllerConfig::default();
    gains["kp"]["paper"] = serde_json::json!(d.kp);
    gains["kd"]["paper"] = serde_json::json!(d.kd);
    config["mhat"]["paper"] = serde_json::json!(c.mhat);
    config["torque_limit"]["paper"] = Value::Null;
    serde_json::json!({
        "gains": gains,
        "config": config,
        "impulse_ns": limits::IMPULSE,
        "step_ticks": limits::STEP_TICKS,
        "enums": {
            "tde": ["filtered", "raw"],
            "damping_sign": ["flipped", "paper"],
            "h12_arg": ["qd", "q"],
            "trajectory": ["cubic", "circle"],
        },
        "paper": {"mhat": [0.028, 0.005], "kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd_paper_literal": 300.0,
                  "kbd_stability_limit_approx": 115.0},
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn gains_patch_validates_every_field() {
        let mut g = Gains::default();
        apply_gains(&mut g, &json!({"kbd": 55.0}), false).unwrap();
        assert_eq!(g.kbd, 55.0);
        for (body, field) in [
            (json!({"kbd": -1}), "kbd"),
            (json!({"kbd": "NaN"}), "kbd"),
            (json!({"kbd": 1e6}), "kbd"),
            (json!({"kp": [1.0]}), "kp"),
            (json!({"kp": [1.0, "x"]}), "kp[1]"),
            (json!({"damping": 1}), "damping"),
            (json!({"bogus": 1}), "bogus"),
        ] {
            let mut g2 = g;
            let e = apply_gains(&mut g2, &body, false).unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{body}");
        }
        let e = apply_gains(&mut g, &json!({"kbd": 1.0}), true).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("kp"));
    }

    #[test]
    fn config_patch_validates_enums_and_ranges() {
        let mut c = ConfigDto::default();
        apply_config(&mut c, &json!({"tde": "raw", "torque_limit": 2.0})).unwrap();
        assert_eq!(c.tde, Tde::Raw);
        assert_eq!(c.torque_limit, Some(2.0));
        apply_config(&mut c, &json!({"torque_limit": null})).unwrap();
        assert_eq!(c.torque_limit, None);
        for (body, field) in [
            (json!({"tde": "magic"}), "tde"),
            (json!({"filter_order": 2.5}), "filter_order"),
            (json!({"filter_hz": 1000}), "filter_hz"),
            (json!({"quantize": "yes"}), "quantize"),
            (json!({"nope": 1}), "nope"),
        ] {
            let mut c2 = c;
            assert_eq!(
                apply_config(&mut c2, &body).unwrap_err().field.as_deref(),
                Some(field),
                "{body}"
            );
        }
    }

    #[test]
    fn columns_are_valid_json() {
        let s = WireSample {
            seq: 3,
            t: 0.5,
            y_b: f64::NAN,
            ..Default::default()
        };
        let mut out = String::new();
        samples_columns(&[s, s], &mut out);
        let v: Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["t"], json!([0.5, 0.5]));
        assert_eq!(v["y_b"], json!([null, null]));
    }
}
