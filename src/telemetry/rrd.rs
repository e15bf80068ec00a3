//! Headless runs to `.rrd` files: the same entities and logger as the live stream, at the full
//! sample rate, without the twin baseline and loop jitter (only the live server has those).

use super::logger::{Logger, LoggerOptions};
use super::sink::rec_builder;
use crate::closed_loop::{Sample, TICKS_PER_SECOND};
use crate::control::Trajectory;
use crate::experiment::Experiment;
use crate::live::{Batch, Event, LiveSample};

/// Writes a headless run to an .rrd file.
pub struct RrdWriter {
    logger: Logger,
    batch: Batch,
}

impl RrdWriter {
    /// Creates the file for the run `e`.
    pub fn create(path: &std::path::Path, e: &Experiment) -> anyhow::Result<Self> {
        let rec = rec_builder().save(path)?;
        let plant = e.settings.loop_config().plant;
        let links = [plant.l1, plant.l2];
        let mut logger = Logger::new(rec, LoggerOptions::file(false, links));
        logger.gains = e.settings.gains();
        let g = logger.gains;
        logger.log_gains(0.0, &g)?;
        let traj = Trajectory::of_kind(e.trajectory, links);
        let duration = traj.duration();
        // The headless run is one motion from t = 0.
        let start = Event::MotionStart {
            motion: e.trajectory,
            seq: 0,
            t: 0.0,
            duration,
            from: traj.eval(0.0).q,
            hold: traj.eval(duration).q,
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
        self.batch
            .samples
            .push(LiveSample::new(s.tick, s, None, 0.0));
        if self.batch.samples.len() as u64 >= TICKS_PER_SECOND {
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
        self.logger.close("recording")
    }
}
