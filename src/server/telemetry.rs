//! Rerun telemetry: the `--rerun` modes, a sink thread that logs batches with `send_columns`
//! (never per-sample `log`, never on the loop thread), and `.rrd` files of headless runs.
//!
//! Entity paths (stable; see README): `base/y_b`, `base/y_b_twin`, `base/y_b_dot`,
//! `joints/q1`, `joints/q2`, `joints/q1_desired`, `joints/q2_desired`, `torque/tau1`,
//! `torque/tau2`, `tip/deviation`, `h12/sigma`, `loop/jitter_us`, `gains/kp1` … `gains/kbd`,
//! `events`, and `scene/*` geometry. Timeline `sim_time` (a duration): sample seq × 2 ms, so it
//! never runs backwards across resets.

use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::cli::ServeArgs;
use crate::server::api::RerunInfo;
use crate::server::hub::Batch;

/// Batches the sink thread may queue before the hub drops new ones.
pub const SINK_QUEUE: usize = 64;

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
    /// Record to a file.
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
}

impl Default for RerunOptions {
    fn default() -> Self {
        Self {
            mode: RerunMode::Off,
            bind: IpAddr::from([127, 0, 0, 1]),
            memory_limit: 256 << 20,
        }
    }
}

impl RerunOptions {
    /// Parses `--rerun MODE` and its companion flags.
    pub fn parse(args: &ServeArgs) -> Result<Self, String> {
        let m = args.rerun.trim();
        let mode = match m {
            "off" => RerunMode::Off,
            "web" => RerunMode::Web {
                grpc_port: args.rerun_grpc_port,
                web_port: args.rerun_web_port,
            },
            "spawn" => RerunMode::Spawn,
            "connect" => RerunMode::Connect(format!(
                "rerun+http://127.0.0.1:{}/proxy",
                args.rerun_grpc_port
            )),
            _ if m.starts_with("connect=") => RerunMode::Connect(m["connect=".len()..].to_string()),
            _ if m.starts_with("save=") && m.len() > 5 => RerunMode::Save(PathBuf::from(&m[5..])),
            _ => {
                return Err(format!(
                    "invalid value '{m}' for '--rerun': allowed: web | connect[=URL] | spawn | save=PATH.rrd | off"
                ));
            }
        };
        if args.rerun_memory_mb == 0 || args.rerun_memory_mb > 1 << 20 {
            return Err("invalid value for '--rerun-memory-mb': allowed: 1 ≤ MB ≤ 1048576".into());
        }
        Ok(Self {
            mode,
            bind: args.bind,
            memory_limit: args.rerun_memory_mb << 20,
        })
    }
}

/// A running sink thread.
pub struct Sink {
    /// Batches in (bounded; the hub uses `try_send`).
    pub batches: SyncSender<Batch>,
    /// What `GET /api/rerun` shows.
    pub info: RerunInfo,
    thread: JoinHandle<()>,
}

impl Sink {
    /// Stops the thread after it has logged what it has, and flushes/closes the stream.
    pub fn finish(self) {
        drop(self.batches);
        let _ = self.thread.join();
    }
}

/// Starts the sink for `opts`; `None` when Rerun is off.
pub fn start(opts: &RerunOptions) -> anyhow::Result<Option<Sink>> {
    if opts.mode == RerunMode::Off {
        return Ok(None);
    }
    imp::start(opts)
}

#[cfg(not(feature = "rerun"))]
mod imp {
    use super::*;

    pub fn start(_opts: &RerunOptions) -> anyhow::Result<Option<Sink>> {
        anyhow::bail!("this binary was built without the `rerun` feature; use --rerun off")
    }
}

#[cfg(feature = "rerun")]
pub use imp::RrdWriter;

#[cfg(not(feature = "rerun"))]
/// Writes a headless run to an .rrd file (needs the `rerun` feature).
pub struct RrdWriter;

#[cfg(not(feature = "rerun"))]
impl RrdWriter {
    /// Fails: built without Rerun.
    pub fn create(
        _path: &std::path::Path,
        _e: &crate::experiment::Experiment,
    ) -> anyhow::Result<Self> {
        anyhow::bail!("this binary was built without the `rerun` feature")
    }
    /// Unreachable.
    pub fn push(&mut self, _s: &crate::closed_loop::Sample) {}
    /// Unreachable.
    pub fn finish(self) -> anyhow::Result<()> {
        Ok(())
    }
}

#[cfg(feature = "rerun")]
mod imp {
    use std::collections::VecDeque;
    use std::time::{Duration, Instant};

    use rerun::blueprint::{
        Blueprint, BlueprintActivation, Horizontal, Spatial2DView, TextLogView, TimePanel,
        TimeSeriesView, Vertical,
    };
    use rerun::{RecordingStream, Scalars, SeriesLines, TextLog, TimeColumn};

    use super::*;
    use crate::closed_loop::{DT, Sample};
    use crate::control::{CIRCLE_CENTRE, CIRCLE_RADIUS, Gains, TrajectoryKind};
    use crate::experiment::Experiment;
    use crate::server::protocol::WireSample;
    use crate::server::rt::Event;

    const TIMELINE: &str = "sim_time";
    const LIVE: [u8; 3] = [220, 80, 30];
    const TWIN: [u8; 3] = [150, 150, 150];
    const J1: [u8; 3] = [31, 119, 180];
    const J2: [u8; 3] = [44, 160, 44];

    /// Series styles, logged once as static.
    fn styles(rec: &RecordingStream) -> rerun::RecordingStreamResult<()> {
        let series: [(&str, &str, [u8; 3], f32); 17] = [
            ("base/y_b", "y_b live [m]", LIVE, 2.0),
            ("base/y_b_twin", "y_b baseline, damping off [m]", TWIN, 1.5),
            ("base/y_b_dot", "ẏ_b [m/s]", LIVE, 1.5),
            ("joints/q1", "q1 [rad]", J1, 2.0),
            ("joints/q2", "q2 [rad]", J2, 2.0),
            (
                "joints/q1_desired",
                "q1 desired [rad]",
                [120, 170, 220],
                1.0,
            ),
            (
                "joints/q2_desired",
                "q2 desired [rad]",
                [140, 210, 140],
                1.0,
            ),
            ("torque/tau1", "τ1 [N m]", J1, 1.5),
            ("torque/tau2", "τ2 [N m]", J2, 1.5),
            (
                "tip/deviation",
                "| |tip − c| − R | [m]",
                [148, 103, 189],
                1.5,
            ),
            ("h12/sigma", "‖H12‖ [1/(kg m)]", [140, 86, 75], 1.5),
            (
                "loop/jitter_us",
                "tick start lateness [µs]",
                [127, 127, 127],
                1.0,
            ),
            ("gains/kp1", "Kp1 [N m/rad]", J1, 1.5),
            ("gains/kp2", "Kp2 [N m/rad]", J2, 1.5),
            ("gains/kd1", "Kd1 [N m s/rad]", J1, 1.5),
            ("gains/kd2", "Kd2 [N m s/rad]", J2, 1.5),
            ("gains/kbd", "Kbd [1/s]", LIVE, 2.0),
        ];
        for (path, name, color, width) in series {
            let mut style = SeriesLines::new()
                .with_names([name])
                .with_colors([color])
                .with_widths([width]);
            if path.starts_with("gains/") {
                // A gain holds until it is changed: draw it as steps.
                style =
                    style.with_interpolation_mode(rerun::components::InterpolationMode::StepAfter);
            }
            rec.log_static(path, &style)?;
        }
        // The spring's wall and the reference circle do not move.
        rec.log_static(
            "scene/wall",
            &rerun::LineStrips2D::new([[[-0.12_f32, 0.30], [0.12, 0.30]]])
                .with_colors([[90u8, 90, 90]])
                .with_radii([0.006_f32]),
        )?;
        let circle: Vec<[f32; 2]> = (0..=128)
            .map(|i| {
                let a = i as f64 / 128.0 * std::f64::consts::TAU;
                [
                    (CIRCLE_CENTRE[0] + CIRCLE_RADIUS * a.cos()) as f32,
                    -(CIRCLE_CENTRE[1] + CIRCLE_RADIUS * a.sin()) as f32,
                ]
            })
            .collect();
        rec.log_static(
            "scene/reference_circle",
            &rerun::LineStrips2D::new([circle])
                .with_colors([[200u8, 200, 230]])
                .with_radii([0.002_f32]),
        )?;
        Ok(())
    }

    fn blueprint(twin: bool) -> Blueprint {
        let mut base = TimeSeriesView::new("Base displacement y_b: live vs baseline (damping off)")
            .with_origin("/base");
        base = if twin {
            base.with_contents(["+ /base/y_b", "+ /base/y_b_twin"])
        } else {
            base.with_contents(["+ /base/y_b"])
        };
        Blueprint::new(
            Vertical::new([
                Horizontal::new([
                    base.into(),
                    Spatial2DView::new("Arm on its moving base (top view, m, y up)")
                        .with_origin("/scene")
                        .into(),
                ])
                .with_column_shares([3.0_f32, 2.0])
                .into(),
                Horizontal::new([
                    TimeSeriesView::new("Joint angles vs desired")
                        .with_origin("/joints")
                        .into(),
                    TimeSeriesView::new("Joint torques")
                        .with_origin("/torque")
                        .into(),
                    TimeSeriesView::new("Gains").with_origin("/gains").into(),
                ])
                .into(),
                Horizontal::new([
                    TimeSeriesView::new("Base velocity")
                        .with_contents(["+ /base/y_b_dot"])
                        .into(),
                    TimeSeriesView::new("Singularity margin ‖H12‖ & tip deviation")
                        .with_contents(["+ /h12/**", "+ /tip/**"])
                        .into(),
                    TimeSeriesView::new("Loop jitter")
                        .with_origin("/loop")
                        .into(),
                    TextLogView::new("Events").with_origin("/events").into(),
                ])
                .into(),
            ])
            .with_row_shares([3.0_f32, 2.0, 1.5]),
        )
        .with_auto_views(false)
        .with_time_panel(TimePanel::new().with_timeline(TIMELINE))
    }

    /// Logs batches; owns the per-stream state (tip trail, current motion, last gains).
    struct Logger {
        rec: RecordingStream,
        twin: bool,
        circle: bool,
        trail: VecDeque<[f32; 2]>,
        desired: Vec<[f32; 2]>,
        last_scene: Option<u64>,
        cols: Vec<Vec<f64>>,
        times: Vec<f64>,
        logged: u64,
        log_time: Duration,
        batches: u64,
        gains: Gains,
    }

    /// Samples per `send_columns` chunk (200 ms): fewer, larger chunks keep a viewer fed.
    const COLUMN_SAMPLES: usize = 100;

    const SERIES: [&str; 12] = [
        "base/y_b",
        "base/y_b_twin",
        "base/y_b_dot",
        "joints/q1",
        "joints/q2",
        "joints/q1_desired",
        "joints/q2_desired",
        "torque/tau1",
        "torque/tau2",
        "tip/deviation",
        "h12/sigma",
        "loop/jitter_us",
    ];

    impl Logger {
        fn new(rec: RecordingStream, twin: bool) -> Self {
            if let Err(e) = styles(&rec)
                .and_then(|_| blueprint(twin).send(&rec, BlueprintActivation::default()))
            {
                tracing::warn!("Rerun: could not log styles/blueprint: {e}");
            }
            Self {
                rec,
                twin,
                circle: false,
                trail: VecDeque::with_capacity(128),
                desired: Vec::new(),
                last_scene: None,
                cols: vec![Vec::new(); SERIES.len()],
                times: Vec::new(),
                logged: 0,
                log_time: Duration::ZERO,
                batches: 0,
                gains: Gains::default(),
            }
        }

        fn gains(&self, t: f64, g: &Gains) -> rerun::RecordingStreamResult<()> {
            let kbd = if g.damping { g.kbd } else { 0.0 };
            for (path, v) in [
                ("gains/kp1", g.kp[0]),
                ("gains/kp2", g.kp[1]),
                ("gains/kd1", g.kd[0]),
                ("gains/kd2", g.kd[1]),
                ("gains/kbd", kbd),
            ] {
                self.rec.send_columns(
                    path,
                    [TimeColumn::new_duration_secs(TIMELINE, [t])],
                    Scalars::new([v]).columns_of_unit_batches()?,
                )?;
            }
            Ok(())
        }

        fn text(&self, t: f64, text: String, level: &str) -> rerun::RecordingStreamResult<()> {
            self.rec.send_columns(
                "events",
                [TimeColumn::new_duration_secs(TIMELINE, [t])],
                TextLog::update_fields()
                    .with_many_text([text])
                    .with_many_level([level.to_string()])
                    .columns_of_unit_batches()?,
            )
        }

        fn log(&mut self, batch: &Batch, seq_now: u64) {
            let start = Instant::now();
            if let Err(e) = self.log_inner(batch, seq_now) {
                tracing::warn!("Rerun logging failed: {e}");
            }
            self.log_time += start.elapsed();
            self.batches += 1;
        }

        fn log_inner(&mut self, batch: &Batch, seq_now: u64) -> rerun::RecordingStreamResult<()> {
            let now_t = seq_now as f64 * DT;
            // Samples before a motion start or reset belong to the old motion (tip deviation
            // is only logged during a circle): send them first.
            if batch
                .events
                .iter()
                .any(|e| matches!(e, Event::MotionStart { .. } | Event::Reset { .. }))
            {
                self.flush_columns()?;
            }
            for e in &batch.events {
                match *e {
                    Event::Gains { gains, seq, .. } => {
                        self.gains = gains;
                        self.gains(seq as f64 * DT, &gains)?
                    }
                    Event::MotionStart {
                        motion,
                        seq,
                        duration,
                        ..
                    } => {
                        self.circle = motion == TrajectoryKind::Circle;
                        self.desired.clear();
                        self.text(
                            seq as f64 * DT,
                            format!("motion start: {motion:?}, moving for {duration:.1} s"),
                            "INFO",
                        )?;
                    }
                    Event::MotionEnd { motion, .. } => {
                        self.text(now_t, format!("motion end: {motion:?}"), "INFO")?
                    }
                    Event::Config {
                        config, reset, seq, ..
                    } => self.text(
                        seq as f64 * DT,
                        format!(
                            "config: {}{}",
                            serde_json::to_string(&config).unwrap_or_default(),
                            if reset { " (run reset)" } else { "" }
                        ),
                        "INFO",
                    )?,
                    Event::Reset { seq } => {
                        self.circle = false;
                        self.desired.clear();
                        self.trail.clear();
                        self.text(seq as f64 * DT, "reset".into(), "INFO")?
                    }
                    Event::Kick { impulse_ns, .. } => {
                        self.text(now_t, format!("kick: {impulse_ns} N s"), "INFO")?
                    }
                    Event::Paused { paused, .. } => self.text(
                        now_t,
                        if paused {
                            "paused".into()
                        } else {
                            "resumed".into()
                        },
                        "INFO",
                    )?,
                    Event::Fault(f) => self.text(
                        now_t,
                        format!("FAULT at run t = {:.3} s: {}", f.t, f.reason),
                        "ERROR",
                    )?,
                    Event::Metrics(_) | Event::Health(_) => {}
                }
            }
            let Some(last) = batch.samples.last() else {
                return Ok(());
            };
            for s in &batch.samples {
                self.times.push(s.seq as f64 * DT);
                let dx = s.tip[0] - CIRCLE_CENTRE[0];
                let dy = s.tip[1] - CIRCLE_CENTRE[1];
                let dev = ((dx * dx + dy * dy).sqrt() - CIRCLE_RADIUS).abs();
                let row = [
                    s.y_b,
                    s.y_b_twin,
                    s.y_b_dot,
                    s.q[0],
                    s.q[1],
                    s.q_d[0],
                    s.q_d[1],
                    s.tau[0],
                    s.tau[1],
                    dev,
                    s.sigma_h12,
                    s.jitter_us as f64,
                ];
                for (c, v) in self.cols.iter_mut().zip(row) {
                    c.push(v);
                }
            }
            if self.times.len() >= COLUMN_SAMPLES {
                self.flush_columns()?;
            }
            // Gains change rarely: repeat them once a second so the step series reach "now".
            if self.batches.is_multiple_of(50) {
                let g = self.gains;
                self.gains(last.seq as f64 * DT, &g)?;
            }
            self.scene(batch)?;
            Ok(())
        }

        /// Sends the accumulated samples: one `send_columns` per entity.
        fn flush_columns(&mut self) -> rerun::RecordingStreamResult<()> {
            if self.times.is_empty() {
                return Ok(());
            }
            for (i, path) in SERIES.iter().enumerate() {
                let skip =
                    (i == 1 && !self.twin) || (i == 9 && !self.circle) || (i == 11 && !self.twin);
                if skip {
                    continue;
                }
                self.rec.send_columns(
                    *path,
                    [TimeColumn::new_duration_secs(
                        TIMELINE,
                        self.times.iter().copied(),
                    )],
                    Scalars::new(self.cols[i].iter().copied()).columns_of_unit_batches()?,
                )?;
            }
            self.logged += self.times.len() as u64;
            self.times.clear();
            for c in &mut self.cols {
                c.clear();
            }
            Ok(())
        }

        /// Geometry at 25 Hz (every 20th sample).
        fn scene(&mut self, batch: &Batch) -> rerun::RecordingStreamResult<()> {
            for s in &batch.samples {
                if s.seq % 20 != 0 {
                    continue;
                }
                let (y, q1) = (s.y_b, s.q[0]);
                let l = 0.285;
                let elbow = [l * q1.cos(), y + l * q1.sin()];
                let tip = [s.tip[0], s.tip[1]];
                // Rerun's 2D views put +y down; the scene is drawn with y up (negated), like the dashboard.
                let f = |p: [f64; 2]| [p[0] as f32, -p[1] as f32];
                let qd12 = s.q_d[0] + s.q_d[1];
                let desired_tip = [
                    l * s.q_d[0].cos() + l * qd12.cos(),
                    l * s.q_d[0].sin() + l * qd12.sin(),
                ];
                if self.trail.len() == self.trail.capacity() {
                    self.trail.pop_front();
                }
                self.trail.push_back(f(tip));
                if self.desired.len() < 2000 && self.desired.last() != Some(&f(desired_tip)) {
                    self.desired.push(f(desired_tip));
                }
                self.rec.set_duration_secs(TIMELINE, s.seq as f64 * DT);
                self.rec.log(
                    "scene/base",
                    &rerun::Boxes2D::from_centers_and_half_sizes(
                        [[0.0_f32, -y as f32]],
                        [[0.06_f32, 0.035]],
                    )
                    .with_colors([[70u8, 70, 70]])
                    .with_labels([format!("base y_b = {:+.2} mm", y * 1e3)]),
                )?;
                let spring: Vec<[f32; 2]> = (0..=12)
                    .map(|i| {
                        let frac = i as f64 / 12.0;
                        let yy = -0.30 + frac * (y - 0.035 + 0.30);
                        let xx = if i == 0 || i == 12 {
                            0.0
                        } else if i % 2 == 0 {
                            0.03
                        } else {
                            -0.03
                        };
                        [xx as f32, -yy as f32]
                    })
                    .collect();
                self.rec.log(
                    "scene/spring",
                    &rerun::LineStrips2D::new([spring])
                        .with_colors([[120u8, 120, 120]])
                        .with_radii([0.003_f32]),
                )?;
                self.rec.log(
                    "scene/arm",
                    &rerun::LineStrips2D::new([[f([0.0, y]), f(elbow), f(tip)]])
                        .with_colors([LIVE])
                        .with_radii([0.01_f32]),
                )?;
                self.rec.log(
                    "scene/joints",
                    &rerun::Points2D::new([f([0.0, y]), f(elbow), f(tip)])
                        .with_radii([0.014_f32])
                        .with_colors([[40u8, 40, 40]]),
                )?;
                self.rec.log(
                    "scene/tip_trail",
                    &rerun::LineStrips2D::new([self.trail.iter().copied().collect::<Vec<_>>()])
                        .with_colors([[220u8, 140, 100]])
                        .with_radii([0.003_f32]),
                )?;
                if self.desired.len() >= 2 {
                    self.rec.log(
                        "scene/desired_path",
                        &rerun::LineStrips2D::new([self.desired.clone()])
                            .with_colors([[60u8, 120, 220]])
                            .with_radii([0.002_f32]),
                    )?;
                }
                self.last_scene = Some(s.seq);
            }
            Ok(())
        }

        fn close(mut self, what: &str) {
            if let Err(e) = self.flush_columns() {
                tracing::warn!("Rerun logging failed: {e}");
            }
            let per_batch = if self.batches > 0 {
                self.log_time.as_secs_f64() * 1e6 / self.batches as f64
            } else {
                0.0
            };
            tracing::info!(
                "Rerun {what}: {} samples in {} batches, {:.0} µs per batch on the telemetry thread",
                self.logged,
                self.batches,
                per_batch
            );
            if let Err(e) = self.rec.flush_with_timeout(Duration::from_secs(1)) {
                tracing::warn!("Rerun flush: {e}");
            }
        }
    }

    fn rec_builder() -> rerun::RecordingStreamBuilder {
        rerun::RecordingStreamBuilder::new("active-damping")
    }

    pub fn start(opts: &RerunOptions) -> anyhow::Result<Option<Sink>> {
        let bind = opts.bind.to_string();
        let (rec, info) = match &opts.mode {
            RerunMode::Off => return Ok(None),
            RerunMode::Web {
                grpc_port,
                web_port,
            } => {
                // Probe the port first: the gRPC server only logs a bind failure.
                std::net::TcpListener::bind((opts.bind, *grpc_port))
                    .map_err(|e| anyhow::anyhow!("Rerun gRPC port {bind}:{grpc_port} is not free ({e}); use --rerun-grpc-port or --rerun off"))?;
                let server_opts = rerun::ServerOptions {
                    memory_limit: rerun::MemoryLimit::from_bytes(opts.memory_limit),
                    ..Default::default()
                };
                let rec = rec_builder().serve_grpc_opts(&bind, *grpc_port, server_opts)?;
                let host = if opts.bind.is_unspecified() {
                    "127.0.0.1".to_string()
                } else {
                    bind.clone()
                };
                let grpc_url = format!("rerun+http://{host}:{grpc_port}/proxy");
                let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
                    bind_ip: bind.clone(),
                    web_port: (*web_port).into(),
                    connect_to: vec![grpc_url.clone()],
                    open_browser: false,
                    ..Default::default()
                })
                .map_err(|e| anyhow::anyhow!("Rerun web viewer on {bind}:{web_port}: {e}; use --rerun-web-port or --rerun off"))?;
                // Serves until the process exits.
                web.detach();
                let url = format!(
                    "http://{host}:{web_port}/?url={}",
                    grpc_url.replace('+', "%2B")
                );
                println!("Rerun web viewer: {url}");
                println!("Rerun gRPC: {grpc_url} (native viewer: rerun --connect {grpc_url})");
                (
                    rec,
                    RerunInfo {
                        mode: "web".into(),
                        viewer_url: Some(url),
                        target: Some(grpc_url),
                    },
                )
            }
            RerunMode::Connect(url) => {
                let rec = rec_builder().connect_grpc_opts(url.clone())?;
                println!("Rerun: streaming to {url}");
                (
                    rec,
                    RerunInfo {
                        mode: "connect".into(),
                        viewer_url: None,
                        target: Some(url.clone()),
                    },
                )
            }
            RerunMode::Spawn => {
                let spawn = rerun::SpawnOptions {
                    port: 9877,
                    memory_limit: "25%".into(),
                    ..Default::default()
                };
                match rec_builder().spawn_opts(&spawn) {
                    Ok(rec) => {
                        println!("Rerun: spawned the native viewer (port {})", spawn.port);
                        (
                            rec,
                            RerunInfo {
                                mode: "spawn".into(),
                                viewer_url: None,
                                target: Some(format!(
                                    "rerun+http://127.0.0.1:{}/proxy",
                                    spawn.port
                                )),
                            },
                        )
                    }
                    Err(e) => anyhow::bail!(
                        "could not start the native Rerun viewer: {e}. Install it with `pip install rerun-sdk==0.36.3`, or use --rerun web (built in)"
                    ),
                }
            }
            RerunMode::Save(path) => {
                let rec = rec_builder().save(path)?;
                println!("Rerun: recording to {}", path.display());
                (
                    rec,
                    RerunInfo {
                        mode: "save".into(),
                        viewer_url: None,
                        target: Some(path.display().to_string()),
                    },
                )
            }
        };
        let blocking_sink = matches!(opts.mode, RerunMode::Connect(_) | RerunMode::Spawn);
        let (tx, rx) = sync_channel(SINK_QUEUE);
        let thread = std::thread::Builder::new()
            .name("rerun-sink".into())
            .spawn(move || sink_thread(rec, rx, blocking_sink))?;
        Ok(Some(Sink {
            batches: tx,
            info,
            thread,
        }))
    }

    fn sink_thread(rec: RecordingStream, rx: Receiver<Batch>, blocking_sink: bool) {
        let mut logger = Logger::new(rec, true);
        if let Err(e) = logger.gains(0.0, &Gains::default()) {
            tracing::warn!("Rerun: {e}");
        }
        while let Ok(batch) = rx.recv() {
            let seq_now = batch
                .samples
                .last()
                .map_or(logger.last_scene.unwrap_or(0), |s| s.seq);
            logger.log(&batch, seq_now);
        }
        let rec = logger.rec.clone();
        logger.close("stream");
        if blocking_sink {
            // A gRPC client with nobody listening blocks forever in its Drop; never wait for it.
            std::mem::forget(rec);
        }
    }

    /// Writes a headless run to an .rrd file with the same entities as the live stream
    /// (without the twin baseline and loop jitter, which only the live server has).
    pub struct RrdWriter {
        logger: Logger,
        batch: Batch,
    }

    impl RrdWriter {
        /// Creates the file for the run `e`.
        pub fn create(path: &std::path::Path, e: &Experiment) -> anyhow::Result<Self> {
            let rec = rec_builder().save(path)?;
            let mut logger = Logger::new(rec, false);
            logger.gains = e.gains;
            logger.gains(0.0, &e.gains)?;
            let l = [e.config.plant.l1, e.config.plant.l2];
            let duration = crate::control::Trajectory::of_kind(e.trajectory, l).duration();
            // The headless run is one motion from t = 0.
            let start = Event::MotionStart {
                motion: e.trajectory,
                seq: 0,
                t: 0.0,
                duration,
            };
            Ok(Self {
                logger,
                batch: Batch {
                    samples: Vec::new(),
                    events: vec![start],
                },
            })
        }

        /// Adds one row.
        pub fn push(&mut self, s: &Sample) {
            self.batch.samples.push(WireSample {
                seq: s.tick,
                t: s.t,
                y_b: s.y,
                y_b_dot: s.y_dot,
                q: s.q,
                q_dot: s.q_dot,
                q_d: s.q_d,
                tau: s.tau,
                tip: s.tip,
                y_b_twin: f64::NAN,
                sigma_h12: s.sigma_h12,
                clipped: s.clipped,
                jitter_us: 0.0,
            });
            if self.batch.samples.len() >= 500 {
                self.flush();
            }
        }

        fn flush(&mut self) {
            let seq = self.batch.samples.last().map_or(0, |s| s.seq);
            self.logger.log(&self.batch, seq);
            self.batch.samples.clear();
            self.batch.events.clear();
        }

        /// Logs the rest and closes the file (the footer is written when the stream drops).
        pub fn finish(mut self) -> anyhow::Result<()> {
            self.flush();
            self.logger.close("recording");
            Ok(())
        }
    }
}
