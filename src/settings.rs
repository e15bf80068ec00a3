//! The one `Settings` type: every user-settable gain, controller option and plant what-if,
//! declared once, with its default, its allowed range, its validation and the conversions to
//! what the closed loop needs. The CLI, the HTTP API, the loop thread, every settings echo and
//! the sweeps all carry this type; none of them lists the fields again.
//!
//! Each field appears three times in this file and nowhere else: in the struct (type, unit,
//! default), in [`FIELDS`] (group, allowed values, one-line help) and in [`Settings::default`]
//! (taken from the pure layers' own defaults). A test fails if the struct and [`FIELDS`]
//! disagree, so a new field cannot miss its range, its CLI flag or its API view.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use thiserror::Error;

use crate::closed_loop::LoopConfig;
use crate::control::{ControllerConfig, Gains, Shaper, ShaperKind};
use crate::limits::{self, Limit};
use crate::sim::PlantParams;

/// Every setting, flat on the wire (its OpenAPI schema is generated from [`FIELDS`] in
/// `server::http::settings_schema`). The gains and the controller options are the pure layers'
/// own types, flattened, so each of those fields is declared once, where the controller uses it; the
/// plant what-ifs and the encoder switch, which only the closed loop applies, are declared here.
/// `Default` is the spec's configuration (Kbd = 40 1/s, filtered tde, flipped damping sign, H12
/// at q_d, quantised encoders, nominal plant).
///
/// Unknown fields: serde cannot deny them through `flatten`; every input goes through
/// [`SettingsPatch::from_json`], which checks each key against [`FIELDS`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Kp, Kd, Kbd, damping on/off.
    #[serde(flatten)]
    pub gains: Gains,
    /// tde, damping sign, H12 argument, filter cutoff and order, M̂, torque limit.
    #[serde(flatten)]
    pub controller: ControllerConfig,
    /// Encoder quantisation (default: on).
    pub quantize: bool,
    /// True base stiffness k_b [N/m] (default: 38.67).
    pub base_stiffness: f64,
    /// True base carriage mass m_b [kg] (default: 4.0).
    pub base_mass: f64,
    /// True base viscous damping c_b [N s/m] (default: 1.35).
    pub base_damping: f64,
    /// Multiplier of the joint friction the controller does not know [-] (default: 1).
    pub friction_scale: f64,
    /// Input shaper on the reference: off (default), zv, zvd or ei.
    pub shaper: ShaperKind,
    /// Damped frequency ω_d the shaper is designed for [rad/s] (default: `None`, the base
    /// mode of the nominal plant from the analysis, at the motion's final posture).
    pub shaper_wd: Option<f64>,
    /// Damping ratio ζ the shaper is designed for [-] (default: `None`, from the analysis like
    /// `shaper_wd`).
    pub shaper_zeta: Option<f64>,
    /// Half-width of the absolute settling band of `settling_time_abs_s` [mm] (default: 1).
    pub settling_band_abs_mm: f64,
}

impl Default for Settings {
    fn default() -> Self {
        let l = LoopConfig::default();
        let p = PlantParams::default();
        Self {
            gains: Gains::default(),
            controller: ControllerConfig::default(),
            quantize: l.quantize,
            base_stiffness: p.base_stiffness,
            base_mass: p.base_mass,
            base_damping: p.base_damping,
            // A multiplier: 1 is the nominal friction of `PlantParams::default()`.
            friction_scale: 1.0,
            shaper: ShaperKind::Off,
            shaper_wd: None,
            shaper_zeta: None,
            settling_band_abs_mm: crate::metrics::ABS_BAND_M * 1e3,
        }
    }
}

/// Which API view a field belongs to: `/api/gains` or `/api/config`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// Gains: may change every tick.
    Gains,
    /// Controller options and plant what-ifs.
    Config,
}

/// The allowed values of one field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Domain {
    /// A finite number in the range.
    Number(Limit),
    /// An integer in the range.
    Integer(Limit),
    /// Two numbers, each in the range.
    Pair(Limit),
    /// `null` (off) or a number in the range.
    OptionalNumber(Limit),
    /// `true` or `false`.
    Bool,
    /// One of these strings.
    Choice(&'static [&'static str]),
}

impl Domain {
    /// The allowed values in words, e.g. `0 ≤ kbd ≤ 1000 [1/s]`.
    pub fn allowed(&self) -> String {
        match self {
            Self::Number(l) | Self::Integer(l) => l.allowed(),
            Self::Pair(l) => format!("[a, b] with {}", l.allowed()),
            Self::OptionalNumber(l) => format!("null (off) or {}", l.allowed()),
            Self::Bool => "true | false".into(),
            Self::Choice(c) => c.join(" | "),
        }
    }

    /// The numeric range, if the field is numeric.
    pub fn limit(&self) -> Option<Limit> {
        match self {
            Self::Number(l) | Self::Integer(l) | Self::Pair(l) | Self::OptionalNumber(l) => {
                Some(*l)
            }
            Self::Bool | Self::Choice(_) => None,
        }
    }
}

/// One field's metadata.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    /// Name as the API and the echo spell it (the CLI flag is this in kebab-case).
    pub name: &'static str,
    /// API view.
    pub group: Group,
    /// Allowed values.
    pub domain: Domain,
    /// One-line help (the CLI adds the unit, range and default).
    pub help: &'static str,
}

/// Every field of [`Settings`], in declaration order.
pub const FIELDS: [Field; 26] = [
    field("kp", Group::Gains, Domain::Pair(limits::KP), "Kp1,Kp2"),
    field("kd", Group::Gains, Domain::Pair(limits::KD), "Kd1,Kd2"),
    field(
        "kbd",
        Group::Gains,
        Domain::Number(limits::KBD),
        "Base damping rate Kbd (0 = PD + acceleration feedback only)",
    ),
    field("damping", Group::Gains, Domain::Bool, "Base damping on/off"),
    field(
        "tde",
        Group::Config,
        Domain::Choice(&["filtered", "raw"]),
        "Time-delay estimate: filtered (default) or raw (paper literal, diverges)",
    ),
    field(
        "damping_sign",
        Group::Config,
        Domain::Choice(&["flipped", "paper"]),
        "Damping sign: flipped (default, damps) or paper (σ = −1, anti-damping)",
    ),
    field(
        "h12_arg",
        Group::Config,
        Domain::Choice(&["qd", "q"]),
        "Argument of H12: qd (default) or q",
    ),
    field(
        "filter_hz",
        Group::Config,
        Domain::Number(limits::FILTER_HZ),
        "Butterworth cutoff",
    ),
    field(
        "filter_order",
        Group::Config,
        Domain::Integer(limits::FILTER_ORDER),
        "Butterworth order",
    ),
    field("mhat", Group::Config, Domain::Pair(limits::MHAT), "M̂11,M̂22"),
    field(
        "torque_limit",
        Group::Config,
        Domain::OptionalNumber(limits::TORQUE_LIMIT),
        "Symmetric joint torque limit (off = none)",
    ),
    field(
        "law",
        Group::Config,
        Domain::Choice(&["lew_moon", "lqg", "lqr_ideal", "scheduled"]),
        "Control law: lew_moon (default, the paper's), lqg (LQR + Kalman filter on the encoders), \
         lqr_ideal (LQR on the true state: a bound, not realisable), scheduled (Lew & Moon with \
         Kbd = min(Kbd, (1 − margin) × the linear limit at q_d))",
    ),
    field(
        "lqg_base",
        Group::Config,
        Domain::Number(limits::LQG_BASE),
        "LQG weight of the base displacement y²",
    ),
    field(
        "lqg_base_rate",
        Group::Config,
        Domain::Number(limits::LQG_BASE_RATE),
        "LQG weight of the base rate ẏ²",
    ),
    field(
        "lqg_joint",
        Group::Config,
        Domain::Number(limits::LQG_JOINT),
        "LQG weight of each joint error e²",
    ),
    field(
        "lqg_torque",
        Group::Config,
        Domain::Number(limits::LQG_TORQUE),
        "LQG weight of each torque τ²",
    ),
    field(
        "schedule_margin",
        Group::Config,
        Domain::Number(limits::SCHEDULE_MARGIN),
        "Scheduled law: margin below the linear Kbd limit at q_d, as a fraction",
    ),
    field(
        "quantize",
        Group::Config,
        Domain::Bool,
        "Encoder quantisation",
    ),
    field(
        "base_stiffness",
        Group::Config,
        Domain::Number(limits::BASE_STIFFNESS),
        "True base stiffness k_b",
    ),
    field(
        "base_mass",
        Group::Config,
        Domain::Number(limits::BASE_MASS),
        "True base carriage mass m_b",
    ),
    field(
        "base_damping",
        Group::Config,
        Domain::Number(limits::BASE_DAMPING),
        "True base damping c_b",
    ),
    field(
        "friction_scale",
        Group::Config,
        Domain::Number(limits::FRICTION_SCALE),
        "Multiplier of the joint friction the controller does not know",
    ),
    field(
        "shaper",
        Group::Config,
        Domain::Choice(&["off", "zv", "zvd", "ei"]),
        "Input shaper on the reference: off (default), zv, zvd or ei (the motion lengthens by it)",
    ),
    field(
        "shaper_wd",
        Group::Config,
        Domain::OptionalNumber(limits::SHAPER_WD),
        "Damped frequency the shaper is designed for (off = the nominal plant's base mode from the analysis)",
    ),
    field(
        "shaper_zeta",
        Group::Config,
        Domain::OptionalNumber(limits::SHAPER_ZETA),
        "Damping ratio the shaper is designed for (off = the nominal plant's base mode from the analysis)",
    ),
    field(
        "settling_band_abs_mm",
        Group::Config,
        Domain::Number(limits::SETTLING_BAND_ABS_MM),
        "Half-width of the absolute settling band of settling_time_abs_s",
    ),
];

const fn field(name: &'static str, group: Group, domain: Domain, help: &'static str) -> Field {
    Field {
        name,
        group,
        domain,
        help,
    }
}

/// The metadata of the field called `name`.
pub fn field_named(name: &str) -> Option<&'static Field> {
    FIELDS.iter().find(|f| f.name == name)
}

/// The names of the fields in `group` (all fields for `None`), comma-separated.
pub fn names(group: Option<Group>) -> String {
    FIELDS
        .iter()
        .filter(|f| group.is_none_or(|g| f.group == g))
        .map(|f| f.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A rejected setting: which field, what is wrong, and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{message} (allowed: {allowed})")]
pub struct SettingsError {
    /// The offending field, e.g. `kbd` or `kp[1]`; empty when the input is not an object.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// The allowed values.
    pub allowed: String,
}

impl SettingsError {
    fn new(field: &str, message: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self {
            field: field.to_string(),
            message: message.into(),
            allowed: allowed.into(),
        }
    }
}

/// A partial update: some fields of [`Settings`] as JSON (the body of a PATCH, the CLI's
/// flags). Applying it checks every field and changes nothing on error.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SettingsPatch(pub Map<String, Value>);

impl SettingsPatch {
    /// The patch in `body`, which must be a JSON object whose keys are fields of `group`
    /// (any field for `None`).
    pub fn from_json(body: &Value, group: Option<Group>) -> Result<Self, SettingsError> {
        let obj = body.as_object().ok_or_else(|| {
            SettingsError::new("", "the body must be a JSON object", names(group))
        })?;
        for k in obj.keys() {
            let known = field_named(k).is_some_and(|f| group.is_none_or(|g| f.group == g));
            if !known {
                return Err(SettingsError::new(
                    k,
                    format!("unknown field {k:?}"),
                    names(group),
                ));
            }
        }
        let mut obj = obj.clone();
        // JSON Schema's `integer` (and the CLI) take 5.0 as 5; a fraction fails validation.
        for f in FIELDS
            .iter()
            .filter(|f| matches!(f.domain, Domain::Integer(_)))
        {
            if let Some(v) = obj.get_mut(f.name)
                && !v.is_u64()
                && let Some(x) = v.as_f64()
                && x.fract() == 0.0
                && (0.0..=f64::from(u32::MAX)).contains(&x)
            {
                *v = Value::from(x as u64);
            }
        }
        Ok(Self(obj))
    }

    /// Checks that every field of `group` is present (a PUT replaces the whole view).
    pub fn require_all(&self, group: Group) -> Result<(), SettingsError> {
        match FIELDS
            .iter()
            .find(|f| f.group == group && !self.0.contains_key(f.name))
        {
            Some(f) => Err(SettingsError::new(
                f.name,
                format!("{} is required by PUT", f.name),
                names(Some(group)),
            )),
            None => Ok(()),
        }
    }

    /// Sets `name` to `value` (JSON).
    pub fn set(&mut self, name: &str, value: Value) {
        self.0.insert(name.to_string(), value);
    }

    /// True if the patch sets no field.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl Settings {
    /// `self` with `patch` applied and validated; `self` is not changed.
    pub fn patched(&self, patch: &SettingsPatch) -> Result<Settings, SettingsError> {
        let mut v = self.to_json();
        let Value::Object(obj) = &mut v else {
            unreachable!("Settings serialises to an object")
        };
        for (k, x) in &patch.0 {
            obj.insert(k.clone(), x.clone());
        }
        let next: Settings = match serde_json::from_value(v) {
            Ok(s) => s,
            Err(_) => return Err(self.first_type_error(patch)),
        };
        next.validate()?;
        Ok(next)
    }

    /// The field of `patch` whose value has the wrong type, with serde's message.
    fn first_type_error(&self, patch: &SettingsPatch) -> SettingsError {
        for (k, x) in &patch.0 {
            let mut v = self.to_json();
            v[k.as_str()] = x.clone();
            if let Err(e) = serde_json::from_value::<Settings>(v) {
                let allowed = field_named(k).map_or_else(String::new, |f| f.domain.allowed());
                return SettingsError::new(k, format!("{k}: {e}"), allowed);
            }
        }
        SettingsError::new("", "the settings could not be read", names(None))
    }

    /// Checks every field against its [`Domain`]; the error names the field (`kp[1]` for one
    /// element of a pair) and its allowed range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let v = self.to_json();
        for f in &FIELDS {
            check(f, &v[f.name])?;
        }
        Ok(())
    }

    /// The settings as a JSON object (every field).
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("Settings serialises: plain numbers, bools, strings")
    }

    /// The fields of one API view as a JSON object (`/api/gains`, `/api/config`).
    pub fn view(&self, group: Group) -> Value {
        let mut v = self.to_json();
        if let Value::Object(obj) = &mut v {
            obj.retain(|k, _| field_named(k).is_some_and(|f| f.group == group));
        }
        v
    }

    /// `self` with the numeric setting `name` set to `x`. `name` is a field (`kbd`,
    /// `base_stiffness`, …) or one element of a pair (`kp1`, `kd2`, `mhat1`); kebab-case works
    /// too. Validated like a patch.
    pub fn with_number(&self, name: &str, x: f64) -> Result<Settings, SettingsError> {
        let (field, element) = numeric_target(name)?;
        let mut value = self.to_json()[field.name].clone();
        let x = match field.domain {
            // An integer setting takes whole numbers only; anything else fails validation.
            Domain::Integer(_) if x.fract() == 0.0 && x >= 0.0 => Value::from(x as u64),
            _ => Value::from(x),
        };
        match element {
            Some(j) => value[j] = x,
            None => value = x,
        }
        let mut patch = SettingsPatch::default();
        patch.set(field.name, value);
        self.patched(&patch)
    }

    /// The gains the controller uses every tick.
    pub fn gains(&self) -> Gains {
        self.gains
    }

    /// The closed-loop configuration: controller options, sensors and the true plant (the
    /// controller keeps its nominal model whatever the what-ifs say).
    pub fn loop_config(&self) -> LoopConfig {
        let plant = PlantParams {
            base_stiffness: self.base_stiffness,
            base_mass: self.base_mass,
            base_damping: self.base_damping,
            ..PlantParams::default()
        }
        .with_friction_scale(self.friction_scale);
        LoopConfig {
            controller: self.controller,
            quantize: self.quantize,
            plant,
            shaper: self.shaper_design(None),
            hold_shapers: LoopConfig::default().hold_shapers,
            // The scheduled law's table needs the analysis: `analysis::schedule::loop_config`.
            schedule: None,
            // The LQG designs: `closed_loop::complete_designs` (or the loop's construction).
            lqg: crate::control::LqgTable::default(),
        }
    }

    /// True when the shaper is on and its ω_d or ζ is left to the analysis: then the layer
    /// that runs the loop computes the nominal plant's base mode and passes it to
    /// [`shaper_design`](Self::shaper_design) ([`loop_config`](Self::loop_config) alone does
    /// not shape such a reference).
    pub fn shaper_needs_mode(&self) -> bool {
        self.shaper != ShaperKind::Off && (self.shaper_wd.is_none() || self.shaper_zeta.is_none())
    }

    /// The shaper these settings ask for: ω_d and ζ from `shaper_wd` / `shaper_zeta` where
    /// given, else from `mode` = (ω_d [rad/s], ζ), the base mode the caller computed; no
    /// shaping when it is off or a value is still missing.
    pub fn shaper_design(&self, mode: Option<(f64, f64)>) -> Shaper {
        let wd = self.shaper_wd.or(mode.map(|m| m.0));
        let zeta = self.shaper_zeta.or(mode.map(|m| m.1));
        match (wd, zeta) {
            (Some(wd), Some(zeta)) => Shaper::design(self.shaper, wd, zeta),
            _ => Shaper::none(),
        }
    }

    /// True when going from `old` to `self` needs the run to be rebuilt: a new filter design, a
    /// new plant or a new law (its design: LQG weights, schedule margin). Everything else the
    /// loop applies on the next tick. Allocation-free (the loop thread calls it).
    pub fn needs_reset(&self, old: &Settings) -> bool {
        let (a, b) = (self.loop_config(), old.loop_config());
        a.plant != b.plant
            || a.controller.filter_hz != b.controller.filter_hz
            || a.controller.filter_order != b.controller.filter_order
            || a.controller.law != b.controller.law
            || a.controller.lqg != b.controller.lqg
            || a.controller.schedule_margin != b.controller.schedule_margin
    }
}

/// Every name a sweep may vary: the numeric settings, and each joint of a pair (`kp1`, `kp2`).
pub fn numeric_names() -> Vec<String> {
    FIELDS
        .iter()
        .filter(|f| f.domain.limit().is_some())
        .flat_map(|f| match f.domain {
            Domain::Pair(_) => vec![format!("{}1", f.name), format!("{}2", f.name)],
            _ => vec![f.name.to_string()],
        })
        .collect()
}

/// The field and pair element a sweep name refers to.
pub fn numeric_target(name: &str) -> Result<(&'static Field, Option<usize>), SettingsError> {
    let name = name.replace('-', "_");
    let numeric = || numeric_names().join(", ");
    if let Some(f) = field_named(&name)
        && !matches!(f.domain, Domain::Pair(_))
        && f.domain.limit().is_some()
    {
        return Ok((f, None));
    }
    for j in 0..2 {
        let suffix = ["1", "2"][j];
        if let Some(base) = name.strip_suffix(suffix)
            && let Some(f) = field_named(base).filter(|f| matches!(f.domain, Domain::Pair(_)))
        {
            return Ok((f, Some(j)));
        }
    }
    Err(SettingsError::new(
        "param",
        format!("{name:?} is not a numeric setting"),
        numeric(),
    ))
}

fn check(f: &Field, v: &Value) -> Result<(), SettingsError> {
    let number = |name: &str, x: &Value, l: &Limit| -> Result<(), SettingsError> {
        match x.as_f64() {
            Some(x) if l.contains(x) => Ok(()),
            Some(x) => Err(SettingsError::new(
                name,
                format!("{name} = {x} is out of range"),
                f.domain.allowed(),
            )),
            None => Err(SettingsError::new(
                name,
                format!("{name} must be a finite number"),
                f.domain.allowed(),
            )),
        }
    };
    match &f.domain {
        Domain::Number(l) | Domain::Integer(l) => number(f.name, v, l),
        Domain::OptionalNumber(l) => {
            if v.is_null() {
                Ok(())
            } else {
                number(f.name, v, l)
            }
        }
        Domain::Pair(l) => {
            for j in 0..2 {
                number(&format!("{}[{j}]", f.name), &v[j], l)?;
            }
            Ok(())
        }
        // The type itself allows only these.
        Domain::Bool | Domain::Choice(_) => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_field_has_metadata_and_nothing_else_does() {
        let v = Settings::default().to_json();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        let mut declared: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
        let mut sorted = keys.clone();
        sorted.sort();
        declared.sort();
        assert_eq!(sorted, declared);
    }

    #[test]
    fn defaults_are_valid_and_the_spec_values() {
        let s = Settings::default();
        s.validate().unwrap();
        assert_eq!(s.gains.kbd, 40.0);
        assert_eq!(s.base_stiffness, 38.67);
        assert_eq!(s.controller.mhat, [0.028, 0.005]);
        assert_eq!(s.loop_config(), LoopConfig::default());
        assert_eq!(s.gains(), Gains::default());
    }

    #[test]
    fn choices_match_the_enums() {
        // Every listed choice deserialises, so the table cannot drift from the enums.
        for f in &FIELDS {
            if let Domain::Choice(options) = f.domain {
                for o in options {
                    let mut p = SettingsPatch::default();
                    p.set(f.name, json!(o));
                    Settings::default()
                        .patched(&p)
                        .unwrap_or_else(|e| panic!("{}={o}: {e}", f.name));
                }
            }
        }
    }

    #[test]
    fn patch_names_the_field_and_changes_nothing() {
        let s = Settings::default();
        for (body, field) in [
            (json!({"kbd": -1}), "kbd"),
            (json!({"kbd": "NaN"}), "kbd"),
            (json!({"kbd": 1e6}), "kbd"),
            (json!({"kp": [1.0]}), "kp"),
            (json!({"kp": [1.0, 900.0]}), "kp[1]"),
            (json!({"kp": [1.0, "x"]}), "kp"),
            (json!({"damping": 1}), "damping"),
            (json!({"tde": "magic"}), "tde"),
            (json!({"filter_order": 2.5}), "filter_order"),
            (json!({"filter_order": 9}), "filter_order"),
            (json!({"filter_hz": 1000}), "filter_hz"),
            (json!({"torque_limit": 0.0}), "torque_limit"),
            (json!({"bogus": 1}), "bogus"),
        ] {
            let p = SettingsPatch::from_json(&body, None);
            let e = p.and_then(|p| s.patched(&p)).unwrap_err();
            assert_eq!(e.field, field, "{body}: {e}");
            assert!(!e.allowed.is_empty(), "{body}");
        }
        let p = SettingsPatch::from_json(&json!({"kbd": 55, "torque_limit": null}), None).unwrap();
        let next = s.patched(&p).unwrap();
        assert_eq!(next.gains.kbd, 55.0);
        assert_eq!(next.controller.torque_limit, None);
    }

    #[test]
    fn groups_and_put() {
        let e = SettingsPatch::from_json(&json!({"tde": "raw"}), Some(Group::Gains)).unwrap_err();
        assert_eq!(e.field, "tde");
        let p = SettingsPatch::from_json(&json!({"kbd": 1.0}), Some(Group::Gains)).unwrap();
        assert_eq!(p.require_all(Group::Gains).unwrap_err().field, "kp");
        let g = Settings::default().view(Group::Gains);
        assert_eq!(
            g,
            json!({"kp": [30.0, 30.0], "kd": [0.8, 0.6], "kbd": 40.0, "damping": true})
        );
        let c = Settings::default().view(Group::Config);
        assert_eq!(c.as_object().unwrap().len(), 22);
    }

    #[test]
    fn reset_only_for_filters_and_plant() {
        let s = Settings::default();
        let live = Settings {
            gains: Gains {
                kbd: 3.0,
                ..s.gains
            },
            controller: ControllerConfig {
                tde: crate::control::Tde::Raw,
                mhat: [0.02, 0.004],
                torque_limit: Some(1.0),
                ..s.controller
            },
            quantize: false,
            ..s
        };
        assert!(!live.needs_reset(&s));
        for f in [
            Settings {
                controller: ControllerConfig {
                    filter_hz: 5.0,
                    ..s.controller
                },
                ..s
            },
            Settings {
                controller: ControllerConfig {
                    filter_order: 2,
                    ..s.controller
                },
                ..s
            },
            Settings {
                base_mass: 5.0,
                ..s
            },
            Settings {
                friction_scale: 0.5,
                ..s
            },
        ] {
            assert!(f.needs_reset(&s));
        }
    }

    #[test]
    fn with_number_reaches_pairs_and_checks_ranges() {
        let s = Settings::default();
        assert_eq!(s.with_number("kp2", 12.0).unwrap().gains.kp, [30.0, 12.0]);
        assert_eq!(
            s.with_number("filter-hz", 6.0)
                .unwrap()
                .controller
                .filter_hz,
            6.0
        );
        assert_eq!(s.with_number("kbd", -1.0).unwrap_err().field, "kbd");
        assert_eq!(s.with_number("tde", 1.0).unwrap_err().field, "param");
        assert_eq!(s.with_number("kp", 1.0).unwrap_err().field, "param");
    }
}
