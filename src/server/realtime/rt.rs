//! The 500 Hz loop thread: runs the live closed loop and its damping-off twin in lockstep on
//! absolute deadlines, applies settings and commands, and publishes samples and events.
//!
//! It never blocks on I/O or on a lock an I/O task holds: settings come through a triple
//! buffer (wait-free), commands through a bounded queue drained with `try_recv`, and
//! everything it publishes goes into lock-free single-producer rings (a full ring drops and
//! counts instead of waiting) or, for the latched state (fault, paused, resets), a triple
//! buffer the hub reads every frame, so no dropped event can leave a client out of sync. After
//! start it neither allocates nor logs (a test with a counting allocator checks).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use tokio::sync::{mpsc, oneshot};

use crate::closed_loop::LoopConfig;
use crate::closed_loop::{ClosedLoop, DT, PERIOD, Sample, TICKS_PER_SECOND};
use crate::control::{Gains, TrajectoryKind};
use crate::live::{
    Event, Fault, Improvement, Jitter, LiveSample, LoopHealth, MetricsReport, RunKind,
};
use crate::metrics::{MetricsTracker, SETTLED_HOLD_S};
use crate::server::realtime::handoff::SettingsOut;
use crate::settings::Settings;

/// Sample ring capacity: ≈ 16 s of samples (a power of two).
pub const SAMPLE_RING: usize = (16 * TICKS_PER_SECOND as usize).next_power_of_two();
/// Event ring capacity.
pub const EVENT_RING: usize = 1024;
/// Command queue capacity.
pub const COMMAND_QUEUE: usize = 64;
/// Ticks between metrics reports (4 Hz).
const METRICS_EVERY: u64 = TICKS_PER_SECOND / 4;
/// Ticks between loop-health reports (1 Hz).
const HEALTH_EVERY: u64 = TICKS_PER_SECOND;
/// How far behind the loop may fall before it gives up catching up and skips ahead.
const MAX_CATCH_UP: Duration = Duration::from_millis(200);
pub use crate::server::realtime::handoff::HOME;

/// A command with the time after which the loop must not apply it any more: its sender has
/// given up waiting by then and answered 503, so applying it later would be a lie.
#[derive(Debug)]
pub struct Envelope {
    /// Apply only before this instant.
    pub deadline: Instant,
    /// What to do.
    pub command: Command,
}

/// The state the loop latches (not only announces): what a client that missed events, or a
/// hub whose event ring overflowed, still needs to know.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Latched {
    /// The fault of the current run, until a reset.
    pub fault: Option<Fault>,
    /// Paused.
    pub paused: bool,
    /// Resets since start (a change means the run was reset).
    pub resets: u64,
}

/// A one-shot command to the loop; replies travel back on the oneshot.
#[derive(Debug)]
pub enum Command {
    /// Start a motion from the current hold.
    Motion(TrajectoryKind, oneshot::Sender<Result<u64, &'static str>>),
    /// Back to rest at the home position; clears a fault.
    Reset(oneshot::Sender<()>),
    /// Stop advancing simulation time.
    Pause(oneshot::Sender<()>),
    /// Advance again.
    Resume(oneshot::Sender<()>),
    /// Advance `n` ticks while paused.
    Step(u32, oneshot::Sender<Result<(), &'static str>>),
    /// Add a velocity step of impulse / M_yy to the base [N s].
    Kick(f64, oneshot::Sender<()>),
}

/// State the loop shares with the async side through atomics only.
#[derive(Debug, Default)]
pub struct Shared {
    /// Next sample sequence number.
    pub seq: AtomicU64,
    /// Samples or events dropped because a ring was full.
    pub dropped: AtomicU64,
    /// Set to stop the loop.
    pub stop: AtomicBool,
    /// Set by the loop thread when it ends for any reason but `stop` (a panic).
    pub dead: AtomicBool,
}

/// Everything the loop thread owns.
pub struct Parts {
    /// Settings in.
    pub settings: SettingsOut,
    /// Commands in.
    pub commands: mpsc::Receiver<Envelope>,
    /// Latched state out.
    pub latched: triple_buffer::Input<Latched>,
    /// Samples out.
    pub samples: rtrb::Producer<LiveSample>,
    /// Events out.
    pub events: rtrb::Producer<Event>,
    /// Shared atomics.
    pub shared: Arc<Shared>,
}

/// Starts the loop thread.
pub fn spawn(parts: Parts) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("rt-loop".into())
        .spawn(move || {
            realtime_hints();
            let shared = parts.shared.clone();
            let lp = Loop::new(parts);
            // A panic must not go unnoticed: the hub reports it as a fault and /api/health
            // answers 503. AssertUnwindSafe: nothing is used after the unwind but the atomics.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || lp.run()));
            if r.is_err() || !shared.stop.load(Ordering::Relaxed) {
                shared.dead.store(true, Ordering::Relaxed);
            }
        })
}

/// Best effort: SCHED_FIFO and 1 µs timer slack for this thread (works as root; harmless
/// otherwise — the loop then relies on sleep + spin alone).
fn realtime_hints() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain syscalls on the calling thread with valid arguments.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1u64, 0u64, 0u64, 0u64);
        let param = libc::sched_param { sched_priority: 10 };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
            tracing::info!("loop thread runs without SCHED_FIFO (not permitted here)");
        }
        // Lock the pages mapped now (not future ones: that would make every later allocation
        // of the process count against RLIMIT_MEMLOCK) and touch this thread's stack, so the
        // loop does not page-fault on them later.
        if libc::mlockall(libc::MCL_CURRENT) != 0 {
            tracing::info!("loop thread runs without mlockall (not permitted here)");
        }
    }
    prefault_stack();
}

/// Touches 256 KiB of stack so its pages are mapped before the loop starts.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 256 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: a volatile write inside a local array, to keep the touch from being optimised out.
        unsafe { std::ptr::write_volatile(&mut buf[i], 1) };
    }
    std::hint::black_box(&buf);
}

/// Sleeps until shortly before `deadline`, then spins to it.
fn wait_until(deadline: Instant) {
    const SPIN: Duration = Duration::from_micros(120);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
    }
}

struct Run {
    live: ClosedLoop,
    twin: ClosedLoop,
    live_metrics: MetricsTracker,
    twin_metrics: MetricsTracker,
    motion: Option<TrajectoryKind>,
    motion_start_t: f64,
    motion_duration: f64,
    motion_ended: bool,
    /// Simulation time the circle proper starts at [s], while a circle motion goes on.
    circle_main_t: Option<f64>,
    /// What started the comparison the trackers measure.
    kind: Option<RunKind>,
    /// Simulation time it started at; the trackers' time counts from here [s].
    start_t: f64,
    /// Half-width of the absolute settling band [m] (`settling_band_abs_mm`): taken by the
    /// trackers when the next comparison starts, so one run is measured with one band.
    abs_band_m: f64,
}

impl Run {
    /// A run at rest; allocates its metric trackers (once, at start).
    fn at_rest(config: &LoopConfig, abs_band_m: f64) -> Self {
        let live = ClosedLoop::holding(*config, HOME);
        Self {
            live,
            twin: live.pd_twin(),
            live_metrics: MetricsTracker::new(0.0, None, DT).with_abs_band(abs_band_m),
            twin_metrics: MetricsTracker::new(0.0, None, DT).with_abs_band(abs_band_m),
            motion: None,
            motion_start_t: 0.0,
            motion_duration: 0.0,
            motion_ended: true,
            circle_main_t: None,
            kind: None,
            start_t: 0.0,
            abs_band_m,
        }
    }

    /// Both trackers start over (see [`MetricsTracker::reset`]) with the current band.
    fn restart_trackers(&mut self, t_motion: f64, circle_from: Option<f64>) {
        for m in [&mut self.live_metrics, &mut self.twin_metrics] {
            m.set_abs_band(self.abs_band_m);
            m.reset(t_motion, circle_from);
        }
    }

    /// Back to rest in place: the trackers keep their buffers (no allocation).
    fn reset(&mut self, config: &LoopConfig) {
        self.rest(config);
        self.restart_trackers(0.0, None);
        self.motion = None;
        self.motion_start_t = 0.0;
        self.motion_duration = 0.0;
        self.motion_ended = true;
        self.circle_main_t = None;
        self.kind = None;
        self.start_t = 0.0;
    }

    /// A base kick starts a comparison as a motion does: the twin takes the live loop's exact
    /// state and the trackers start over at `t` [s] (a motion still under way keeps its end
    /// as t_m, and a circle its deviation window).
    fn start_kick_comparison(&mut self, t: f64) {
        self.twin = self.live.pd_twin();
        let moving = !self.motion_ended;
        let t_m = if moving {
            (self.motion_start_t + self.motion_duration - t).max(0.0)
        } else {
            0.0
        };
        let circle_from = self
            .circle_main_t
            .filter(|_| moving)
            .map(|c| (c - t).max(0.0));
        self.restart_trackers(t_m, circle_from);
        self.kind = Some(RunKind::Kick);
        self.start_t = t;
    }

    /// The plant back to rest, the trackers untouched (a fault keeps the diverged metrics).
    fn rest(&mut self, config: &LoopConfig) {
        self.live = ClosedLoop::holding(*config, HOME);
        self.twin = self.live.pd_twin();
    }
}

struct Loop {
    p: Parts,
    settings: Settings,
    /// The loop configuration of `settings`, built off the loop (the hand-off's).
    config: LoopConfig,
    gains: Gains,
    twin_gains: Gains,
    run: Run,
    paused: bool,
    step_budget: u64,
    fault: Option<Fault>,
    resets: u64,
    /// Restarts of the run's time since start (stamped on every sample).
    run_id: u64,
    jitter: Histogram<u64>,
    overruns: u64,
    ticks: u64,
    window_start: Instant,
    window_ticks: u64,
    window_sim_ticks: u64,
    health: LoopHealth,
}

fn twin_gains(g: &Gains) -> Gains {
    Gains {
        damping: false,
        ..*g
    }
}

impl Loop {
    fn new(mut p: Parts) -> Self {
        p.settings.update();
        let handed = *p.settings.peek_output_buffer();
        let settings = handed.settings;
        Self {
            run: Run::at_rest(&handed.config, settings.settling_band_abs_mm * 1e-3),
            config: handed.config,
            gains: settings.gains(),
            twin_gains: twin_gains(&settings.gains()),
            settings,
            p,
            paused: false,
            step_budget: 0,
            fault: None,
            resets: 0,
            run_id: 0,
            // 1 ns … 60 s, 3 significant digits: fixed size, no allocation when recording.
            jitter: Histogram::new_with_bounds(1, 60_000_000_000, 3)
                .expect("valid histogram bounds"),
            overruns: 0,
            ticks: 0,
            window_start: Instant::now(),
            window_ticks: 0,
            window_sim_ticks: 0,
            health: LoopHealth::default(),
        }
    }

    fn run(mut self) {
        let mut deadline = Instant::now();
        self.window_start = deadline;
        while !self.p.shared.stop.load(Ordering::Relaxed) {
            wait_until(deadline);
            let now = Instant::now();
            let late = now.saturating_duration_since(deadline);
            let _ = self.jitter.record((late.as_nanos() as u64).max(1));
            if late > PERIOD {
                self.overruns += 1;
            }
            // Settings first: a PATCH answered before a command was queued must apply before it.
            self.settings_changes();
            self.commands();
            let advance = !self.paused || self.step_budget > 0;
            if advance {
                self.step_budget = self.step_budget.saturating_sub(1);
                self.tick(late);
            }
            self.ticks += 1;
            self.window_ticks += 1;
            if self.ticks.is_multiple_of(METRICS_EVERY) {
                self.publish_metrics();
            }
            if self.ticks.is_multiple_of(HEALTH_EVERY) {
                self.publish_health();
            }
            deadline += PERIOD;
            // After a long stall (debugger, suspend) catching up would run seconds of ticks
            // back to back; skip ahead instead (the stall still shows as overruns and jitter).
            if now.saturating_duration_since(deadline) > MAX_CATCH_UP {
                deadline = now + PERIOD;
            }
        }
    }

    fn emit(&mut self, e: Event) {
        if self.p.events.push(e).is_err() {
            self.p.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn seq(&self) -> u64 {
        self.p.shared.seq.load(Ordering::Relaxed)
    }

    fn commands(&mut self) {
        while let Ok(Envelope { deadline, command }) = self.p.commands.try_recv() {
            // Its sender has answered 503 by now (or will before it could see a reply).
            if Instant::now() >= deadline {
                continue;
            }
            match command {
                Command::Motion(kind, reply) => {
                    if self.fault.is_some() {
                        let _ = reply.send(Err("the run diverged; POST /api/reset first"));
                        continue;
                    }
                    let r = &mut self.run;
                    // The twin starts from exactly the live loop's state, so the comparison is
                    // under identical conditions whatever happened before.
                    r.twin = r.live.pd_twin();
                    let from = r.live.hold();
                    let m = r.live.start_motion(kind);
                    r.twin.start_motion(kind);
                    let t = r.live.time();
                    let circle_from = (kind == TrajectoryKind::Circle).then_some(m.main_offset());
                    r.restart_trackers(m.duration(), circle_from);
                    r.motion = Some(kind);
                    r.motion_start_t = t;
                    r.motion_duration = m.duration();
                    r.motion_ended = false;
                    r.circle_main_t = circle_from.map(|c| t + c);
                    r.kind = Some(kind.into());
                    r.start_t = t;
                    let seq = self.seq();
                    let _ = reply.send(Ok(seq));
                    self.emit(Event::MotionStart {
                        motion: kind,
                        seq,
                        t,
                        duration: m.duration(),
                        from,
                        hold: m.main.eval(m.main.duration()).q,
                    });
                }
                Command::Reset(reply) => {
                    self.reset();
                    let _ = reply.send(());
                    let seq = self.seq();
                    self.emit(Event::Reset { seq });
                }
                Command::Pause(reply) => {
                    self.paused = true;
                    self.latch();
                    self.step_budget = 0;
                    let _ = reply.send(());
                    let t = self.run.live.time();
                    self.emit(Event::Paused { paused: true, t });
                }
                Command::Resume(reply) => {
                    self.paused = false;
                    self.latch();
                    let _ = reply.send(());
                    let t = self.run.live.time();
                    self.emit(Event::Paused { paused: false, t });
                }
                Command::Step(n, reply) => {
                    if self.paused {
                        self.step_budget += n as u64;
                        let _ = reply.send(Ok(()));
                    } else {
                        let _ = reply.send(Err("step only works while paused"));
                    }
                }
                Command::Kick(impulse, reply) => {
                    let t = self.run.live.time();
                    if self.fault.is_none() {
                        self.run.start_kick_comparison(t);
                    }
                    let dv = impulse / self.run.live.config().plant.m_yy();
                    self.run.live.kick(dv);
                    self.run.twin.kick(dv);
                    let _ = reply.send(());
                    let seq = self.seq();
                    self.emit(Event::Kick {
                        impulse_ns: impulse,
                        seq,
                        t,
                    });
                }
            }
        }
    }

    fn reset(&mut self) {
        self.run.reset(&self.config);
        self.fault = None;
        self.resets += 1;
        self.run_id += 1;
        self.latch();
    }

    /// Publishes the latched state (wait-free; the hub reads the newest).
    fn latch(&mut self) {
        self.p.latched.write(Latched {
            fault: self.fault,
            paused: self.paused,
            resets: self.resets,
        });
    }

    fn settings_changes(&mut self) {
        if !self.p.settings.update() {
            return;
        }
        let handed = *self.p.settings.peek_output_buffer();
        let new = handed.settings;
        let old = self.settings;
        let old_cfg = self.config;
        self.settings = new;
        self.config = handed.config;
        let seq = self.seq();
        let t = self.run.live.time();
        if new.gains() != old.gains() {
            self.gains = new.gains();
            self.twin_gains = twin_gains(&self.gains);
            self.emit(Event::Gains {
                settings: new,
                seq,
                t,
            });
        }
        // Everything but the gains and the metrics' band is in the loop configuration.
        self.run.abs_band_m = new.settling_band_abs_mm * 1e-3;
        let cfg = handed.config;
        if cfg != old_cfg || new.settling_band_abs_mm != old.settling_band_abs_mm {
            let reset = new.needs_reset(&old);
            if reset {
                self.reset();
                self.emit(Event::Reset { seq });
            } else {
                self.run.live.set_live_config(cfg);
                self.run.twin.set_live_config(cfg);
            }
            self.emit(Event::Config {
                settings: new,
                reset,
                seq,
                t,
            });
        }
    }

    fn tick(&mut self, late: Duration) {
        let live = self.run.live.tick(&self.gains);
        let twin = self.run.twin.tick(&self.twin_gains);
        self.window_sim_ticks += 1;
        let t0 = self.run.start_t;
        if let Some(why) = live.diverged {
            self.run.live_metrics.diverged(live.t - t0);
            let fault = Fault {
                t: live.t,
                reason: why.describe(),
                settings: self.settings,
            };
            self.publish_metrics();
            self.emit(Event::Fault(fault));
            // The plant goes back to rest; the diverged run's metrics stay (frozen) until a
            // reset, so every client can still see what happened. (The hub logs the fault.)
            self.run.rest(&self.config);
            self.run.motion_ended = true;
            self.run.circle_main_t = None;
            self.run_id += 1;
            self.fault = Some(fault);
            self.latch();
            return;
        }
        if self.fault.is_some() {
            self.publish_sample(&live, &twin, late);
            return;
        }
        self.run.live_metrics.push(&live.metrics_input(t0));
        match twin.diverged {
            Some(_) => self.run.twin_metrics.diverged(twin.t - t0),
            None => self.run.twin_metrics.push(&twin.metrics_input(t0)),
        }
        if let Some(kind) = self.run.motion
            && !self.run.motion_ended
            && live.t - self.run.motion_start_t >= self.run.motion_duration
        {
            self.run.motion_ended = true;
            self.emit(Event::MotionEnd {
                motion: kind,
                t: live.t,
            });
        }
        self.publish_sample(&live, &twin, late);
    }

    fn publish_sample(&mut self, live: &Sample, twin: &Sample, late: Duration) {
        let seq = self.p.shared.seq.fetch_add(1, Ordering::Relaxed);
        let w = LiveSample {
            run: self.run_id,
            ..LiveSample::new(seq, live, Some(twin), late.as_secs_f32() * 1e6)
        };
        if self.p.samples.push(w).is_err() {
            self.p.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn publish_metrics(&mut self) {
        let r = &self.run;
        let live = r.live_metrics.report_running(SETTLED_HOLD_S);
        let twin = r.twin_metrics.report_running(SETTLED_HOLD_S);
        let now = self.fault.map_or(r.live.time(), |f| f.t);
        let report = MetricsReport {
            motion: r.motion,
            motion_start_t: r.motion.map(|_| r.motion_start_t),
            t_motion_s: now - r.motion_start_t,
            run: r.kind,
            run_start_t: r.kind.map(|_| r.start_t),
            t_run_s: now - r.start_t,
            live,
            twin,
            improvement_pct: Improvement::of(&live, &twin),
        };
        self.emit(Event::Metrics(report));
    }

    fn publish_health(&mut self) {
        let now = Instant::now();
        let wall = now
            .duration_since(self.window_start)
            .as_secs_f64()
            .max(1e-9);
        let q = |p: f64| self.jitter.value_at_quantile(p) as f64 / 1e3;
        self.health = LoopHealth {
            rate_hz: self.window_ticks as f64 / wall,
            ticks: self.ticks,
            overruns: self.overruns,
            sim_time_s: self.run.live.time(),
            realtime_factor: self.window_sim_ticks as f64 * DT / wall,
            jitter_us: Jitter {
                p50: q(0.5),
                p99: q(0.99),
                max: self.jitter.max() as f64 / 1e3,
            },
            dropped: self.p.shared.dropped.load(Ordering::Relaxed),
            clients: 0,
            refused_clients: 0,
            paused: self.paused,
        };
        self.window_start = now;
        self.window_ticks = 0;
        self.window_sim_ticks = 0;
        let h = self.health;
        self.emit(Event::Health(h));
    }
}
