//! The run notebook in the server: the database thread that writes finished runs (fed by a
//! bounded queue from the hub, so a slow disk costs queued runs, never a tick), the
//! connection the `/api/runs` handlers use off the async workers, the sweep-job worker's
//! connection (job rows, studies), and the status they all report (`GET /api/runs`,
//! `GET /api/notebook`, the stream's `notebook` message). A write that fails later (full
//! disk, file made read-only) is counted, logged and announced; the loop keeps running.

use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::{Semaphore, broadcast};

use crate::live::Batch;
use crate::notebook::jobs::{JobProgress, JobRow};
use crate::notebook::recorder::Recorder;
use crate::notebook::{RunRecord, Store, StoreError, StudyRecord, Trace};
use crate::server::realtime::frames::Frame;
use crate::server::runs::wire::{NotebookEvent, NotebookMsg, NotebookStatus};
use crate::server::stream::wire::StreamMsg;
use crate::settings::Settings;

/// Finished runs the database thread may be behind by; more are dropped and counted.
pub const RECORD_QUEUE: usize = 16;
/// Longest a `/api/runs` request waits for the handlers' connection.
pub const READ_WAIT: Duration = Duration::from_secs(5);

/// What the handlers share: their own connection and the status.
pub struct Notebook {
    store: Arc<Mutex<Store>>,
    /// One request at a time on the handlers' connection (SQLite serialises anyway); the
    /// others wait at most [`READ_WAIT`] without holding a blocking thread.
    permit: Semaphore,
    /// The sweep-job worker's connection (job rows and studies), so a job's writes never
    /// wait behind a handler's read.
    jobs: Mutex<Store>,
    status: Mutex<NotebookStatus>,
    frames: broadcast::Sender<Frame>,
}

impl Notebook {
    /// The status now.
    pub fn status(&self) -> NotebookStatus {
        self.status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn update(&self, event: NotebookEvent, id: Option<i64>, error: Option<String>) {
        let status = {
            let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
            match event {
                NotebookEvent::Recorded => {
                    s.recorded += 1;
                    s.last_error = None;
                }
                NotebookEvent::Failed => {
                    s.failed += 1;
                    s.last_error = error.clone();
                }
                NotebookEvent::Dropped => s.dropped += 1,
                NotebookEvent::Skipped => s.skipped += 1,
                NotebookEvent::StudyRecorded => {
                    s.studies_recorded += 1;
                    s.last_error = None;
                }
                NotebookEvent::StudyFailed => {
                    s.studies_failed += 1;
                    s.last_error = error.clone();
                }
            }
            s.clone()
        };
        let msg = StreamMsg::Notebook(NotebookMsg {
            event,
            id,
            error,
            status,
        });
        // Nobody listening is fine.
        let _ = self.frames.send(Frame::Text(msg.to_text().into()));
    }

    /// Runs `f` on the handlers' connection on a blocking thread. `None`: the connection was
    /// busy for [`READ_WAIT`].
    pub async fn with_store<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Option<Result<T, StoreError>> {
        let _permit = tokio::time::timeout(READ_WAIT, self.permit.acquire())
            .await
            .ok()?
            .ok()?;
        let store = self.store.clone();
        let r = tokio::task::spawn_blocking(move || {
            let mut s = store.lock().unwrap_or_else(|e| e.into_inner());
            f(&mut s)
        })
        .await;
        Some(r.unwrap_or_else(|e| {
            Err(StoreError::Corrupt {
                id: 0,
                why: format!("notebook task failed: {e}"),
            })
        }))
    }
}

impl Notebook {
    fn jobs(&self) -> std::sync::MutexGuard<'_, Store> {
        self.jobs.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stores a finished study from a blocking thread (the sweep-job worker) in one
    /// transaction; counted and announced either way (`study_recorded`, `study_failed`), like
    /// a run's write.
    pub fn record_study(
        &self,
        record: &StudyRecord,
        results: &serde_json::Value,
    ) -> Result<i64, StoreError> {
        let r = self.jobs().insert_study(record, results);
        match &r {
            Ok(id) => self.update(NotebookEvent::StudyRecorded, Some(*id), None),
            Err(e) => {
                tracing::warn!("run notebook: could not record a study: {e}");
                self.update(NotebookEvent::StudyFailed, None, Some(e.to_string()));
            }
        }
        r
    }

    /// A job just accepted, as a row (blocking: call it off the async workers); its id.
    pub fn new_job(
        &self,
        created_at: &str,
        kind: &str,
        status: &str,
        total: usize,
        request: &serde_json::Value,
    ) -> Result<i64, StoreError> {
        self.jobs()
            .insert_job(created_at, kind, status, total, request)
    }

    /// Writes a job's state and progress (blocking).
    pub fn save_job(&self, id: i64, status: &str, p: &JobProgress) -> Result<(), StoreError> {
        self.jobs().update_job(id, status, p)
    }

    /// At start: the jobs the last server left queued or running marked `interrupted`; the
    /// newest `limit` interrupted jobs, newest first.
    pub fn interrupted_jobs(&self, limit: usize) -> Result<Vec<JobRow>, StoreError> {
        self.jobs().interrupt_jobs(limit)
    }
}

/// The hub's side: the recorder and the queue to the database thread.
pub struct RecordTap {
    recorder: Recorder,
    /// The recorder's skipped runs already counted in the status.
    skipped: u64,
    tx: SyncSender<(RunRecord, Trace)>,
    notebook: Arc<Notebook>,
}

impl RecordTap {
    /// Takes one drained batch (on the hub task); finished runs are queued, never waited for.
    pub fn batch(&mut self, batch: &Batch) {
        let (tx, nb) = (&self.tx, &self.notebook);
        self.recorder.batch(batch, &mut |r, t| queue(tx, nb, r, t));
        self.count_skipped();
    }

    fn count_skipped(&mut self) {
        while self.skipped < self.recorder.skipped() {
            self.skipped += 1;
            tracing::debug!("run notebook: a motion ended before its first report; not recorded");
            self.notebook.update(NotebookEvent::Skipped, None, None);
        }
    }

    /// The server is stopping: queue the run still going, if any.
    pub fn finish(&mut self) {
        let (tx, nb) = (&self.tx, &self.notebook);
        self.recorder.finish(&mut |r, t| queue(tx, nb, r, t));
        self.count_skipped();
    }
}

fn queue(tx: &SyncSender<(RunRecord, Trace)>, nb: &Notebook, r: RunRecord, t: Trace) {
    match tx.try_send((r, t)) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) => {
            tracing::warn!("run notebook: the database thread is behind; a run was dropped");
            nb.update(NotebookEvent::Dropped, None, None);
        }
        Err(TrySendError::Disconnected(_)) => {
            nb.update(
                NotebookEvent::Failed,
                None,
                Some("the notebook thread has stopped".into()),
            );
        }
    }
}

/// A started notebook: the handlers' handle, the hub's tap and the database thread.
pub struct Started {
    /// For the handlers.
    pub notebook: Arc<Notebook>,
    /// For the hub.
    pub tap: RecordTap,
    /// The database thread; it ends when the tap is dropped, after writing what was queued.
    pub thread: JoinHandle<()>,
}

/// Opens the notebook at `path` (a clear error if it cannot be written) and starts its
/// thread. `frames` carries the `notebook` messages to the stream clients.
pub fn start(
    path: &Path,
    settings: Settings,
    frames: broadcast::Sender<Frame>,
) -> Result<Started, StoreError> {
    let writer = Store::open(path)?;
    let reader = Store::open(path)?;
    let jobs = Store::open(path)?;
    let notebook = Arc::new(Notebook {
        store: Arc::new(Mutex::new(reader)),
        permit: Semaphore::new(1),
        jobs: Mutex::new(jobs),
        status: Mutex::new(NotebookStatus {
            path: path.display().to_string(),
            ..Default::default()
        }),
        frames,
    });
    let (tx, rx) = sync_channel(RECORD_QUEUE);
    let nb = notebook.clone();
    let thread = std::thread::Builder::new()
        .name("notebook".into())
        .spawn(move || write_runs(writer, rx, &nb))
        .map_err(|source| StoreError::Open {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(Started {
        tap: RecordTap {
            recorder: Recorder::new(settings),
            skipped: 0,
            tx,
            notebook: notebook.clone(),
        },
        notebook,
        thread,
    })
}

/// The database thread: one transaction per run.
fn write_runs(mut store: Store, rx: Receiver<(RunRecord, Trace)>, nb: &Notebook) {
    while let Ok((record, trace)) = rx.recv() {
        let t0 = Instant::now();
        match store.insert(&record, &trace) {
            Ok(id) => {
                tracing::debug!(
                    id,
                    rows = trace.rows.len(),
                    ms = t0.elapsed().as_secs_f64() * 1e3,
                    "run recorded"
                );
                nb.update(NotebookEvent::Recorded, Some(id), None);
            }
            Err(e) => {
                tracing::warn!("run notebook: could not record a run: {e}");
                nb.update(NotebookEvent::Failed, None, Some(e.to_string()));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::notebook::record::RunRecord;

    #[tokio::test]
    async fn a_write_that_fails_later_is_counted_and_announced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nb.sqlite");
        let (frames, mut rx) = broadcast::channel(16);
        let Started {
            notebook,
            tap,
            thread,
        } = start(&path, Settings::default(), frames).unwrap();
        tap.tx
            .send((RunRecord::example(), Trace::default()))
            .unwrap();
        drop(tap);
        thread.join().unwrap();
        assert_eq!(notebook.status().recorded, 1);
        let Frame::Text(t) = rx.recv().await.unwrap() else {
            panic!("text frame")
        };
        assert!(
            t.contains(r#""type":"notebook""#) && t.contains(r#""event":"recorded""#),
            "{t}"
        );
        // A full disk: a writer whose file may not grow (SQLite's own page limit).
        let w = Store::open(&path).unwrap();
        let pages: i64 = w
            .connection()
            .query_row("PRAGMA page_count", [], |r| r.get(0))
            .unwrap();
        w.connection()
            .pragma_update(None, "max_page_count", pages)
            .unwrap();
        let (tx, queued) = sync_channel(1);
        let big = Trace {
            rows: vec![[0.5; 11]; 3000],
        };
        tx.send((RunRecord::example(), big)).unwrap();
        drop(tx);
        write_runs(w, queued, &notebook);
        let st = notebook.status();
        assert_eq!((st.recorded, st.failed), (1, 1));
        assert!(st.last_error.as_deref().unwrap().contains("full"), "{st:?}");
        let Frame::Text(t) = rx.recv().await.unwrap() else {
            panic!("text frame")
        };
        assert!(t.contains(r#""event":"failed""#), "{t}");
        let page = notebook.with_store(|s| s.list(&Default::default())).await;
        assert_eq!(page.unwrap().unwrap().total, 1, "nothing half-written");
    }
}
