//! The arm on its moving base as Rerun 2D geometry (top view, y up): base box, spring, links,
//! joints, tip trail and desired path, logged at a chosen rate (25 Hz in files, fewer live). Link lengths come from the plant
//! parameters and the kinematics from `control`; nothing here knows a number of its own.

use std::collections::VecDeque;

use rerun::RecordingStream;

use super::style::{LIVE, TIMELINE};
use crate::closed_loop::{DT, TICKS_PER_SECOND};
use crate::control::{CIRCLE_CENTRE, CIRCLE_RADIUS, forward_kinematics};
use crate::live::LiveSample;

/// Where the spring is anchored along y [m] (drawing only).
const WALL_Y: f64 = -0.30;
/// Half sizes of the base box [m] (drawing only).
const BASE_HALF: [f32; 2] = [0.06, 0.035];

/// Rerun's 2D views put +y down; the scene is drawn with y up (negated), like the dashboard.
fn f(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, -p[1] as f32]
}

/// Per-stream scene state: link lengths, the tip trail, the desired path of the motion.
pub struct Scene {
    links: [f64; 2],
    every: u64,
    trail: VecDeque<[f32; 2]>,
    desired: Vec<[f32; 2]>,
}

impl Scene {
    /// A scene for an arm with link lengths `links` [m], drawn `hz` times per second.
    pub fn new(links: [f64; 2], hz: u64) -> Self {
        Self {
            links,
            every: (TICKS_PER_SECOND / hz.clamp(1, TICKS_PER_SECOND)).max(1),
            trail: VecDeque::with_capacity(128),
            desired: Vec::new(),
        }
    }

    /// Forgets the desired path (a new motion starts).
    pub fn new_motion(&mut self) {
        self.desired.clear();
    }

    /// Forgets the trail and the desired path (reset).
    pub fn clear(&mut self) {
        self.desired.clear();
        self.trail.clear();
    }

    /// The parts that do not move: the spring's wall and the reference circle.
    pub fn log_static(rec: &RecordingStream) -> rerun::RecordingStreamResult<()> {
        rec.log_static(
            "scene/wall",
            &rerun::LineStrips2D::new([[f([-0.12, WALL_Y]), f([0.12, WALL_Y])]])
                .with_colors([[90u8, 90, 90]])
                .with_radii([0.006_f32]),
        )?;
        let circle: Vec<[f32; 2]> = (0..=128)
            .map(|i| {
                let a = i as f64 / 128.0 * std::f64::consts::TAU;
                f([
                    CIRCLE_CENTRE[0] + CIRCLE_RADIUS * a.cos(),
                    CIRCLE_CENTRE[1] + CIRCLE_RADIUS * a.sin(),
                ])
            })
            .collect();
        rec.log_static(
            "scene/reference_circle",
            &rerun::LineStrips2D::new([circle])
                .with_colors([[200u8, 200, 230]])
                .with_radii([0.002_f32]),
        )
    }

    /// Logs the geometry of the samples that fall on the scene's grid; returns the last one's seq.
    pub fn log(
        &mut self,
        rec: &RecordingStream,
        samples: &[LiveSample],
    ) -> rerun::RecordingStreamResult<Option<u64>> {
        let mut last = None;
        let every = self.every;
        for s in samples.iter().filter(|s| s.seq.is_multiple_of(every)) {
            self.frame(rec, s)?;
            last = Some(s.seq);
        }
        Ok(last)
    }

    fn frame(&mut self, rec: &RecordingStream, s: &LiveSample) -> rerun::RecordingStreamResult<()> {
        let y = s.y_b;
        let base = [0.0, y];
        let shift = |p: [f64; 2]| [p[0], p[1] + y];
        let elbow = shift(forward_kinematics(s.q, [self.links[0], 0.0]));
        let tip = s.tip;
        let desired_tip = forward_kinematics(s.q_d, self.links);
        if self.trail.len() == self.trail.capacity() {
            self.trail.pop_front();
        }
        self.trail.push_back(f(tip));
        if self.desired.len() < 2000 && self.desired.last() != Some(&f(desired_tip)) {
            self.desired.push(f(desired_tip));
        }
        rec.set_duration_secs(TIMELINE, s.seq as f64 * DT);
        rec.log(
            "scene/base",
            &rerun::Boxes2D::from_centers_and_half_sizes([f(base)], [BASE_HALF])
                .with_colors([[70u8, 70, 70]])
                .with_labels([format!("base y_b = {:+.2} mm", y * 1e3)]),
        )?;
        let spring: Vec<[f32; 2]> = (0..=12)
            .map(|i| {
                let frac = i as f64 / 12.0;
                let yy = WALL_Y + frac * (y - f64::from(BASE_HALF[1]) - WALL_Y);
                let xx = match i {
                    0 | 12 => 0.0,
                    _ if i % 2 == 0 => 0.03,
                    _ => -0.03,
                };
                f([xx, yy])
            })
            .collect();
        rec.log(
            "scene/spring",
            &rerun::LineStrips2D::new([spring])
                .with_colors([[120u8, 120, 120]])
                .with_radii([0.003_f32]),
        )?;
        rec.log(
            "scene/arm",
            &rerun::LineStrips2D::new([[f(base), f(elbow), f(tip)]])
                .with_colors([LIVE])
                .with_radii([0.01_f32]),
        )?;
        rec.log(
            "scene/joints",
            &rerun::Points2D::new([f(base), f(elbow), f(tip)])
                .with_radii([0.014_f32])
                .with_colors([[40u8, 40, 40]]),
        )?;
        rec.log(
            "scene/tip_trail",
            &rerun::LineStrips2D::new([self.trail.iter().copied().collect::<Vec<_>>()])
                .with_colors([[220u8, 140, 100]])
                .with_radii([0.003_f32]),
        )?;
        if self.desired.len() >= 2 {
            rec.log(
                "scene/desired_path",
                &rerun::LineStrips2D::new([self.desired.clone()])
                    .with_colors([[60u8, 120, 220]])
                    .with_radii([0.002_f32]),
            )?;
        }
        Ok(())
    }
}
