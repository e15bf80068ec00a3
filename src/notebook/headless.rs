//! Recording a headless `simulate` run the way the server records a live one: the run, its
//! damping-off twin from the same start state, both metrics, the improvement and the 50 Hz
//! trace. Pure (runs the twin itself); the caller stores the result.

use super::record::{
    EndReason, RunFault, RunRecord, Source, StartState, TRACE_COLUMNS, TRACE_EVERY, Trace,
    direction, end_posture, now_rfc3339,
};
use crate::closed_loop::Sample;
use crate::control::Trajectory;
use crate::experiment::{Experiment, Report};
use crate::live::Improvement;

/// Collects a headless run's trace while it runs; [`HeadlessRecorder::finish`] adds the twin.
#[derive(Debug, Clone)]
pub struct HeadlessRecorder {
    exp: Experiment,
    started_at: String,
    rows: Vec<[f64; TRACE_COLUMNS.len()]>,
    start: Option<StartState>,
    fault: Option<RunFault>,
    last_t: f64,
}

impl HeadlessRecorder {
    /// A recorder for `exp`, started now.
    pub fn new(exp: &Experiment) -> Self {
        Self {
            exp: *exp,
            started_at: now_rfc3339(),
            rows: Vec::with_capacity((exp.rows() / TRACE_EVERY + 1) as usize),
            start: None,
            fault: None,
            last_t: 0.0,
        }
    }

    /// Takes one row of the run (every row; one in [`TRACE_EVERY`] is kept).
    pub fn push(&mut self, s: &Sample) {
        if self.start.is_none() {
            self.start = Some(StartState {
                q: s.q,
                q_dot: s.q_dot,
                y_b: s.y,
                y_b_dot: s.y_dot,
            });
        }
        self.last_t = s.t;
        if let Some(d) = s.diverged {
            self.fault = Some(RunFault {
                t_s: s.t,
                reason: d.describe().to_string(),
            });
            return;
        }
        if s.tick.is_multiple_of(TRACE_EVERY) {
            self.rows.push(Trace::headless_row(s, f64::NAN));
        }
    }

    /// Runs the twin (the same experiment with damping off) and returns the record and trace.
    pub fn finish(mut self, report: &Report) -> (RunRecord, Trace) {
        let mut twin_exp = self.exp;
        twin_exp.settings.gains.damping = false;
        let mut twin_y = Vec::with_capacity(self.rows.len());
        let twin = twin_exp.run(|s| {
            if s.tick.is_multiple_of(TRACE_EVERY) && s.diverged.is_none() {
                twin_y.push(s.y);
            }
        });
        for (row, y) in self.rows.iter_mut().zip(&twin_y) {
            row[2] = *y;
        }
        let live = report.metrics;
        let kind = self.exp.trajectory;
        let plant = self.exp.settings.loop_config().plant;
        let l = [plant.l1, plant.l2];
        let start_q = self
            .exp
            .start_q
            .unwrap_or_else(|| Trajectory::of_kind(kind, l).eval(0.0).q);
        let end_q = end_posture(kind, start_q, l);
        let record = RunRecord {
            started_at: self.started_at,
            source: Source::Simulate,
            kind: kind.into(),
            motion: kind,
            start_q,
            end_q,
            direction: direction(kind.into(), start_q, end_q, None),
            kick_impulse_ns: None,
            duration_s: self.last_t,
            end: if self.fault.is_some() {
                EndReason::Fault
            } else {
                EndReason::Finished
            },
            settings: self.exp.settings,
            settings_changed_at_s: None,
            start: self.start.unwrap_or(StartState::HOME),
            live,
            twin: twin.metrics,
            improvement_pct: Improvement::of(&live, &twin.metrics),
            fault: self.fault,
        };
        (record, Trace { rows: self.rows })
    }
}

/// Runs `exp` with a recorder: its report, record and trace.
pub fn record(exp: &Experiment) -> (Report, RunRecord, Trace) {
    let mut rec = HeadlessRecorder::new(exp);
    let report = exp.run(|s| rec.push(s));
    let (record, trace) = rec.finish(&report);
    (report, record, trace)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_headless_run_has_its_twin_and_a_50_hz_trace() {
        let exp = Experiment {
            duration: 3.0,
            ..Default::default()
        };
        let mut rec = HeadlessRecorder::new(&exp);
        let report = exp.run(|s| rec.push(s));
        let (record, trace) = rec.finish(&report);
        assert_eq!(record.live, report.metrics);
        assert!(record.start.is_home_at_rest());
        assert_eq!(trace.rows.len(), 151, "3 s at 50 Hz, both ends");
        let t = trace.column("t").unwrap();
        assert!((t[1] - t[0] - Trace::PERIOD_S).abs() < 1e-12);
        // Damping on and off give different base motion once the arm moves.
        let differ = trace.rows.iter().any(|r| (r[1] - r[2]).abs() > 1e-5);
        assert!(differ);
        assert_ne!(
            record.twin.peak_base_excursion_m,
            record.live.peak_base_excursion_m
        );
    }
}
