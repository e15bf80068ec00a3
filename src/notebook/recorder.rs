//! The run recorder: follows the batches the hub drains from the loop and cuts them into
//! runs for the notebook. A run starts at a motion start and ends when the live loop and its
//! twin have both settled and held, at the next motion or reset, at a fault, after
//! `MAX_RUN_S`, or when the server stops; it then carries the settings at its start, the last
//! metrics report, the fault and every tenth sample (50 Hz). Runs on the hub task (never the
//! loop thread) and does no I/O: finished runs go to a callback.

use crate::control::TrajectoryKind;
use crate::live::{Batch, Event, LiveSample, MetricsReport, RunKind};
use crate::metrics::Status;
use crate::notebook::record::{
    EndReason, MAX_RUN_S, RunFault, RunRecord, Source, StartState, TRACE_EVERY, Trace, direction,
    now_rfc3339,
};
use crate::settings::Settings;

/// Slack on time comparisons between samples and events [s] (a fraction of a tick).
const EPS: f64 = 1e-9;

/// Where the loop holds the arm after a reset or a fault [rad].
const HOME: [f64; 2] = [0.0, 0.0];

struct Recording {
    started_at: String,
    kind: RunKind,
    motion: TrajectoryKind,
    start_q: [f64; 2],
    end_q: [f64; 2],
    impulse_ns: Option<f64>,
    start_seq: u64,
    start_t: f64,
    settings: Settings,
    changed_at: Option<f64>,
    start: Option<StartState>,
    trace: Trace,
    last_t: f64,
    report: Option<MetricsReport>,
    fault: Option<RunFault>,
}

impl Recording {
    fn push(&mut self, s: &LiveSample) {
        // Samples after a reset or a fault restart their run time: they are not this run's.
        if s.seq < self.start_seq || s.t <= self.last_t {
            return;
        }
        self.last_t = s.t;
        if self.start.is_none() {
            self.start = Some(StartState::of(s));
        }
        if (s.seq - self.start_seq).is_multiple_of(TRACE_EVERY) {
            self.trace.rows.push(Trace::row(s.t - self.start_t, s));
        }
    }

    /// The report measures this run (a kick restarts the comparison, so a motion's report
    /// after it is the kick's).
    fn matches(&self, m: &MetricsReport) -> bool {
        m.run == Some(self.kind)
            && m.run_start_t
                .is_some_and(|t| (t - self.start_t).abs() < EPS)
    }
}

/// Cuts the loop's batches into recorded runs.
pub struct Recorder {
    settings: Settings,
    current: Option<Recording>,
    /// The posture the loop holds (the next motion's start) [rad].
    hold: [f64; 2],
    /// The last motion started since the last reset.
    motion: Option<TrajectoryKind>,
    /// Runs that ended before their first metrics report (not recorded).
    skipped: u64,
}

impl Recorder {
    /// A recorder whose loop starts with `settings`.
    pub fn new(settings: Settings) -> Self {
        Self {
            settings,
            current: None,
            hold: HOME,
            motion: None,
            skipped: 0,
        }
    }

    /// Runs not recorded since the start because they ended before their first metrics
    /// report (250 ms of motion): nothing measured them yet.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    fn recording(&self, kind: RunKind, seq: u64, t: f64) -> Recording {
        Recording {
            started_at: now_rfc3339(),
            kind,
            motion: self.motion.unwrap_or(TrajectoryKind::Cubic),
            start_q: self.hold,
            end_q: self.hold,
            impulse_ns: None,
            start_seq: seq,
            start_t: t,
            settings: self.settings,
            changed_at: None,
            start: None,
            trace: Trace::default(),
            // The run's first sample is at its start time.
            last_t: t - 1e-6,
            report: None,
            fault: None,
        }
    }

    /// Takes one drained batch; `done` gets every run that ended in it.
    pub fn batch(&mut self, batch: &Batch, done: &mut impl FnMut(RunRecord, Trace)) {
        let samples = &batch.samples;
        let mut i = 0;
        // Feeds the current run the batch's samples while `before` holds for them.
        let feed =
            |cur: &mut Option<Recording>, i: &mut usize, before: &dyn Fn(&LiveSample) -> bool| {
                while *i < samples.len() && before(&samples[*i]) {
                    if let Some(r) = cur.as_mut() {
                        r.push(&samples[*i]);
                    }
                    *i += 1;
                }
            };
        for e in &batch.events {
            match *e {
                Event::MotionStart {
                    motion,
                    seq,
                    t,
                    from,
                    hold,
                    ..
                } => {
                    feed(&mut self.current, &mut i, &|s| s.seq < seq);
                    self.end(EndReason::NextMotion, done);
                    self.motion = Some(motion);
                    self.hold = from;
                    let mut r = self.recording(motion.into(), seq, t);
                    r.end_q = hold;
                    self.hold = hold;
                    self.current = Some(r);
                }
                Event::Kick {
                    impulse_ns, seq, t, ..
                } => {
                    feed(&mut self.current, &mut i, &|s| s.seq < seq);
                    self.end(EndReason::Kick, done);
                    let mut r = self.recording(RunKind::Kick, seq, t);
                    r.impulse_ns = Some(impulse_ns);
                    self.current = Some(r);
                }
                Event::Reset { seq } => {
                    feed(&mut self.current, &mut i, &|s| s.seq < seq);
                    self.end(EndReason::Reset, done);
                    self.hold = HOME;
                    self.motion = None;
                }
                Event::Gains { settings, seq, t }
                | Event::Config {
                    settings, seq, t, ..
                } => {
                    feed(&mut self.current, &mut i, &|s| s.seq < seq);
                    if let Some(r) = self.current.as_mut()
                        && settings != r.settings
                    {
                        r.changed_at.get_or_insert(t - r.start_t);
                    }
                    self.settings = settings;
                }
                Event::Fault(f) => {
                    // Up to the fault, while the run time increases (the samples after it
                    // restart at rest).
                    let prev = std::cell::Cell::new(f64::NEG_INFINITY);
                    feed(&mut self.current, &mut i, &|s| {
                        let ok = s.t <= f.t + EPS && s.t > prev.get();
                        prev.set(s.t);
                        ok
                    });
                    if let Some(r) = self.current.as_mut() {
                        r.fault = Some(RunFault {
                            t_s: f.t - r.start_t,
                            reason: f.reason.to_string(),
                        });
                    }
                    self.end(EndReason::Fault, done);
                    // The loop puts the plant back to rest at home.
                    self.hold = HOME;
                }
                Event::Metrics(m) => {
                    let Some(r) = self.current.as_ref() else {
                        continue;
                    };
                    if !r.matches(&m) {
                        continue;
                    }
                    let now = r.start_t + m.t_run_s;
                    feed(&mut self.current, &mut i, &|s| s.t <= now + EPS);
                    if let Some(r) = self.current.as_mut() {
                        r.report = Some(m);
                    }
                    let finished = |s: Status| s != Status::Running;
                    if m.live.status == Status::Settled && finished(m.twin.status) {
                        self.end(EndReason::Settled, done);
                    } else if m.t_run_s >= MAX_RUN_S {
                        self.end(EndReason::TimeLimit, done);
                    }
                }
                _ => {}
            }
        }
        feed(&mut self.current, &mut i, &|_| true);
    }

    /// The server is stopping: a run still going is recorded as such.
    pub fn finish(&mut self, done: &mut impl FnMut(RunRecord, Trace)) {
        self.end(EndReason::Shutdown, done);
    }

    fn end(&mut self, why: EndReason, done: &mut impl FnMut(RunRecord, Trace)) {
        let Some(r) = self.current.take() else {
            return;
        };
        // A run shorter than one metrics report (250 ms) has nothing to compare yet: it is
        // not recorded, and counted as skipped.
        let Some(m) = r.report else {
            self.skipped += 1;
            return;
        };
        let record = RunRecord {
            started_at: r.started_at,
            source: Source::Live,
            kind: r.kind,
            motion: r.motion,
            start_q: r.start_q,
            end_q: r.end_q,
            direction: direction(r.kind, r.start_q, r.end_q, r.impulse_ns),
            kick_impulse_ns: r.impulse_ns,
            duration_s: m.t_run_s,
            end: why,
            settings: r.settings,
            settings_changed_at_s: r.changed_at,
            start: r.start.unwrap_or(StartState::HOME),
            live: m.live,
            twin: m.twin,
            improvement_pct: m.improvement_pct,
            fault: r.fault,
        };
        done(record, r.trace);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::{Fault, Improvement};
    use crate::metrics::MetricsTracker;

    fn sample(seq: u64, t: f64) -> LiveSample {
        LiveSample {
            seq,
            t,
            y_b: 0.001 * t,
            y_b_twin: 0.002 * t,
            ..Default::default()
        }
    }

    fn report(start_t: f64, t_motion: f64, live: Status, twin: Status) -> MetricsReport {
        let m = MetricsTracker::new(2.0, None, 0.002).report(false);
        MetricsReport {
            motion: Some(TrajectoryKind::Cubic),
            motion_start_t: Some(start_t),
            t_motion_s: t_motion,
            run: Some(crate::live::RunKind::Cubic),
            run_start_t: Some(start_t),
            t_run_s: t_motion,
            live: crate::metrics::Metrics { status: live, ..m },
            twin: crate::metrics::Metrics { status: twin, ..m },
            improvement_pct: Improvement::of(&m, &m),
        }
    }

    fn samples(seqs: std::ops::Range<u64>, start_t: f64, seq0: u64) -> Vec<LiveSample> {
        seqs.map(|k| sample(k, start_t + (k - seq0 + 1) as f64 * 0.002))
            .collect()
    }

    #[test]
    fn a_run_ends_when_both_settle_and_keeps_50_hz_rows() {
        let mut rec = Recorder::new(Settings::default());
        let mut out = Vec::new();
        let mut done = |r, t| out.push((r, t));
        // Samples before the motion are not recorded.
        rec.batch(
            &Batch {
                samples: samples(0..100, 0.0, 0),
                events: vec![Event::MotionStart {
                    motion: TrajectoryKind::Cubic,
                    seq: 100,
                    t: 0.2,
                    duration: 2.0,
                    from: [0.0, 0.0],
                    hold: [1.0, 1.0],
                }],
            },
            &mut done,
        );
        rec.batch(
            &Batch {
                samples: samples(100..600, 0.2, 100),
                events: vec![Event::Metrics(report(
                    0.2,
                    0.5,
                    Status::Settled,
                    Status::Running,
                ))],
            },
            &mut done,
        );
        rec.batch(
            &Batch {
                samples: samples(600..700, 0.2, 100),
                events: vec![Event::Metrics(report(
                    0.2,
                    1.2,
                    Status::Settled,
                    Status::Settled,
                ))],
            },
            &mut done,
        );
        // Later samples belong to no run.
        rec.batch(
            &Batch {
                samples: samples(700..800, 0.2, 100),
                events: vec![],
            },
            &mut done,
        );
        assert_eq!(out.len(), 1);
        let (r, trace) = &out[0];
        assert_eq!(r.end, EndReason::Settled);
        assert_eq!(r.duration_s, 1.2);
        // 600 samples up to t_motion 1.2 s → every tenth: 60 rows, the first at one tick in.
        assert_eq!(trace.rows.len(), 60);
        assert!((trace.rows[0][0] - 0.002).abs() < 1e-12);
        assert!((trace.rows[1][0] - trace.rows[0][0] - 0.02).abs() < 1e-12);
        assert_eq!(r.settings_changed_at_s, None);
    }

    #[test]
    fn a_motion_ended_before_its_first_report_is_skipped_and_counted() {
        let mut rec = Recorder::new(Settings::default());
        let mut out = Vec::new();
        let start = |seq, t| Event::MotionStart {
            motion: TrajectoryKind::Cubic,
            seq,
            t,
            duration: 2.0,
            from: [0.0, 0.0],
            hold: [1.0, 1.0],
        };
        // A motion cut off after 100 ms by the next one: nothing measured it.
        rec.batch(
            &Batch {
                samples: samples(0..50, 0.0, 0),
                events: vec![start(0, 0.0), start(50, 0.1)],
            },
            &mut |r, _| out.push(r),
        );
        rec.batch(
            &Batch {
                samples: samples(50..300, 0.1, 50),
                events: vec![Event::Metrics(report(
                    0.1,
                    0.5,
                    Status::Settled,
                    Status::Settled,
                ))],
            },
            &mut |r, _| out.push(r),
        );
        assert_eq!(out.len(), 1, "the second motion is recorded");
        assert_eq!(rec.skipped(), 1, "the first is counted as skipped");
        // The server stops 100 ms into a motion: skipped too.
        rec.batch(
            &Batch {
                samples: samples(300..350, 0.6, 300),
                events: vec![start(300, 0.6)],
            },
            &mut |r, _| out.push(r),
        );
        rec.finish(&mut |r, _| out.push(r));
        assert_eq!((out.len(), rec.skipped()), (1, 2));
    }

    #[test]
    fn next_motion_reset_and_fault_end_a_run_and_settings_changes_are_noted() {
        let mut rec = Recorder::new(Settings::default());
        let mut out = Vec::new();
        let mut done = |r: RunRecord, _t: Trace| out.push(r);
        let start = |seq, t| Event::MotionStart {
            motion: TrajectoryKind::Cubic,
            seq,
            t,
            duration: 2.0,
            from: [0.0, 0.0],
            hold: [1.0, 1.0],
        };
        let kbd60 = Settings::default().with_number("kbd", 60.0).unwrap();
        rec.batch(
            &Batch {
                samples: samples(0..200, 0.0, 0),
                events: vec![
                    start(0, 0.0),
                    Event::Metrics(report(0.0, 0.25, Status::Running, Status::Running)),
                    Event::Gains {
                        settings: kbd60,
                        seq: 150,
                        t: 0.3,
                    },
                    start(200, 0.4),
                ],
            },
            &mut done,
        );
        rec.batch(
            &Batch {
                samples: samples(200..400, 0.4, 200),
                events: vec![
                    Event::Metrics(report(0.4, 0.25, Status::Running, Status::Running)),
                    Event::Reset { seq: 400 },
                ],
            },
            &mut done,
        );
        let fault = Fault {
            t: 0.9,
            reason: "|τ| exceeded 50 N m",
            settings: kbd60,
        };
        rec.batch(
            &Batch {
                samples: samples(400..600, 0.0, 400),
                events: vec![
                    start(400, 0.0),
                    Event::Metrics(report(0.0, 0.25, Status::Running, Status::Running)),
                    Event::Fault(fault),
                ],
            },
            &mut done,
        );
        // A motion with no metrics report yet is not recorded.
        rec.batch(
            &Batch {
                samples: vec![],
                events: vec![start(700, 0.0)],
            },
            &mut done,
        );
        rec.finish(&mut done);
        let ends: Vec<_> = out.iter().map(|r| r.end).collect();
        assert_eq!(
            ends,
            [EndReason::NextMotion, EndReason::Reset, EndReason::Fault]
        );
        assert!((out[0].settings_changed_at_s.unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(out[0].settings.gains.kbd, 40.0, "the settings at the start");
        assert_eq!(out[1].settings.gains.kbd, 60.0);
        assert_eq!(out[1].settings_changed_at_s, None);
        let f = out[2].fault.as_ref().unwrap();
        assert!((f.t_s - 0.9).abs() < 1e-12);
    }

    #[test]
    fn a_return_cubic_carries_its_direction_and_a_kick_is_a_run_of_its_own() {
        let mut rec = Recorder::new(Settings::default());
        let mut out = Vec::new();
        let mut done = |r: RunRecord, _t: Trace| out.push(r);
        let mut kick_report = report(0.6, 0.25, Status::Settled, Status::Settled);
        kick_report.run = Some(RunKind::Kick);
        rec.batch(
            &Batch {
                samples: samples(0..600, 0.0, 0),
                events: vec![
                    Event::MotionStart {
                        motion: TrajectoryKind::Cubic,
                        seq: 0,
                        t: 0.0,
                        duration: 1.0,
                        from: [1.0, 1.0],
                        hold: [0.0, 0.0],
                    },
                    Event::Metrics(report(0.0, 0.25, Status::Running, Status::Running)),
                    Event::Kick {
                        impulse_ns: 0.5,
                        seq: 300,
                        t: 0.6,
                    },
                    Event::Metrics(kick_report),
                ],
            },
            &mut done,
        );
        assert_eq!(out.len(), 2, "{out:?}");
        let (back, kick) = (&out[0], &out[1]);
        assert_eq!(back.end, EndReason::Kick);
        assert_eq!((back.start_q, back.end_q), ([1.0, 1.0], [0.0, 0.0]));
        assert_eq!(back.direction, "cubic (1,1) → (0,0)");
        assert_eq!(back.kind, RunKind::Cubic);
        assert_eq!(kick.kind, RunKind::Kick);
        assert_eq!(kick.end, EndReason::Settled);
        assert_eq!(kick.direction, "kick 0.5 N s at (0,0)");
        assert_eq!(kick.kick_impulse_ns, Some(0.5));
        assert_eq!(kick.duration_s, 0.25);
    }
}
