//! The Rerun logger: series styles, the blueprint, and batches of live samples and events
//! logged with `send_columns` in chunks (200 ms in files, 2 s live; never per-sample `log` for
//! series, never on the loop thread). Used by the live sink thread and the headless `.rrd`
//! writer alike.
//!
//! Entity paths (stable; see README): `base/y_b`, `base/y_b_twin`, `base/y_b_dot`,
//! `joints/q1`, `joints/q2`, `joints/q1_desired`, `joints/q2_desired`, `torque/tau1`,
//! `torque/tau2`, `tip/deviation`, `h12/sigma`, `loop/jitter_us`, `gains/kp1` … `gains/kbd`,
//! `events`, and `scene/*` geometry. Timeline `sim_time` (a duration): sample seq × 2 ms, so it
//! never runs backwards across resets.

use std::time::{Duration, Instant};

use rerun::blueprint::{
    Blueprint, BlueprintActivation, Horizontal, Spatial2DView, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};
use rerun::{RecordingStream, Scalars, SeriesLines, TextLog, TimeColumn};

use super::scene::Scene;
use super::style::{J1, J2, LIVE, TIMELINE, TWIN};
use crate::closed_loop::DT;
use crate::control::{CIRCLE_CENTRE, CIRCLE_RADIUS, Gains, TrajectoryKind};
use crate::live::{Batch, Event};

/// How long closing a stream may take to flush.
pub const FLUSH_BUDGET: Duration = Duration::from_secs(1);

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
            style = style.with_interpolation_mode(rerun::components::InterpolationMode::StepAfter);
        }
        rec.log_static(path, &style)?;
    }
    Scene::log_static(rec)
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

/// How a logger is set up.
#[derive(Debug, Clone, Copy)]
pub struct LoggerOptions {
    /// The stream has a twin baseline and loop jitter (the live server does; headless runs do not).
    pub twin: bool,
    /// Keep one sample in this many (1 = every sample).
    pub decimation: u64,
    /// Link lengths of the arm [m].
    pub links: [f64; 2],
    /// Time one `send_columns` chunk of every series covers [s].
    pub chunk_seconds: f64,
    /// Geometry frames per second.
    pub scene_hz: u64,
    /// The gains (step series) are repeated every this many batches so they reach "now"
    /// (the live hub sends 50 batches/s; a headless run one per simulated second).
    pub gains_every_batches: u64,
}

impl LoggerOptions {
    /// For a file: every sample, 200 ms chunks, 25 Hz geometry.
    pub fn file(twin: bool, links: [f64; 2]) -> Self {
        Self {
            twin,
            decimation: 1,
            links,
            chunk_seconds: 0.2,
            scene_hz: 25,
            gains_every_batches: 50,
        }
    }

    /// For a live viewer: the web viewer takes in a bounded number of messages per frame
    /// (≈ 70 per second rendering in software), whatever their size, so a live stream sends
    /// few, large ones: 2 s chunks of the (decimated) series, 5 Hz geometry sent in 2 s chunks
    /// (the sink's batcher), the gains repeated every 5 s: ≈ 9 messages/s in all instead of
    /// ≈ 190.
    pub fn live(decimation: u64, links: [f64; 2]) -> Self {
        Self {
            twin: true,
            decimation,
            links,
            chunk_seconds: 2.0,
            scene_hz: 5,
            gains_every_batches: 250,
        }
    }
}

/// Logs batches; owns the per-stream state (scene, current motion, last gains, column buffers).
pub struct Logger {
    /// The stream.
    pub rec: RecordingStream,
    opts: LoggerOptions,
    circle: bool,
    scene: Scene,
    /// Seq of the last geometry frame.
    pub last_scene: Option<u64>,
    cols: Vec<Vec<f64>>,
    times: Vec<f64>,
    chunk: usize,
    logged: u64,
    log_time: Duration,
    batches: u64,
    /// Gains repeated once a second so the step series reach "now".
    pub gains: Gains,
}

impl Logger {
    /// A logger on `rec`; logs the styles and the blueprint.
    pub fn new(rec: RecordingStream, opts: LoggerOptions) -> Self {
        if let Err(e) = styles(&rec)
            .and_then(|_| blueprint(opts.twin).send(&rec, BlueprintActivation::default()))
        {
            tracing::warn!("Rerun: could not log styles/blueprint: {e}");
        }
        let full_chunk = (opts.chunk_seconds / DT).round() as u64;
        Self {
            rec,
            opts,
            circle: false,
            scene: Scene::new(opts.links, opts.scene_hz),
            last_scene: None,
            cols: vec![Vec::new(); SERIES.len()],
            times: Vec::new(),
            chunk: (full_chunk / opts.decimation).max(1) as usize,
            logged: 0,
            log_time: Duration::ZERO,
            batches: 0,
            gains: Gains::default(),
        }
    }

    /// Logs the gains at time `t` [s] as step series.
    pub fn log_gains(&self, t: f64, g: &Gains) -> rerun::RecordingStreamResult<()> {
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

    /// Logs one batch; `seq_now` is the newest sample's seq (events without one use it).
    pub fn log(&mut self, batch: &Batch, seq_now: u64) {
        let start = Instant::now();
        if let Err(e) = self.log_inner(batch, seq_now) {
            tracing::warn!("Rerun logging failed: {e}");
        }
        self.log_time += start.elapsed();
        self.batches += 1;
    }

    fn log_event(&mut self, e: &Event, now_t: f64) -> rerun::RecordingStreamResult<()> {
        match *e {
            Event::Gains { settings, seq, .. } => {
                self.gains = settings.gains();
                self.log_gains(seq as f64 * DT, &self.gains)
            }
            Event::MotionStart {
                motion,
                seq,
                duration,
                ..
            } => {
                self.circle = motion == TrajectoryKind::Circle;
                self.scene.new_motion();
                self.text(
                    seq as f64 * DT,
                    format!("motion start: {motion:?}, moving for {duration:.1} s"),
                    "INFO",
                )
            }
            Event::MotionEnd { motion, .. } => {
                self.text(now_t, format!("motion end: {motion:?}"), "INFO")
            }
            Event::Config {
                settings,
                reset,
                seq,
                ..
            } => self.text(
                seq as f64 * DT,
                format!(
                    "settings: {}{}",
                    settings.to_json(),
                    if reset { " (run reset)" } else { "" }
                ),
                "INFO",
            ),
            Event::Reset { seq } => {
                self.circle = false;
                self.scene.clear();
                self.text(seq as f64 * DT, "reset".into(), "INFO")
            }
            Event::Kick { impulse_ns, .. } => {
                self.text(now_t, format!("kick: {impulse_ns} N s"), "INFO")
            }
            Event::Paused { paused, .. } => self.text(
                now_t,
                if paused { "paused" } else { "resumed" }.into(),
                "INFO",
            ),
            Event::Fault(f) => self.text(
                now_t,
                format!("FAULT at run t = {:.3} s: {}", f.t, f.reason),
                "ERROR",
            ),
            Event::Metrics(_) | Event::Health(_) => Ok(()),
        }
    }

    fn log_inner(&mut self, batch: &Batch, seq_now: u64) -> rerun::RecordingStreamResult<()> {
        let now_t = seq_now as f64 * DT;
        // Samples before a motion start or reset belong to the old motion (tip deviation is
        // only logged during a circle): send them first.
        if batch
            .events
            .iter()
            .any(|e| matches!(e, Event::MotionStart { .. } | Event::Reset { .. }))
        {
            self.flush_columns()?;
        }
        for e in &batch.events {
            self.log_event(e, now_t)?;
        }
        let Some(last) = batch.samples.last() else {
            return Ok(());
        };
        for s in &batch.samples {
            if !s.seq.is_multiple_of(self.opts.decimation) {
                continue;
            }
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
        if self.times.len() >= self.chunk {
            self.flush_columns()?;
        }
        // Gains change rarely: repeat them now and then so the step series reach "now".
        if self
            .batches
            .is_multiple_of(self.opts.gains_every_batches.max(1))
        {
            let g = self.gains;
            self.log_gains(last.seq as f64 * DT, &g)?;
        }
        if let Some(seq) = self.scene.log(&self.rec, &batch.samples)? {
            self.last_scene = Some(seq);
        }
        Ok(())
    }

    /// Sends the accumulated samples: one `send_columns` per entity.
    fn flush_columns(&mut self) -> rerun::RecordingStreamResult<()> {
        if self.times.is_empty() {
            return Ok(());
        }
        for (i, path) in SERIES.iter().enumerate() {
            let skip = (i == 1 && !self.opts.twin)
                || (i == 9 && !self.circle)
                || (i == 11 && !self.opts.twin);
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

    /// Sends what is buffered, reports the logging cost, flushes the stream within
    /// [`FLUSH_BUDGET`]. An error means data could not be written.
    pub fn close(mut self, what: &str) -> anyhow::Result<()> {
        let logged = self.flush_columns();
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
        logged.map_err(|e| anyhow::anyhow!("Rerun {what}: logging failed: {e}"))?;
        self.rec
            .flush_with_timeout(FLUSH_BUDGET)
            .map_err(|e| anyhow::anyhow!("Rerun {what}: flush failed: {e}"))
    }
}
