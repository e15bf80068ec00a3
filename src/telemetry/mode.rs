//! Where Rerun telemetry goes: the `--rerun` modes, their options, and what the server shows
//! about them (`GET /api/rerun`). Plain data; the sink acts on it.

use std::net::IpAddr;
use std::path::PathBuf;

/// Default sample rate of the live Rerun stream [Hz]. The served web viewer, rendering in
/// software, falls behind 500 Hz data; see the README's Rerun section for the measurements.
pub const DEFAULT_LIVE_RATE_HZ: u32 = 100;

/// Default history budget of the served gRPC server [kB = 1024 bytes]: what a viewer opened late
/// replays before it shows live data: ≈ 12 s of the default live stream with motions running
/// (≈ 40 KiB/s, LZ4 on the wire; more seconds when idle); see docs/performance.md for the
/// late-viewer measurements.
pub const DEFAULT_MEMORY_KB: u64 = 512;

/// Where telemetry goes.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum RerunMode {
    /// Nowhere.
    #[default]
    Off,
    /// Serve gRPC + the web viewer from this process.
    Web {
        /// gRPC port.
        grpc_port: u16,
        /// Web viewer port.
        web_port: u16,
    },
    /// Stream to a running viewer at this URL.
    Connect(String),
    /// Start the native viewer (`rerun` on PATH) and stream to it.
    Spawn,
    /// Record to a file (always at the full sample rate).
    Save(PathBuf),
}

/// Rerun configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct RerunOptions {
    /// Mode.
    pub mode: RerunMode,
    /// Address the gRPC and web-viewer servers bind to.
    pub bind: IpAddr,
    /// gRPC server memory limit [bytes].
    pub memory_limit: u64,
    /// Sample rate of a live stream (web, connect, spawn) [Hz]; `save` ignores it.
    pub live_rate_hz: u32,
}

impl Default for RerunOptions {
    fn default() -> Self {
        Self {
            mode: RerunMode::Off,
            bind: IpAddr::from([127, 0, 0, 1]),
            memory_limit: DEFAULT_MEMORY_KB << 10,
            live_rate_hz: DEFAULT_LIVE_RATE_HZ,
        }
    }
}

impl RerunOptions {
    /// Keep one sample in this many on the stream (1 = all).
    pub fn decimation(&self) -> u64 {
        match self.mode {
            RerunMode::Save(_) | RerunMode::Off => 1,
            _ => {
                let per_s = crate::closed_loop::TICKS_PER_SECOND;
                (per_s / u64::from(self.live_rate_hz.max(1))).clamp(1, per_s)
            }
        }
    }
}

/// How the server streams to Rerun (`GET /api/rerun`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct RerunInfo {
    /// The `--rerun` mode.
    pub mode: String,
    /// URL of the served web viewer, in `web` mode.
    pub viewer_url: Option<String>,
    /// Where the data goes (gRPC URL or file).
    pub target: Option<String>,
    /// Samples per second on the stream [Hz].
    pub rate_hz: f64,
}
