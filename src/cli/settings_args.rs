//! The settings flags: one `--kebab-name` per field of [`Settings`], generated from
//! [`FIELDS`] (so a new setting gets its flag, range check and default without touching this
//! file). The `simulate` command line that reproduces a run is `experiment::simulate_command`.

use clap::{Arg, ArgMatches, Args};
use serde_json::Value;

use crate::experiment::cli_value;
use crate::settings::{Domain, FIELDS, Field, Settings, SettingsError, SettingsPatch};

/// The settings flags: one `--kebab-name` per field of [`Settings`]; each overrides
/// `Settings::default()`.
#[derive(Debug, Clone, Default)]
pub struct SettingsArgs {
    /// The fields given on the command line (already range-checked by the parser).
    pub patch: SettingsPatch,
}

impl SettingsArgs {
    /// `Settings::default()` with the flags applied.
    pub fn settings(&self) -> Result<Settings, SettingsError> {
        Settings::default().patched(&self.patch)
    }
}

fn leak(s: String) -> &'static str {
    // Flag names are built once per process, at parse time.
    Box::leak(s.into_boxed_str())
}

fn number(s: &str, f: &Field) -> Result<f64, String> {
    let l = f.domain.limit().expect("numeric field");
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number; allowed: {}", f.domain.allowed()))?;
    l.check(x)
}

/// Parses one flag's text into the JSON value of its field, checking its range.
fn parse_value(s: &str, f: &'static Field) -> Result<Value, String> {
    match f.domain {
        Domain::Number(_) => number(s, f).map(Value::from),
        Domain::Integer(_) => {
            let x = number(s, f)?;
            if x.fract() != 0.0 {
                return Err(format!("not an integer; allowed: {}", f.domain.allowed()));
            }
            Ok(Value::from(x as u64))
        }
        Domain::Pair(_) => {
            let parts: Vec<&str> = s.split(',').collect();
            if parts.len() != 2 {
                return Err(format!(
                    "expected two comma-separated values A,B; allowed: {}",
                    f.domain.allowed()
                ));
            }
            Ok(Value::from(vec![
                number(parts[0], f)?,
                number(parts[1], f)?,
            ]))
        }
        Domain::OptionalNumber(_) => match s.trim() {
            "off" | "none" => Ok(Value::Null),
            t => number(t, f).map(Value::from),
        },
        Domain::Bool => match s.trim() {
            "on" | "true" => Ok(Value::Bool(true)),
            "off" | "false" => Ok(Value::Bool(false)),
            _ => Err("allowed: on | off".into()),
        },
        Domain::Choice(options) => options
            .iter()
            .find(|o| **o == s.trim())
            .map(|o| Value::from(*o))
            .ok_or_else(|| format!("allowed: {}", options.join(" | "))),
    }
}

impl Args for SettingsArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        let defaults = Settings::default().to_json();
        FIELDS.iter().fold(cmd, |cmd, f| {
            let value_name = match f.domain {
                Domain::Pair(_) => "A,B",
                Domain::Bool => "on|off",
                Domain::Choice(_) => "CHOICE",
                _ => "X",
            };
            let allowed = match f.domain {
                Domain::Bool => "on | off".into(),
                Domain::OptionalNumber(l) => format!("off or {}", l.allowed()),
                _ => f.domain.allowed(),
            };
            cmd.arg(
                Arg::new(f.name)
                    .long(leak(f.name.replace('_', "-")))
                    .value_name(value_name)
                    .help(format!(
                        "{}; {allowed} (default: {})",
                        f.help,
                        cli_value(&defaults[f.name])
                    ))
                    .value_parser(move |s: &str| parse_value(s, f)),
            )
        })
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

impl clap::FromArgMatches for SettingsArgs {
    fn from_arg_matches(m: &ArgMatches) -> Result<Self, clap::Error> {
        let mut patch = SettingsPatch::default();
        for f in &FIELDS {
            if let Some(v) = m.get_one::<Value>(f.name) {
                patch.set(f.name, v.clone());
            }
        }
        Ok(Self { patch })
    }

    fn update_from_arg_matches(&mut self, m: &ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}
