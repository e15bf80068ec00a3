//! The simulated Kbd edge of each dashboard motion, kept current for the page: after a
//! settings change (Kbd aside: the edges do not depend on it) a thread below the loop's priority
//! scans each motion of the dashboard's cycle with `study::edge` and pushes the result on the
//! stream as `{"type": "edges", …}`; the next change cancels a scan still running.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::experiment::Experiment;
use crate::server::analysis::wire::EdgesMsg;
use crate::server::realtime::frames::Frame;
use crate::server::realtime::handoff::SettingsIn;
use crate::server::realtime::hub::Hub;
use crate::server::stream::wire::StreamMsg;
use crate::server::sweeps::jobs::worker;
use crate::settings::Settings;
use crate::study::edge;
use crate::study::motion::MotionSet;

/// How often the watcher looks for a settings change.
const POLL: Duration = Duration::from_millis(200);

/// The latest edges message, for clients that connect after it was pushed.
#[derive(Default)]
pub struct EdgeWatch {
    latest: Mutex<Option<EdgesMsg>>,
}

impl EdgeWatch {
    /// The latest message, if any.
    pub fn latest(&self) -> Option<EdgesMsg> {
        self.latest
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn publish(&self, hub: &Hub, msg: EdgesMsg) {
        let text = StreamMsg::Edges(msg.clone()).to_text();
        *self.latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(msg);
        let _ = hub.frames.send(Frame::Text(text.into()));
    }
}

/// The settings the edges depend on: all but Kbd (and whether damping is on).
fn key(s: &Settings) -> Settings {
    let mut k = *s;
    k.gains.kbd = 0.0;
    k.gains.damping = true;
    k
}

/// Starts the watcher thread (`threads` scan threads, below the loop's priority); it ends
/// when `stop` returns true.
pub fn start(
    settings: Arc<SettingsIn>,
    hub: Arc<Hub>,
    threads: usize,
    stop: impl Fn() -> bool + Send + Sync + 'static,
) -> std::io::Result<Arc<EdgeWatch>> {
    let watch = Arc::new(EdgeWatch::default());
    let pool = worker::pool_below_the_loop(threads, "edges")?;
    let w = watch.clone();
    std::thread::Builder::new()
        .name("edges".into())
        .spawn(move || {
            worker::below_the_loop();
            let mut done: Option<Settings> = None;
            while !stop() {
                std::thread::sleep(POLL);
                let now = key(&settings.get());
                if done == Some(now) {
                    continue;
                }
                let previous = w.latest().and_then(|m| m.edges);
                w.publish(
                    &hub,
                    EdgesMsg {
                        computing: true,
                        edges: previous,
                    },
                );
                let base = Experiment {
                    settings: now,
                    ..Default::default()
                };
                let cancelled = || stop() || key(&settings.get()) != now;
                let set = MotionSet::default();
                if let Some(edges) = pool.install(|| edge::edges(&base, &set, &cancelled)) {
                    done = Some(now);
                    w.publish(
                        &hub,
                        EdgesMsg {
                            computing: false,
                            edges: Some(edges),
                        },
                    );
                }
            }
        })?;
    Ok(watch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_message_golden() {
        let msg = StreamMsg::Edges(EdgesMsg {
            computing: true,
            edges: None,
        });
        assert_eq!(
            serde_json::to_value(&msg).unwrap(),
            serde_json::json!({"type": "edges", "computing": true, "edges": null})
        );
    }

    #[test]
    fn the_key_leaves_out_kbd_only() {
        let mut a = Settings::default();
        let b = a;
        a.gains.kbd = 77.0;
        assert_eq!(key(&a), key(&b));
        a.gains.kp[0] = 20.0;
        assert_ne!(key(&a), key(&b));
    }
}
