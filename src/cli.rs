//! Command-line interface (clap): `serve` (the default), `simulate` and `sweep`. Parsing and
//! range checks only; the work lives in `experiment`, `sweep`, `telemetry` and `server`.
//! The settings flags are generated from [`crate::settings::FIELDS`], one per setting, so a
//! new setting gets its flag, range check and default without touching this file.

use std::net::IpAddr;
use std::path::PathBuf;

use clap::{Arg, ArgMatches, Args, Parser, Subcommand, ValueEnum};
use serde_json::Value;

use crate::control::TrajectoryKind;
use crate::experiment::Experiment;
use crate::limits;
use crate::settings::{Domain, FIELDS, Field, Settings, SettingsError, SettingsPatch};
use crate::telemetry::{RerunMode, RerunOptions};

/// Top-level command line.
#[derive(Debug, Parser)]
#[command(
    name = "active-damping",
    version,
    about = "Lew & Moon (2001) active damping of a compliant-base 2R arm: live tuning server and headless experiments"
)]
pub struct Cli {
    /// What to do; without a subcommand the live server starts (`serve`).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the live 500 Hz simulation with the dashboard and the HTTP API (default).
    #[command(allow_negative_numbers = true)]
    Serve(ServeArgs),
    /// Run one experiment headless, faster than real time; the last stdout line is the metrics JSON.
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Sweep one setting over a range in parallel; one metrics JSON line per value, then a summary.
    #[command(allow_negative_numbers = true)]
    Sweep(SweepArgs),
}

/// `serve` flags.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Address to listen on. Anything but loopback requires a token.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// HTTP port; 0 picks a free one.
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Bearer token required on every /api request (generated if binding non-loopback without one).
    #[arg(long)]
    pub token: Option<String>,
    /// Answer for this host name too (besides IP addresses and localhost); repeatable. Requests
    /// naming any other host are refused (DNS rebinding).
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_hosts: Vec<String>,
    /// Rerun telemetry: web | connect[=URL] | spawn | save=PATH.rrd | off.
    #[arg(long, default_value = "web")]
    pub rerun: String,
    /// Address the Rerun gRPC and web-viewer servers bind to (they have no token: keep them
    /// on loopback unless you mean it).
    #[arg(long, default_value = "127.0.0.1")]
    pub rerun_bind: IpAddr,
    /// Port of the Rerun gRPC server in `web` mode.
    #[arg(long, default_value_t = 9876)]
    pub rerun_grpc_port: u16,
    /// Port of the Rerun web viewer in `web` mode.
    #[arg(long, default_value_t = 9090)]
    pub rerun_web_port: u16,
    /// Memory limit of the Rerun gRPC server buffer [MB]; older data is dropped beyond it.
    #[arg(long, default_value_t = 256)]
    pub rerun_memory_mb: u64,
    /// Sample rate of the live Rerun stream [Hz], 1 ≤ rate ≤ 500 (500 = every sample). Only
    /// the live stream is decimated; `--rerun save=…` and `simulate --rrd` stay at 500 Hz.
    #[arg(long, default_value_t = crate::telemetry::DEFAULT_LIVE_RATE_HZ)]
    pub rerun_rate: u32,
    /// The run notebook (SQLite) every motion run is recorded in: a PATH, `default` (the
    /// user's data directory, e.g. ~/.local/share/active-damping/notebook.sqlite) or `none`.
    #[arg(long, default_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: crate::notebook::DbTarget,
    /// Initial settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
}

impl Default for ServeArgs {
    fn default() -> Self {
        // Exactly what `serve` with no flags parses to.
        let cli = Cli::parse_from(["active-damping", "serve"]);
        match cli.command {
            Some(Command::Serve(a)) => a,
            _ => unreachable!("`serve` parses to Command::Serve"),
        }
    }
}

impl ServeArgs {
    /// The Rerun options these flags describe.
    pub fn rerun_options(&self) -> Result<RerunOptions, String> {
        let m = self.rerun.trim();
        let mode = match m {
            "off" => RerunMode::Off,
            "web" => RerunMode::Web {
                grpc_port: self.rerun_grpc_port,
                web_port: self.rerun_web_port,
            },
            "spawn" => RerunMode::Spawn,
            "connect" => RerunMode::Connect(format!(
                "rerun+http://127.0.0.1:{}/proxy",
                self.rerun_grpc_port
            )),
            _ if m.starts_with("connect=") => RerunMode::Connect(m["connect=".len()..].to_string()),
            _ if m.starts_with("save=") && m.len() > 5 => RerunMode::Save(PathBuf::from(&m[5..])),
            _ => {
                return Err(format!(
                    "invalid value '{m}' for '--rerun': allowed: web | connect[=URL] | spawn | save=PATH.rrd | off"
                ));
            }
        };
        if self.rerun_memory_mb == 0 || self.rerun_memory_mb > 1 << 20 {
            return Err("invalid value for '--rerun-memory-mb': allowed: 1 ≤ MB ≤ 1048576".into());
        }
        let max_rate = crate::closed_loop::TICKS_PER_SECOND as u32;
        if !(1..=max_rate).contains(&self.rerun_rate) {
            return Err(format!(
                "invalid value '{}' for '--rerun-rate': allowed: 1 ≤ rate ≤ {max_rate} [Hz]",
                self.rerun_rate
            ));
        }
        Ok(RerunOptions {
            mode,
            bind: self.rerun_bind,
            memory_limit: self.rerun_memory_mb << 20,
            live_rate_hz: self.rerun_rate,
        })
    }
}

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

/// How a setting's value reads on the command line (pairs as `A,B`, booleans as on/off).
fn cli_value(v: &Value) -> String {
    match v {
        Value::Array(a) => a.iter().map(cli_value).collect::<Vec<_>>().join(","),
        Value::Bool(b) => if *b { "on" } else { "off" }.into(),
        Value::Null => "off".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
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

/// Reference motions, as the CLI spells them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrajectoryArg {
    /// The paper's joint-space cubic (0,0) → (1,1) in 2 s.
    Cubic,
    /// The paper's Cartesian circle.
    Circle,
}

impl From<TrajectoryArg> for TrajectoryKind {
    fn from(t: TrajectoryArg) -> Self {
        match t {
            TrajectoryArg::Cubic => Self::Cubic,
            TrajectoryArg::Circle => Self::Circle,
        }
    }
}

fn duration(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number; allowed: {}", limits::DURATION.allowed()))?;
    limits::DURATION.check(x)
}

/// Experiment flags shared by `simulate` and `sweep`; defaults are the spec's.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Reference motion.
    #[arg(long, value_enum, default_value = "cubic")]
    pub trajectory: TrajectoryArg,
    /// Run length [s], 0.002 ≤ duration ≤ 3600.
    #[arg(long, default_value = "30", value_parser = duration)]
    pub duration: f64,
    /// The settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
}

impl ExperimentArgs {
    /// The experiment these flags describe.
    pub fn experiment(&self) -> Result<Experiment, SettingsError> {
        Ok(Experiment {
            trajectory: self.trajectory.into(),
            duration: self.duration,
            settings: self.settings.settings()?,
        })
    }
}

/// `simulate` flags.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// The experiment.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
    /// Write spec §9's CSV columns at 500 Hz to this file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write a Rerun recording (.rrd) of the run to this file.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Record the run in a run notebook too (as `serve` does): PATH, or no value for the
    /// default one in the user's data directory.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
}

/// The `active-damping simulate …` command line of a run: the trajectory, the duration and
/// every setting as its flag (all of them, so a later change of a default cannot change what
/// it reproduces). The run notebook's experiment card prints it; a test parses it back.
pub fn simulate_command(trajectory: TrajectoryKind, duration: f64, settings: &Settings) -> String {
    let traj = match trajectory {
        TrajectoryKind::Cubic => "cubic",
        TrajectoryKind::Circle => "circle",
    };
    // Whole ticks, inside the flag's range.
    let ticks = (duration / crate::closed_loop::DT).round().max(1.0);
    let duration = ((ticks * crate::closed_loop::DT) * 1e3).round() / 1e3;
    let duration = duration.clamp(limits::DURATION.min, limits::DURATION.max);
    let mut cmd = format!("active-damping simulate --trajectory {traj} --duration {duration}");
    let v = settings.to_json();
    for f in &FIELDS {
        cmd.push_str(&format!(
            " --{} {}",
            f.name.replace('_', "-"),
            cli_value(&v[f.name])
        ));
    }
    cmd
}

/// `sweep` flags.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Setting to vary: any numeric setting (kbd, filter_hz, base_stiffness, …) or one joint of
    /// a pair (kp1, kp2, kd1, kd2, mhat1, mhat2); kebab-case works too.
    #[arg(long)]
    pub param: String,
    /// First value (inside the setting's range).
    #[arg(long)]
    pub from: f64,
    /// Last value (inside the setting's range).
    #[arg(long)]
    pub to: f64,
    /// Number of values, 1 ≤ steps ≤ 10000.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub steps: u32,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
    /// Record every swept run in a run notebook too (tagged `sweep` and `sweep:PARAM`, the
    /// summary as its note): PATH, or no value for the default one.
    #[arg(long, num_args = 0..=1, default_missing_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: Option<crate::notebook::DbTarget>,
}

impl SweepArgs {
    /// The canonical name of the swept setting (`kbd`, `kp1`, `filter_hz`, …).
    pub fn param_name(&self) -> String {
        self.param.replace('-', "_")
    }

    /// Checks `--param`, `--from` and `--to`: `Err((flag, message))`.
    pub fn validate(&self, base: &Settings) -> Result<(), (&'static str, String)> {
        crate::settings::numeric_target(&self.param)
            .map_err(|e| ("--param", format!("{}; allowed: {}", e.message, e.allowed)))?;
        for (flag, v) in [("--from", self.from), ("--to", self.to)] {
            base.with_number(&self.param, v)
                .map_err(|e| (flag, format!("{}; allowed: {}", e.message, e.allowed)))?;
        }
        // Every value in between too (an integer setting needs whole steps).
        for v in self.values() {
            base.with_number(&self.param, v).map_err(|e| {
                (
                    "--steps",
                    format!("value {v}: {}; allowed: {}", e.message, e.allowed),
                )
            })?;
        }
        Ok(())
    }

    /// The swept values, evenly spaced from `from` to `to`.
    pub fn values(&self) -> Vec<f64> {
        let n = self.steps as usize;
        if n == 1 {
            return vec![self.from];
        }
        (0..n)
            .map(|i| self.from + (self.to - self.from) * i as f64 / (n - 1) as f64)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("active-damping").chain(args.iter().copied()))
    }

    #[test]
    fn every_setting_has_a_flag_and_flags_override_defaults() {
        let mut argv = vec!["simulate"];
        let mut owned = Vec::new();
        let d = Settings::default().to_json();
        for f in &FIELDS {
            owned.push(format!("--{}", f.name.replace('_', "-")));
            owned.push(cli_value(&d[f.name]));
        }
        argv.extend(owned.iter().map(|s| s.as_str()));
        let Some(Command::Simulate(a)) = parse(&argv).unwrap().command else {
            panic!("simulate")
        };
        assert_eq!(a.experiment.settings.patch.0.len(), FIELDS.len());
        assert_eq!(
            a.experiment.experiment().unwrap().settings,
            Settings::default()
        );

        let Some(Command::Simulate(a)) =
            parse(&["simulate", "--base-mass", "5", "--damping", "off"])
                .unwrap()
                .command
        else {
            panic!("simulate")
        };
        let s = a.experiment.experiment().unwrap().settings;
        assert_eq!(s.base_mass, 5.0);
        assert!(!s.gains.damping);
        assert_eq!(s.gains.kbd, Settings::default().gains.kbd);
    }

    #[test]
    fn the_simulate_command_parses_back_to_the_same_experiment() {
        let s = Settings::default()
            .with_number("kbd", 62.5)
            .unwrap()
            .with_number("base_mass", 5.0)
            .unwrap();
        let s = Settings {
            gains: crate::control::Gains {
                damping: false,
                ..s.gains
            },
            ..s
        };
        let cmd = simulate_command(TrajectoryKind::Circle, 25.5021, &s);
        let argv: Vec<&str> = cmd.split(' ').skip(1).collect();
        let Some(Command::Simulate(a)) = parse(&argv).unwrap().command else {
            panic!("simulate: {cmd}")
        };
        let e = a.experiment.experiment().unwrap();
        assert_eq!(e.settings, s);
        assert_eq!(e.trajectory, TrajectoryKind::Circle);
        assert!((e.duration - 25.502).abs() < 1e-9, "{cmd}");
    }

    #[test]
    fn bad_values_name_the_flag() {
        for (args, flag) in [
            (&["simulate", "--kbd", "-1"][..], "--kbd"),
            (&["simulate", "--kp", "1"][..], "--kp"),
            (&["simulate", "--filter-order", "2.5"][..], "--filter-order"),
            (&["simulate", "--tde", "magic"][..], "--tde"),
            (&["serve", "--quantize", "maybe"][..], "--quantize"),
        ] {
            let e = parse(args).unwrap_err().to_string();
            assert!(e.contains(flag), "{args:?}: {e}");
        }
    }

    #[test]
    fn rerun_servers_stay_on_loopback_when_the_api_is_exposed() {
        let serve = |args: &[&str]| match parse(args).unwrap().command {
            Some(Command::Serve(a)) => a,
            _ => panic!("serve"),
        };
        let a = serve(&["serve", "--bind", "0.0.0.0", "--token", "t"]);
        assert!(a.rerun_options().unwrap().bind.is_loopback());
        let a = serve(&["serve", "--bind", "0.0.0.0", "--rerun-bind", "0.0.0.0"]);
        assert!(a.rerun_options().unwrap().bind.is_unspecified());
        let a = serve(&[
            "serve",
            "--allow-host",
            "a.example",
            "--allow-host",
            "b.example",
        ]);
        assert_eq!(a.allow_hosts, ["a.example", "b.example"]);
    }

    #[test]
    fn serve_default_is_loopback_web() {
        let a = ServeArgs::default();
        assert!(a.bind.is_loopback());
        assert_eq!(a.port, 8080);
        assert!(a.settings.patch.is_empty());
        assert!(matches!(
            a.rerun_options().unwrap().mode,
            RerunMode::Web { .. }
        ));
    }
}
