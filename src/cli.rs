//! Command-line interface (clap): `serve` (the default), `simulate` and `sweep`. Parsing and
//! range checks only; the work lives in `experiment`, `sweep` and `server`.

use std::net::IpAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::control::{DampingSign, Gains, H12Arg, Tde, TrajectoryKind};
use crate::experiment::Experiment;
use crate::limits::{self, Limit};
use crate::server::protocol::ConfigDto;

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
    Serve(ServeArgs),
    /// Run one experiment headless, faster than real time; the last stdout line is the metrics JSON.
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Sweep one parameter over a range in parallel; one metrics JSON line per value, then a summary.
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
    /// Bearer token required on mutating requests (generated if binding non-loopback without one).
    #[arg(long)]
    pub token: Option<String>,
    /// Rerun telemetry: web | connect[=URL] | spawn | save=PATH.rrd | off.
    #[arg(long, default_value = "web")]
    pub rerun: String,
    /// Port of the Rerun gRPC server in `web` mode.
    #[arg(long, default_value_t = 9876)]
    pub rerun_grpc_port: u16,
    /// Port of the Rerun web viewer in `web` mode.
    #[arg(long, default_value_t = 9090)]
    pub rerun_web_port: u16,
    /// Memory limit of the Rerun gRPC server buffer [MB]; older data is dropped beyond it.
    #[arg(long, default_value_t = 256)]
    pub rerun_memory_mb: u64,
}

impl Default for ServeArgs {
    fn default() -> Self {
        Self {
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8080,
            token: None,
            rerun: "web".into(),
            rerun_grpc_port: 9876,
            rerun_web_port: 9090,
            rerun_memory_mb: 256,
        }
    }
}

/// on | off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    /// Enabled.
    On,
    /// Disabled.
    Off,
}

fn checked(l: Limit) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("not a number; allowed: {}", l.allowed()))?;
        l.check(v)
    }
}

fn checked_pair(l: Limit) -> impl Fn(&str) -> Result<[f64; 2], String> + Clone {
    move |s: &str| {
        let parts: Vec<&str> = s.split(',').collect();
        if parts.len() != 2 {
            return Err(format!(
                "expected two comma-separated values A,B with {}",
                l.allowed()
            ));
        }
        let f = checked(l);
        Ok([f(parts[0])?, f(parts[1])?])
    }
}

fn checked_order(s: &str) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| {
        format!(
            "not an integer; allowed: {}",
            limits::FILTER_ORDER.allowed()
        )
    })?;
    limits::FILTER_ORDER.check(v as f64).map(|_| v)
}

/// Experiment flags shared by `simulate` and `sweep`; defaults are the spec's.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Reference motion.
    #[arg(long, value_enum, default_value = "cubic")]
    pub trajectory: TrajectoryKind,
    /// Run length [s], 0.002 ≤ duration ≤ 3600.
    #[arg(long, default_value = "30", value_parser = checked(limits::DURATION))]
    pub duration: f64,
    /// Kp1,Kp2 [N m/rad], each 0 ≤ kp ≤ 500.
    #[arg(long, default_value = "30,30", value_parser = checked_pair(limits::KP))]
    pub kp: [f64; 2],
    /// Kd1,Kd2 [N m s/rad], each 0 ≤ kd ≤ 20.
    #[arg(long, default_value = "0.8,0.6", value_parser = checked_pair(limits::KD))]
    pub kd: [f64; 2],
    /// Base damping rate Kbd [1/s], 0 ≤ kbd ≤ 1000 (0 = PD + acceleration feedback only).
    #[arg(long, default_value = "40", value_parser = checked(limits::KBD))]
    pub kbd: f64,
    /// Encoder quantisation.
    #[arg(long, value_enum, default_value = "on")]
    pub quantize: OnOff,
    /// Time-delay estimate: filtered (default) or raw (paper literal, diverges).
    #[arg(long, value_enum, default_value = "filtered")]
    pub tde: Tde,
    /// Damping sign: flipped (default, damps) or paper (σ = −1, anti-damping).
    #[arg(long, value_enum, default_value = "flipped")]
    pub damping_sign: DampingSign,
    /// Argument of H12: qd (default) or q.
    #[arg(long, value_enum, default_value = "qd")]
    pub h12_arg: H12Arg,
    /// Butterworth cutoff [Hz], 0.5 ≤ f ≤ 100.
    #[arg(long, default_value = "4", value_parser = checked(limits::FILTER_HZ))]
    pub filter_hz: f64,
    /// Butterworth order, 1 ≤ n ≤ 8.
    #[arg(long, default_value = "3", value_parser = checked_order)]
    pub filter_order: usize,
    /// M̂11,M̂22 [kg m²], each 1e-4 ≤ m ≤ 1.
    #[arg(long, default_value = "0.028,0.005", value_parser = checked_pair(limits::MHAT))]
    pub mhat: [f64; 2],
    /// Base stiffness k_b [N/m], 1 ≤ k ≤ 10000.
    #[arg(long, default_value = "38.67", value_parser = checked(limits::BASE_STIFFNESS))]
    pub base_stiffness: f64,
    /// Base carriage mass m_b [kg], 0.1 ≤ m ≤ 100.
    #[arg(long, default_value = "4.0", value_parser = checked(limits::BASE_MASS))]
    pub base_mass: f64,
    /// Base damping c_b [N s/m], 0 ≤ c ≤ 1000.
    #[arg(long, default_value = "1.35", value_parser = checked(limits::BASE_DAMPING))]
    pub base_damping: f64,
    /// Multiplier of the joint friction the controller does not know, 0 ≤ s ≤ 10.
    #[arg(long, default_value = "1", value_parser = checked(limits::FRICTION_SCALE))]
    pub friction_scale: f64,
    /// Symmetric joint torque limit [N m], 0.01 ≤ τ ≤ 50 (default: none).
    #[arg(long, value_parser = checked(limits::TORQUE_LIMIT))]
    pub torque_limit: Option<f64>,
}

impl ExperimentArgs {
    /// The experiment these flags describe.
    pub fn experiment(&self) -> Experiment {
        // The same flat settings the HTTP API uses, so both build the loop the same way.
        let config = ConfigDto {
            tde: self.tde,
            damping_sign: self.damping_sign,
            h12_arg: self.h12_arg,
            filter_hz: self.filter_hz,
            filter_order: self.filter_order,
            mhat: self.mhat,
            torque_limit: self.torque_limit,
            quantize: self.quantize == OnOff::On,
            base_stiffness: self.base_stiffness,
            base_mass: self.base_mass,
            base_damping: self.base_damping,
            friction_scale: self.friction_scale,
        };
        Experiment {
            trajectory: self.trajectory,
            duration: self.duration,
            gains: Gains {
                kp: self.kp,
                kd: self.kd,
                kbd: self.kbd,
                damping: true,
            },
            config: config.loop_config(),
        }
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
}

/// Which parameter a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepParam {
    /// Kbd [1/s].
    Kbd,
    /// Kp1 [N m/rad].
    Kp1,
    /// Kp2 [N m/rad].
    Kp2,
    /// Kd1 [N m s/rad].
    Kd1,
    /// Kd2 [N m s/rad].
    Kd2,
    /// Filter cutoff [Hz].
    FilterHz,
}

impl SweepParam {
    /// The range the parameter may take.
    pub fn limit(self) -> Limit {
        match self {
            Self::Kbd => limits::KBD,
            Self::Kp1 | Self::Kp2 => limits::KP,
            Self::Kd1 | Self::Kd2 => limits::KD,
            Self::FilterHz => limits::FILTER_HZ,
        }
    }

    /// `base` with the parameter set to `v`.
    pub fn apply(self, base: &Experiment, v: f64) -> Experiment {
        let mut e = *base;
        match self {
            Self::Kbd => e.gains.kbd = v,
            Self::Kp1 => e.gains.kp[0] = v,
            Self::Kp2 => e.gains.kp[1] = v,
            Self::Kd1 => e.gains.kd[0] = v,
            Self::Kd2 => e.gains.kd[1] = v,
            Self::FilterHz => e.config.controller.filter_hz = v,
        }
        e
    }
}

/// `sweep` flags.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Parameter to vary.
    #[arg(long, value_enum)]
    pub param: SweepParam,
    /// First value (inside the parameter's range).
    #[arg(long)]
    pub from: f64,
    /// Last value (inside the parameter's range).
    #[arg(long)]
    pub to: f64,
    /// Number of values, 1 ≤ steps ≤ 10000.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub steps: u32,
    /// The other experiment settings.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
}

impl SweepArgs {
    /// Checks `--from`/`--to` against the swept parameter's range: `Err((flag, message))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let l = self.param.limit();
        l.check(self.from).map_err(|m| ("--from", m))?;
        l.check(self.to).map_err(|m| ("--to", m))?;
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
