//! The settings hand-off from the HTTP handlers to the loop thread: a triple buffer, which the
//! loop reads wait-free (it can never wait for a handler, whatever the handler does), and the
//! handlers' writer behind a mutex that only handlers take. Validation runs on a copy before
//! the mutex is taken; under it a handler only compares and stores (last value wins). The
//! loop configuration is built on the handlers' side too (the scheduled law's Kbd table needs
//! the analysis, which allocates; the LQG laws' designs for every posture the loop can hold
//! take two Riccati solves each), so the loop only copies it.

use std::sync::{Arc, Mutex};

use crate::closed_loop::LoopConfig;
use crate::settings::{Settings, SettingsError, SettingsPatch};

/// The hold posture at start and after a reset: the start of the paper's cubic [rad].
pub const HOME: [f64; 2] = [0.0, 0.0];

/// Where the live loop designs its fallback shaper left to the analysis: (1, 1) [rad], the
/// outbound cubic's end; each motion's own is designed where it ends (`hold_shapers`), as the
/// headless runs do.
pub const SHAPER_POSTURE: [f64; 2] = [1.0, 1.0];

/// What the loop is handed: the settings and their loop configuration, designed off the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Handed {
    /// The settings.
    pub settings: Settings,
    /// `analysis::schedule::loop_config(&settings)`, with the LQG designs for every posture
    /// the loop can hold from [`HOME`] (`closed_loop::complete_designs`).
    pub config: LoopConfig,
}

impl Handed {
    /// Builds the loop configuration of `settings` (allocates: never on the loop thread).
    /// A shaper whose ω_d or ζ is left to the analysis is designed for the nominal plant's
    /// base mode at [`SHAPER_POSTURE`] (the live loop hands one configuration to every motion).
    /// The LQG laws' designs are made here for every posture the loop can hold, so neither a
    /// motion start nor a reset designs on the loop thread.
    pub fn of(settings: Settings) -> Self {
        let mut config = crate::analysis::schedule::loop_config(&settings);
        crate::closed_loop::complete_designs(&mut config, HOME);
        if settings.shaper_needs_mode() {
            let mode = crate::analysis::shaper_mode(&settings, SHAPER_POSTURE);
            config.shaper = settings.shaper_design(mode);
            // Each motion's shaper from the base mode where it ends, as the headless runs do.
            let l = [config.plant.l1, config.plant.l2];
            let (holds, n) = crate::closed_loop::reachable_holds(HOME, l);
            for (slot, &q) in config.hold_shapers.iter_mut().zip(&holds[..n]) {
                let mode = crate::analysis::shaper_mode(&settings, q);
                *slot = Some((q, settings.shaper_design(mode)));
            }
        }
        Self { settings, config }
    }
}

/// The handlers' side.
pub struct SettingsIn {
    inner: Mutex<(triple_buffer::Input<Handed>, Settings)>,
}

/// The loop's side: [`triple_buffer::Output::update`] tells whether new settings arrived.
pub type SettingsOut = triple_buffer::Output<Handed>;

/// A hand-off starting at `initial`.
pub fn channel(initial: Settings) -> (SettingsIn, SettingsOut) {
    let (input, output) = triple_buffer::triple_buffer(&Handed::of(initial));
    (
        SettingsIn {
            inner: Mutex::new((input, initial)),
        },
        output,
    )
}

impl SettingsIn {
    /// The settings the loop has been handed last.
    pub fn get(&self) -> Settings {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).1
    }

    /// [`change`](Self::change) on tokio's blocking pool, for the async handlers: building the
    /// loop configuration can take about a second (the scheduled law's Kbd table, in a debug
    /// build), which must not stall an async worker. Returns once the result is published,
    /// so a PATCH answered is applied (a panic in the build is resumed in the caller).
    pub async fn change_blocking(
        self: &Arc<Self>,
        patch: &SettingsPatch,
    ) -> Result<(Settings, Settings), SettingsError> {
        let (me, patch) = (self.clone(), patch.clone());
        match tokio::task::spawn_blocking(move || me.change(&patch)).await {
            Ok(r) => r,
            Err(e) => match e.try_into_panic() {
                Ok(p) => std::panic::resume_unwind(p),
                Err(e) => panic!("the settings task was cancelled: {e}"),
            },
        }
    }

    /// Applies `patch` (validated on a copy) and publishes the result; returns (before, after).
    /// If another handler changed the settings in between, the patch is applied again to
    /// theirs, so no change is lost.
    pub fn change(&self, patch: &SettingsPatch) -> Result<(Settings, Settings), SettingsError> {
        loop {
            let base = self.get();
            let next = base.patched(patch)?;
            let handed = Handed::of(next);
            let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            if g.1 != base {
                continue;
            }
            if next != base {
                g.0.write(handed);
                g.1 = next;
            }
            return Ok((base, next));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shaper_left_to_the_analysis_is_designed_for_the_live_loop() {
        use crate::control::ShaperKind;
        let off = Handed::of(Settings::default());
        let zv = Settings {
            shaper: ShaperKind::Zv,
            ..Settings::default()
        };
        let handed = Handed::of(zv);
        assert!(zv.shaper_needs_mode());
        // Without the analysis's mode `loop_config` would not shape; the hand-off does.
        assert_eq!(zv.loop_config().shaper, off.config.shaper);
        assert_ne!(handed.config.shaper, off.config.shaper);
        let mode = crate::analysis::shaper_mode(&zv, SHAPER_POSTURE);
        assert_eq!(handed.config.shaper, zv.shaper_design(mode));
        // Each motion is shaped for the base mode where it ends: the cubic back to (0, 0)
        // with (0, 0)'s mode, which differs from (1, 1)'s.
        let at_00 = zv.shaper_design(crate::analysis::shaper_mode(&zv, HOME));
        assert_ne!(at_00, handed.config.shaper);
        let mut cl = crate::closed_loop::ClosedLoop::holding(handed.config, [1.0, 1.0]);
        assert_eq!(
            cl.start_motion(crate::control::TrajectoryKind::Cubic)
                .shaper,
            at_00
        );
        let mut cl = crate::closed_loop::ClosedLoop::holding(handed.config, HOME);
        assert_eq!(
            cl.start_motion(crate::control::TrajectoryKind::Cubic)
                .shaper,
            handed.config.shaper
        );
    }
    use serde_json::json;

    #[tokio::test(flavor = "current_thread")]
    async fn a_slow_configuration_is_built_off_the_async_worker() {
        use std::sync::atomic::{AtomicU64, Ordering};
        let (tx, mut rx) = channel(Settings::default());
        let tx = Arc::new(tx);
        // The only async worker keeps ticking while the scheduled law's table is built.
        let ticks = Arc::new(AtomicU64::new(0));
        let t = ticks.clone();
        let ticker = tokio::spawn(async move {
            loop {
                tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                t.fetch_add(1, Ordering::Relaxed);
            }
        });
        // A margin no other test uses, so the table is not cached.
        let p =
            SettingsPatch::from_json(&json!({"law": "scheduled", "schedule_margin": 0.237}), None)
                .unwrap();
        let t0 = std::time::Instant::now();
        let (_, after) = tx.change_blocking(&p).await.unwrap();
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let n = ticks.load(Ordering::Relaxed);
        ticker.abort();
        eprintln!("scheduled table built in {ms:.0} ms; the worker ticked {n} times");
        // Answered only once published.
        assert!(rx.update());
        assert_eq!(rx.peek_output_buffer().settings, after);
        assert!(rx.peek_output_buffer().config.schedule.is_some());
        // Blocking the worker would leave it at 0 ticks.
        assert!(
            ms < 20.0 || n as f64 >= 0.3 * ms / 5.0,
            "{n} ticks in {ms} ms"
        );
    }

    #[test]
    fn the_lqg_designs_are_handed_over_complete() {
        use crate::closed_loop::{ClosedLoop, complete_designs};
        use crate::control::Law;
        for law in [Law::Lqg, Law::LqrIdeal] {
            let mut s = Settings::default();
            s.controller.law = law;
            let t0 = std::time::Instant::now();
            let handed = Handed::of(s);
            eprintln!("{law:?}: Handed::of in {:?}", t0.elapsed());
            let mut config = handed.config;
            assert_eq!(config.lqg.len(), 3, "(0,0), (1,1), the circle's end");
            assert_eq!(
                complete_designs(&mut config, HOME),
                0,
                "nothing left to design"
            );
            // The loop thread's constructions (start, reset, fault) copy it.
            let cl = ClosedLoop::holding(handed.config, HOME);
            assert_eq!(cl.config().lqg, handed.config.lqg);
        }
        assert!(Handed::of(Settings::default()).config.lqg.is_empty());
    }

    #[test]
    fn the_loop_sees_the_last_value_once() {
        let (tx, mut rx) = channel(Settings::default());
        assert!(!rx.update());
        for kbd in [10, 20, 30] {
            let p = SettingsPatch::from_json(&json!({ "kbd": kbd }), None).unwrap();
            tx.change(&p).unwrap();
        }
        assert!(rx.update());
        assert_eq!(rx.peek_output_buffer().settings.gains.kbd, 30.0);
        assert!(!rx.update());
        let bad = SettingsPatch::from_json(&json!({"kbd": -1}), None).unwrap();
        assert!(tx.change(&bad).is_err());
        assert!(!rx.update(), "a rejected patch publishes nothing");
        assert_eq!(tx.get().gains.kbd, 30.0);
    }
}
