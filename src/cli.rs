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
    /// History budget of the Rerun gRPC server [MB], oldest dropped beyond it: what a viewer
    /// opened late replays before it shows live data (the default ≈ 25 s of the stream).
    #[arg(long, default_value_t = crate::telemetry::DEFAULT_MEMORY_MB)]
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

fn posture(s: &str) -> Result<[f64; 2], String> {
    const ALLOWED: &str = "two angles q1,q2 in rad, each within ±π";
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("not two numbers; allowed: {ALLOWED}"))?;
    match v[..] {
        [a, b]
            if [a, b]
                .iter()
                .all(|x| x.is_finite() && x.abs() <= std::f64::consts::PI) =>
        {
            Ok([a, b])
        }
        _ => Err(format!("out of range; allowed: {ALLOWED}")),
    }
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
    /// Rest posture q1,q2 [rad] the motion starts from, each within ±π (default: the
    /// trajectory's start). `--start-q 1,1` runs the return cubic (1,1) → (0,0).
    #[arg(long, value_parser = posture, value_name = "Q1,Q2")]
    pub start_q: Option<[f64; 2]>,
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
            start_q: self.start_q,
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

/// `sweep` flags: one axis (`--param/--from/--to/--steps`, the shorthand of one `--vary`), a
/// grid (`--vary` repeated) or a Monte Carlo (`--monte-carlo N --spread … --seed S`); any of
/// them sharded with `--shard I/N`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Setting to vary: any numeric setting (kbd, filter_hz, base_stiffness, …) or one joint of
    /// a pair (kp1, kp2, kd1, kd2, mhat1, mhat2); kebab-case works too.
    #[arg(long, requires_all = ["from", "to", "steps"], conflicts_with_all = ["vary", "monte_carlo"])]
    pub param: Option<String>,
    /// First value (inside the setting's range).
    #[arg(long, requires = "param")]
    pub from: Option<f64>,
    /// Last value (inside the setting's range).
    #[arg(long, requires = "param")]
    pub to: Option<f64>,
    /// Number of values, 1 ≤ steps ≤ 10000.
    #[arg(long, requires = "param", value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub steps: Option<u32>,
    /// A grid axis NAME=FROM:TO:N (same names as --param); repeat for a grid, e.g.
    /// `--vary kbd=0:120:4 --vary kp1=20:40:3` (12 runs, the last axis fastest).
    #[arg(long, value_name = "NAME=FROM:TO:N", conflicts_with = "monte_carlo")]
    pub vary: Vec<String>,
    /// Monte Carlo: N runs with the settings of --spread drawn around the base.
    #[arg(long, value_name = "N", requires = "spread")]
    pub monte_carlo: Option<usize>,
    /// Relative uniform spreads NAME=F,… (0 ≤ F < 1; a pair such as mhat spreads both joints),
    /// e.g. base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5.
    #[arg(long, value_name = "NAME=F,…", requires = "monte_carlo")]
    pub spread: Option<String>,
    /// Seed of the Monte Carlo samples (same seed, byte-identical output).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run only slice I of N (0 ≤ I < N): runs whose index is I mod N; `merge` joins the slices.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl SweepArgs {
    /// Checks the shorthand `--param`, `--from` and `--to` against `base`: `Err((flag, message))`.
    fn validate_shorthand(
        &self,
        base: &Settings,
        param: &str,
    ) -> Result<(), (&'static str, String)> {
        crate::settings::numeric_target(param)
            .map_err(|e| ("--param", format!("{}; allowed: {}", e.message, e.allowed)))?;
        for (flag, v) in [("--from", self.from), ("--to", self.to)] {
            base.with_number(param, v.unwrap_or_default())
                .map_err(|e| (flag, format!("{}; allowed: {}", e.message, e.allowed)))?;
        }
        Ok(())
    }

    /// The study these flags describe over `base`: `Err((flag, message))` on bad input.
    pub fn plan(&self, base: Experiment) -> Result<crate::study::plan::Plan, (String, String)> {
        use crate::study::grid::{Axis, StudyError};
        use crate::study::monte_carlo::{MonteCarlo, parse_spread};
        use crate::study::plan::Plan;
        let err = |e: StudyError| (e.flag, e.message);
        if let Some(n) = self.monte_carlo {
            let spread = parse_spread(self.spread.as_deref().unwrap_or_default()).map_err(err)?;
            let mc = MonteCarlo {
                runs: n,
                seed: self.seed,
                spread,
            };
            return Plan::monte_carlo(base, mc).map_err(err);
        }
        let axes = match &self.param {
            Some(p) => {
                let param = p.replace('-', "_");
                self.validate_shorthand(&base.settings, &param)
                    .map_err(|(f, m)| (f.to_string(), m))?;
                let axis = Axis {
                    param,
                    from: self.from.unwrap_or_default(),
                    to: self.to.unwrap_or_default(),
                    steps: self.steps.unwrap_or(1),
                };
                // Every value in between too (an integer setting needs whole steps).
                axis.validate(&base.settings, "--steps").map_err(err)?;
                vec![axis]
            }
            None if self.vary.is_empty() => {
                return Err((
                    "--vary".into(),
                    "give --vary NAME=FROM:TO:N (repeatable), --param/--from/--to/--steps, or --monte-carlo N --spread …".into(),
                ));
            }
            None => self
                .vary
                .iter()
                .map(|s| Axis::parse(s))
                .collect::<Result<Vec<_>, _>>()
                .map_err(err)?,
        };
        Plan::grid(base, axes).map_err(err)
    }

    /// The `--shard` slice, if given.
    pub fn shard(&self) -> Result<Option<crate::study::shard::Shard>, (String, String)> {
        self.shard
            .as_deref()
            .map(crate::study::shard::Shard::parse)
            .transpose()
            .map_err(|e| (e.flag, e.message))
    }
}

/// `merge` arguments.
#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The shard outputs (`sweep --shard I/N` stdout), in any order.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// `tune` flags.
#[derive(Debug, Clone, Args)]
pub struct TuneArgs {
    /// A searched range NAME=FROM:TO[:N] (N points in the coarse grid, default 33 for one axis,
    /// 9 each for more); repeatable, e.g.
    /// `--vary kbd=0:200 --vary kp1=20:40:5`.
    #[arg(long, value_name = "NAME=FROM:TO[:N]", required = true)]
    pub vary: Vec<String>,
    /// What to minimise.
    #[arg(long, value_enum, default_value = "settling_time")]
    pub objective: crate::study::tune::Objective,
    /// Largest allowed max |τ| [N m].
    #[arg(long, value_name = "N·m")]
    pub max_tau: Option<f64>,
    /// Largest allowed max tip deviation from the circle [m] (circle runs).
    #[arg(long, value_name = "m")]
    pub max_tip_dev: Option<f64>,
    /// Keep Kbd at least this fraction below the stability limit, 0 ≤ F < 1 (0: to the edge).
    #[arg(long, default_value_t = 0.2)]
    pub margin: f64,
    /// Optimise the p95 over N Monte Carlo plants (spreads from --spread).
    #[arg(long, value_name = "N")]
    pub robust: Option<usize>,
    /// Spreads of the robust plants NAME=F,…
    #[arg(
        long,
        value_name = "NAME=F,…",
        default_value = "base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5"
    )]
    pub spread: String,
    /// Seed of the robust plants.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Refinement rounds after the coarse grid, 0 ≤ rounds ≤ 20.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(0..=20))]
    pub rounds: u32,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl TuneArgs {
    /// The tuner's spec over `base`, validated: `Err((flag, message))` on bad input.
    pub fn spec(
        &self,
        base: &Experiment,
    ) -> Result<crate::study::tune::TuneSpec, (String, String)> {
        use crate::study::grid::{Axis, StudyError};
        use crate::study::monte_carlo::{MonteCarlo, parse_spread};
        let err = |e: StudyError| (e.flag, e.message);
        let default_points = match self.vary.len() {
            1 => crate::study::tune::DEFAULT_GRID_1D,
            _ => crate::study::tune::DEFAULT_GRID,
        };
        let axes = self
            .vary
            .iter()
            .map(|s| {
                let full = if s.matches(':').count() == 1 {
                    format!("{s}:{default_points}")
                } else {
                    s.clone()
                };
                Axis::parse(&full)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(err)?;
        for (flag, v) in [
            ("--max-tau", self.max_tau),
            ("--max-tip-dev", self.max_tip_dev),
        ] {
            if v.is_some_and(|x| !(x.is_finite() && x > 0.0)) {
                return Err((flag.into(), "allowed: a finite number > 0".into()));
            }
        }
        let robust = match self.robust {
            Some(n) => Some(MonteCarlo {
                runs: n,
                seed: self.seed,
                spread: parse_spread(&self.spread).map_err(err)?,
            }),
            None => None,
        };
        let spec = crate::study::tune::TuneSpec {
            axes,
            objective: self.objective,
            max_tau: self.max_tau,
            max_tip_dev: self.max_tip_dev,
            margin: self.margin,
            robust,
            rounds: self.rounds as usize,
        };
        spec.validate(base).map_err(|e| {
            if e.flag == "--monte-carlo" {
                ("--robust".into(), e.message)
            } else {
                err(e)
            }
        })?;
        Ok(spec)
    }
}

/// `analyze` flags.
#[derive(Debug, Clone, Args)]
pub struct AnalyzeArgs {
    /// Hold posture `Q1,Q2` [rad] the loop is linearised about (default: the cubic's end).
    #[arg(long, value_parser = hold_posture, default_value = "1,1")]
    pub posture: [f64; 2],
    /// Root locus of Kbd: `FROM:TO:N` [1/s], N ≤ 400.
    #[arg(long, value_parser = locus)]
    pub locus: Option<crate::analysis::LocusGrid>,
    /// The settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
}

impl AnalyzeArgs {
    /// The analysis request these flags describe.
    pub fn request(&self) -> crate::analysis::Request {
        crate::analysis::Request {
            posture: self.posture,
            locus: self.locus.map(crate::analysis::Locus::Grid),
            along_paths: true,
        }
    }
}

fn hold_posture(s: &str) -> Result<[f64; 2], String> {
    crate::analysis::parse_posture(s)
}

fn locus(s: &str) -> Result<crate::analysis::LocusGrid, String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [from, to, n] = parts[..] else {
        return Err("expected FROM:TO:N, e.g. 0:200:41".into());
    };
    let num = |v: &str| -> Result<f64, String> {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("{v:?} is not a number"))?;
        limits::KBD.check(x)
    };
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("N = {n:?} is not a whole number"))?;
    if !(1..=crate::analysis::MAX_LOCUS_POINTS).contains(&n) {
        return Err(format!(
            "N = {n} is outside 1…{}",
            crate::analysis::MAX_LOCUS_POINTS
        ));
    }
    Ok(crate::analysis::LocusGrid {
        from: num(from)?,
        to: num(to)?,
        n,
    })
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
    fn the_rerun_history_budget_defaults_small_and_can_be_raised() {
        let serve = |args: &[&str]| match parse(args).unwrap().command {
            Some(Command::Serve(a)) => a.rerun_options().unwrap(),
            _ => panic!("serve"),
        };
        // Small enough that a viewer opened late replays it within seconds (README, Rerun).
        assert_eq!(serve(&["serve"]).memory_limit, 1 << 20);
        assert_eq!(
            serve(&["serve"]).memory_limit,
            RerunOptions::default().memory_limit
        );
        assert_eq!(
            serve(&["serve", "--rerun-memory-mb", "256"]).memory_limit,
            256 << 20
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
