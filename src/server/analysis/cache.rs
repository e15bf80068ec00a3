//! The live stability analysis: the linear analysis of the current settings at the current
//! hold posture, recomputed on tokio's blocking pool (never the loop thread) when either
//! changes, cached for `GET /api/analysis` and pushed to stream clients as an `analysis`
//! message; and the admission of `POST /api/analysis` what-ifs (at most [`WHAT_IFS`] at once).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{Semaphore, watch};

use crate::analysis::{self, Locus, Request};
use crate::server::protocol::{AnalysisBody, StreamMsg};
use crate::server::realtime::frames::Frame;
use crate::server::realtime::handoff::SettingsIn;
use crate::server::realtime::hub::Hub;
use crate::settings::Settings;

/// How often the task looks for changed settings or a new hold posture.
pub const POLL: Duration = Duration::from_millis(50);
/// What-if analyses computed at once; more get 429.
pub const WHAT_IFS: usize = 2;

/// What the current analysis was computed for.
type Key = (Settings, [f64; 2]);

/// The cache and the what-if permits, shared by the task and the handlers.
pub struct Analyst {
    latest: Mutex<Option<(Key, Arc<AnalysisBody>)>>,
    /// Permits for `POST /api/analysis`.
    pub what_ifs: Semaphore,
}

impl Analyst {
    /// An empty cache.
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            latest: Mutex::new(None),
            what_ifs: Semaphore::new(WHAT_IFS),
        })
    }

    fn cached(&self, key: &Key) -> Option<Arc<AnalysisBody>> {
        let g = self.latest.lock().unwrap_or_else(|e| e.into_inner());
        g.as_ref().filter(|(k, _)| k == key).map(|(_, r)| r.clone())
    }

    fn store(&self, key: Key, report: Arc<AnalysisBody>) {
        *self.latest.lock().unwrap_or_else(|e| e.into_inner()) = Some((key, report));
    }

    /// The analysis of the settings and hold posture in force now: the cache, or a fresh
    /// computation if either changed since.
    pub async fn current(&self, settings: &SettingsIn, hub: &Hub) -> Arc<AnalysisBody> {
        let key = (settings.get(), hub.lock().hold);
        if let Some(r) = self.cached(&key) {
            return r;
        }
        let r = Arc::new(compute(key, live_request(key.1)).await);
        self.store(key, r.clone());
        r
    }
}

/// What the live analysis computes: the posture, both path minima and the automatic locus.
fn live_request(posture: [f64; 2]) -> Request {
    Request {
        posture,
        locus: Some(Locus::Auto),
        along_paths: true,
    }
}

/// Runs one analysis on the blocking pool.
pub async fn compute((settings, _): Key, request: Request) -> AnalysisBody {
    let job = move || AnalysisBody {
        analysis: analysis::analyze(&settings, &request),
        settings,
    };
    match tokio::task::spawn_blocking(job).await {
        Ok(r) => r,
        // The pool is shutting down or the job panicked (a bug): compute here rather than lie.
        Err(_) => job(),
    }
}

/// Watches the settings and the hold posture; after a change, recomputes, caches and pushes
/// the analysis. Ends when `stop` says so.
pub async fn run(
    analyst: Arc<Analyst>,
    settings: Arc<SettingsIn>,
    hub: Arc<Hub>,
    mut stop: watch::Receiver<bool>,
) {
    let mut tick = tokio::time::interval(POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut pushed: Option<Key> = None;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.changed() => return,
        }
        let key = (settings.get(), hub.lock().hold);
        if pushed == Some(key) {
            continue;
        }
        let report = analyst.current(&settings, &hub).await;
        pushed = Some(key);
        let msg = StreamMsg::Analysis(Box::new((*report).clone()));
        let _ = hub.frames.send(Frame::Text(msg.to_text().into()));
    }
}
