//! Command-line interface (clap): `serve` (the default), `simulate`, `sweep`, `merge`, `tune`,
//! `analyze` and `compare`: the command tree, the flags and their range checks, and each
//! command's driver, which only wires flags to outputs (the work lives in `experiment`, `study`,
//! `analysis`, `telemetry` and `server`). Files: `settings_args` (one flag per setting, generated
//! from [`crate::settings::FIELDS`]), `experiment_args` (trajectory, duration, posture;
//! `simulate` and `analyze`), `study_args` (`sweep`, `merge`, `tune`), `compare_args`
//! (`compare`); the drivers `serve`, `simulate`, `analyze` and what they share (`shared`); this
//! file: the command tree and the `serve` flags.

mod analyze;
mod compare_args;
mod experiment_args;
mod serve;
mod settings_args;
mod shared;
mod simulate;
mod study_args;
pub mod study_run;

use std::net::IpAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::telemetry::{RerunMode, RerunOptions};

/// The smallest Rerun history budget `--rerun-memory-kb` takes [kB]: ≈ 1.5 s of the live stream.
const MIN_RERUN_MEMORY_KB: u64 = 64;

pub use analyze::analyze;
pub use compare_args::CompareArgs;
pub use experiment_args::{AnalyzeArgs, ExperimentArgs, SimulateArgs, TrajectoryArg};
pub use serve::serve;
pub use settings_args::SettingsArgs;
pub use shared::{experiment_or_exit, notebook_path, usage_error};
pub use simulate::simulate;
pub use study_args::{MergeArgs, SweepArgs, TuneArgs};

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
    /// Sweep one setting, a grid or a Monte Carlo in parallel; one JSON line per run, then a summary.
    #[command(allow_negative_numbers = true)]
    Sweep(SweepArgs),
    /// Linear stability analysis of the sampled loop at a hold posture: modes, the base mode,
    /// the Kbd stability limit here and along each trajectory; the last stdout line is JSON.
    #[command(allow_negative_numbers = true)]
    Analyze(AnalyzeArgs),
    /// Join `sweep --shard` outputs into exactly the unsharded output and summary.
    Merge(MergeArgs),
    /// Find the gains that minimise an objective under constraints and a stability margin; the
    /// last stdout line is the answer as JSON.
    #[command(allow_negative_numbers = true)]
    Tune(TuneArgs),
    /// Damping strategies side by side (settings patches: laws, shapers, gains) on the motion
    /// set, nominal and over Monte Carlo plants; a table, then the answer as JSON (last line).
    #[command(allow_negative_numbers = true)]
    Compare(CompareArgs),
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
    /// History budget of the Rerun gRPC server [kB = 1024 bytes], 64 ≤ kB ≤ 1073741824, oldest
    /// dropped beyond it: what a viewer opened late replays before it shows live data (the
    /// default ≈ 12 s of the stream with motions running).
    #[arg(long, value_name = "KB", default_value_t = crate::telemetry::DEFAULT_MEMORY_KB)]
    pub rerun_memory_kb: u64,
    /// The same budget in whole MB (1 ≤ MB ≤ 1048576), instead of `--rerun-memory-kb`.
    #[arg(long, value_name = "MB", conflicts_with = "rerun_memory_kb")]
    pub rerun_memory_mb: Option<u64>,
    /// Sample rate of the live Rerun stream [Hz], 1 ≤ rate ≤ 500 (500 = every sample). Only
    /// the live stream is decimated; `--rerun save=…` and `simulate --rrd` stay at 500 Hz.
    #[arg(long, default_value_t = crate::telemetry::DEFAULT_LIVE_RATE_HZ)]
    pub rerun_rate: u32,
    /// The run notebook (SQLite) every motion run is recorded in: a PATH, `default` (the
    /// user's data directory, e.g. ~/.local/share/active-damping/notebook.sqlite) or `none`.
    #[arg(long, default_value = "default", value_parser = crate::notebook::DbTarget::parse)]
    pub db: crate::notebook::DbTarget,
    /// Threads of the sweep-job pool (`POST /api/sweeps`), 1…256; they run below every normal
    /// thread's priority (SCHED_IDLE). Default: every core but one, at least one.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    pub sweep_threads: Option<u16>,
    /// Find the simulated Kbd edge of each dashboard motion after every settings change (on the
    /// sweep pool's threads, below the loop's priority), for the slider and the pre-motion
    /// warning: on or off.
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    pub edges: String,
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
        let memory_limit = match self.rerun_memory_mb {
            Some(mb) if (1..=1 << 20).contains(&mb) => mb << 20,
            Some(mb) => {
                return Err(format!(
                    "invalid value '{mb}' for '--rerun-memory-mb': allowed: 1 ≤ MB ≤ 1048576"
                ));
            }
            None if (MIN_RERUN_MEMORY_KB..=1 << 30).contains(&self.rerun_memory_kb) => {
                self.rerun_memory_kb << 10
            }
            None => {
                return Err(format!(
                    "invalid value '{}' for '--rerun-memory-kb': allowed: {MIN_RERUN_MEMORY_KB} ≤ kB ≤ 1073741824",
                    self.rerun_memory_kb
                ));
            }
        };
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
            memory_limit,
            live_rate_hz: self.rerun_rate,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::TrajectoryKind;
    use crate::experiment::{cli_value, simulate_command};
    use crate::settings::{FIELDS, Settings};

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("active-damping").chain(args.iter().copied()))
    }

    #[test]
    fn a_server_compare_job_runs_as_long_as_the_cli_compare() {
        let Some(Command::Compare(a)) = parse(&["compare"]).unwrap().command else {
            panic!("compare")
        };
        assert_eq!(
            a.experiment.experiment().unwrap().duration,
            crate::study::compare::DEFAULT_DURATION
        );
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
        let cmd = simulate_command(TrajectoryKind::Circle, 25.5021, Some([1.0, 0.25]), &s);
        let argv: Vec<&str> = cmd.split(' ').skip(1).collect();
        let Some(Command::Simulate(a)) = parse(&argv).unwrap().command else {
            panic!("simulate: {cmd}")
        };
        let e = a.experiment.experiment().unwrap();
        assert_eq!(e.settings, s);
        assert_eq!(e.trajectory, TrajectoryKind::Circle);
        assert_eq!(e.start_q, Some([1.0, 0.25]), "{cmd}");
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
    fn the_rerun_history_budget_defaults_small_and_can_be_raised() {
        let serve = |args: &[&str]| match parse(args).unwrap().command {
            Some(Command::Serve(a)) => a.rerun_options(),
            _ => panic!("serve"),
        };
        let limit = |args: &[&str]| serve(args).unwrap().memory_limit;
        // Small enough that a viewer opened late replays it within seconds (docs/performance.md).
        assert_eq!(limit(&["serve"]), 512 << 10);
        assert_eq!(limit(&["serve"]), RerunOptions::default().memory_limit);
        assert_eq!(limit(&["serve", "--rerun-memory-kb", "64"]), 64 << 10);
        assert_eq!(limit(&["serve", "--rerun-memory-kb", "1536"]), 1536 << 10);
        assert_eq!(limit(&["serve", "--rerun-memory-mb", "256"]), 256 << 20);
        for (args, named) in [
            (
                ["serve", "--rerun-memory-kb", "63"],
                "'63' for '--rerun-memory-kb': allowed: 64 ≤ kB",
            ),
            (
                ["serve", "--rerun-memory-kb", "0"],
                "'0' for '--rerun-memory-kb'",
            ),
            (
                ["serve", "--rerun-memory-mb", "0"],
                "'0' for '--rerun-memory-mb': allowed: 1 ≤ MB",
            ),
        ] {
            let e = serve(&args).unwrap_err();
            assert!(e.contains(named), "{e}");
        }
        // One budget, not two.
        assert!(
            parse(&[
                "serve",
                "--rerun-memory-kb",
                "512",
                "--rerun-memory-mb",
                "1"
            ])
            .is_err()
        );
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
