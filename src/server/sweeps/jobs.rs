//! Sweep, tune and compare jobs: the table of jobs the server holds (one running, at most
//! [`MAX_QUEUED`] waiting, the last [`KEEP_FINISHED`] finished ones kept), their progress on
//! the stream, and their record in the run notebook: a row from the moment a job is accepted
//! (its id is the row's, so ids never repeat across restarts), its state and progress as it
//! goes; a job the last server left unfinished reads `interrupted`. The worker thread that
//! runs them one at a time on a pool below the loop's priority (`SCHED_IDLE`, else nice 19;
//! `cores − 1` threads by default) is `worker.rs`'s. The 500 Hz loop never touches any of it.

pub(crate) mod worker;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;

use serde_json::Value;

use super::wire::{JobStatus, Progress, SweepJobBody, SweepListItem, SweepProgress, SweepResult};
use crate::notebook::jobs::{JobProgress, JobRow};
use crate::server::protocol::StreamMsg;
use crate::server::realtime::frames::Frame;
use crate::server::runs::notebook::Notebook;
use crate::study::compare::CompareResult;
use crate::study::job::{JobKind, JobSpec};
use crate::study::stability::KbdLimit;
use crate::study::summary::Summary;
use crate::study::tune::TuneResult;

/// Jobs that may wait behind the running one; more get 429.
pub const MAX_QUEUED: usize = 4;
/// Finished jobs kept in memory (oldest forgotten first; the notebook keeps them all).
pub const KEEP_FINISHED: usize = 8;
/// Least time between two progress messages of one job.
pub const PROGRESS_EVERY: Duration = Duration::from_millis(250);

/// The default size of the job pool: every core but one (the loop's), at least one.
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get().saturating_sub(1))
        .unwrap_or(1)
        .max(1)
}

/// What a job has done so far.
#[derive(Debug, Default)]
struct JobState {
    status: Option<JobStatus>,
    done: usize,
    total: usize,
    started: Option<Instant>,
    finished: Option<Instant>,
    results: Vec<SweepResult>,
    summary: Option<Summary>,
    tune: Option<TuneResult>,
    compare: Option<CompareResult>,
    error: Option<String>,
    notebook_id: Option<i64>,
    /// Why the study could not be recorded.
    notebook_error: Option<String>,
    /// A write of the job's row failed already (logged once, not at every progress step).
    save_failed: bool,
    /// The linear Kbd limit for the base at the motion's end posture (computed when the job
    /// starts, on the job's thread).
    kbd_limit: Option<KbdLimit>,
}

/// One job.
pub struct Job {
    /// Its id: its notebook row's (from 1, never repeated), or from 1 per server without one.
    pub id: u64,
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// What it runs; `None` for a job read back from the notebook (interrupted, never run
    /// again).
    spec: Option<JobSpec>,
    /// The normalised request, serialised once.
    request: Value,
    /// When it was posted (RFC 3339).
    pub created_at: String,
    cancel: AtomicBool,
    state: Mutex<JobState>,
}

impl JobState {
    fn progress(&self) -> Progress {
        Progress {
            done: self.done,
            total: self.total,
        }
    }

    fn status(&self) -> JobStatus {
        self.status.unwrap_or(JobStatus::Queued)
    }
}

impl Job {
    fn state(&self) -> MutexGuard<'_, JobState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn status(&self) -> JobStatus {
        self.state().status()
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// The job's answer, with the results from `since` on.
    pub fn body(&self, since: usize) -> SweepJobBody {
        let s = self.state();
        let from = since.min(s.results.len());
        SweepJobBody {
            id: self.id,
            kind: self.kind,
            status: s.status(),
            progress: s.progress(),
            created_at: self.created_at.clone(),
            elapsed_s: s.started.map(|t0| {
                s.finished
                    .unwrap_or_else(Instant::now)
                    .duration_since(t0)
                    .as_secs_f64()
            }),
            request: self.request.clone(),
            kbd_limit: s.kbd_limit,
            results_from: from,
            results: s.results[from..].to_vec(),
            summary: s.summary.clone(),
            tune: s.tune.clone(),
            compare: s.compare.clone(),
            error: s.error.clone(),
            notebook_id: s.notebook_id,
            notebook_error: s.notebook_error.clone(),
        }
    }

    /// The job's answer from `since` on without its results, and the range of results it
    /// lists (read in slices with [`Job::with_results`]: they are only ever appended to).
    pub fn head(&self, since: usize) -> (SweepJobBody, std::ops::Range<usize>) {
        let mut body = self.body(usize::MAX);
        let end = body.results_from;
        body.results_from = since.min(end);
        let range = body.results_from..end;
        (body, range)
    }

    /// `f` of the results in `range` (under the job's lock: keep it short).
    pub fn with_results<R>(
        &self,
        range: std::ops::Range<usize>,
        f: impl FnOnce(&[SweepResult]) -> R,
    ) -> R {
        f(&self.state().results[range])
    }

    /// What the notebook's row holds of it.
    fn row(&self) -> (JobStatus, JobProgress) {
        let s = self.state();
        (
            s.status(),
            JobProgress {
                done: s.done,
                total: s.total,
                results: s.results.len(),
                error: s.error.clone(),
                study_id: s.notebook_id,
                study_error: s.notebook_error.clone(),
            },
        )
    }

    /// A job of the last server's, read back from its row.
    fn restored(row: JobRow) -> Option<Self> {
        let kind = JobKind::named(&row.kind)?;
        let status = JobStatus::named(&row.status)?;
        let p = row.progress;
        Some(Self {
            id: u64::try_from(row.id).ok()?,
            kind,
            spec: None,
            request: row.request,
            created_at: row.created_at,
            cancel: AtomicBool::new(true),
            state: Mutex::new(JobState {
                status: Some(status),
                done: p.done,
                total: p.total,
                error: p.error,
                notebook_id: p.study_id,
                notebook_error: p.study_error,
                ..Default::default()
            }),
        })
    }

    fn list_item(&self) -> SweepListItem {
        let s = self.state();
        SweepListItem {
            id: self.id,
            kind: self.kind,
            status: s.status(),
            progress: s.progress(),
            created_at: self.created_at.clone(),
        }
    }

    fn progress_msg(&self) -> StreamMsg {
        let s = self.state();
        StreamMsg::Sweep(SweepProgress {
            id: self.id,
            kind: self.kind,
            status: s.status(),
            progress: s.progress(),
            results: s.results.len(),
        })
    }
}

/// Why a job was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    /// [`MAX_QUEUED`] jobs already wait.
    QueueFull,
    /// The server is stopping.
    Stopping,
    /// The notebook could not store the job's row (logged): a job it cannot keep is not
    /// accepted.
    Notebook,
}

/// What an unfinished job's `error` says once the server has stopped under it.
const INTERRUPTED: &str = "interrupted: the server stopped before the job finished";

#[derive(Default)]
struct Table {
    /// Every job held, oldest first.
    jobs: VecDeque<Arc<Job>>,
    /// Ids waiting to run, in order.
    queue: VecDeque<u64>,
    stopping: bool,
}

/// The jobs and the worker's wake-up.
pub struct Jobs {
    table: Mutex<Table>,
    wake: Condvar,
    next_id: AtomicU64,
    /// Threads of the job pool.
    pub threads: usize,
    frames: broadcast::Sender<Frame>,
    notebook: Option<Arc<Notebook>>,
}

impl Jobs {
    /// The job table; [`Jobs::start_worker`] starts running what is posted. With a notebook,
    /// the jobs the last server left queued or running are marked `interrupted` there, and
    /// the newest [`KEEP_FINISHED`] interrupted jobs are held, so `GET /api/sweeps` shows them.
    pub fn new(
        threads: usize,
        frames: broadcast::Sender<Frame>,
        notebook: Option<Arc<Notebook>>,
    ) -> Arc<Self> {
        let mut table = Table::default();
        if let Some(nb) = &notebook {
            match nb.interrupted_jobs(KEEP_FINISHED) {
                Ok(rows) => {
                    if !rows.is_empty() {
                        tracing::info!(
                            "sweep jobs: {} job(s) of earlier servers were left unfinished; \
                             they read `interrupted`",
                            rows.len()
                        );
                    }
                    // Oldest first, as the table holds them.
                    let held = rows.into_iter().rev().filter_map(Job::restored);
                    table.jobs.extend(held.map(Arc::new));
                }
                Err(e) => tracing::warn!("sweep jobs: could not read the last server's jobs: {e}"),
            }
        }
        Arc::new(Self {
            table: Mutex::new(table),
            wake: Condvar::new(),
            next_id: AtomicU64::new(1),
            threads: threads.max(1),
            frames,
            notebook,
        })
    }

    fn table(&self) -> MutexGuard<'_, Table> {
        self.table.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues a job; the worker takes it when the running one is done.
    pub fn submit(&self, spec: JobSpec) -> Result<Arc<Job>, Refused> {
        let mut t = self.table();
        if t.stopping {
            return Err(Refused::Stopping);
        }
        if t.queue.len() >= MAX_QUEUED {
            return Err(Refused::QueueFull);
        }
        let total = spec.total();
        let created_at = crate::notebook::record::now_rfc3339();
        let request = json(&spec.request);
        let kind = spec.kind();
        // The row first: its id is the job's, and a job the notebook cannot keep is refused.
        let id = match &self.notebook {
            Some(nb) => nb
                .new_job(
                    &created_at,
                    kind.name(),
                    JobStatus::Queued.name(),
                    total,
                    &request,
                )
                .map_err(|e| {
                    tracing::warn!("sweep jobs: the run notebook could not store a job: {e}");
                    Refused::Notebook
                })
                .and_then(|id| u64::try_from(id).map_err(|_| Refused::Notebook))?,
            None => self.next_id.fetch_add(1, Ordering::Relaxed),
        };
        let job = Arc::new(Job {
            id,
            kind,
            spec: Some(spec),
            request,
            created_at,
            cancel: AtomicBool::new(false),
            state: Mutex::new(JobState {
                status: Some(JobStatus::Queued),
                total,
                ..Default::default()
            }),
        });
        t.queue.push_back(job.id);
        t.jobs.push_back(job.clone());
        trim(&mut t);
        drop(t);
        self.wake.notify_all();
        self.tell(&job);
        Ok(job)
    }

    /// The job `id`, if held.
    pub fn get(&self, id: u64) -> Option<Arc<Job>> {
        self.table().jobs.iter().find(|j| j.id == id).cloned()
    }

    /// Every job held, newest first.
    pub fn list(&self) -> Vec<SweepListItem> {
        self.table()
            .jobs
            .iter()
            .rev()
            .map(|j| j.list_item())
            .collect()
    }

    /// Cancels job `id` (queued: at once; running: within one lock-step batch). `None`: no
    /// such job.
    pub fn cancel(&self, id: u64) -> Option<Arc<Job>> {
        let mut t = self.table();
        let job = t.jobs.iter().find(|j| j.id == id).cloned()?;
        job.cancel.store(true, Ordering::Relaxed);
        if let Some(i) = t.queue.iter().position(|&q| q == id) {
            t.queue.remove(i);
            let mut s = job.state();
            s.status = Some(JobStatus::Cancelled);
            s.finished = Some(Instant::now());
            drop(s);
            drop(t);
            self.tell(&job);
        }
        Some(job)
    }

    /// Stops the worker: everything queued or running is stopped and reads `interrupted`
    /// (the running job within one lock-step batch, its row written by the worker; the
    /// queued ones' rows are marked at the next start, so stopping never waits for the disk).
    pub fn stop(&self) {
        let mut t = self.table();
        t.stopping = true;
        let ids: Vec<u64> = t.queue.drain(..).collect();
        for j in t.jobs.iter() {
            j.cancel.store(true, Ordering::Relaxed);
            if ids.contains(&j.id) {
                let mut s = j.state();
                s.status = Some(JobStatus::Interrupted);
                s.error = Some(INTERRUPTED.into());
            }
        }
        drop(t);
        self.wake.notify_all();
    }

    fn stopping(&self) -> bool {
        self.table().stopping
    }

    /// Announces the job on the stream only.
    fn announce(&self, job: &Job) {
        // Nobody listening is fine.
        let _ = self
            .frames
            .send(Frame::Text(job.progress_msg().to_text().into()));
    }

    /// Writes the job's row (blocking) and announces it: at every status change and with the
    /// throttled progress, so a restart finds what it had done.
    fn tell(&self, job: &Job) {
        self.save(job);
        self.announce(job);
    }

    fn save(&self, job: &Job) {
        let Some(nb) = &self.notebook else {
            return;
        };
        let (status, progress) = job.row();
        let Ok(id) = i64::try_from(job.id) else {
            return;
        };
        if let Err(e) = nb.save_job(id, status.name(), &progress) {
            let mut s = job.state();
            if !s.save_failed {
                s.save_failed = true;
                tracing::warn!("sweep jobs: could not write job {}'s row: {e}", job.id);
            }
        }
    }
}

fn json<T: serde::Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// Forgets the oldest finished jobs beyond [`KEEP_FINISHED`] (queued and running ones stay).
fn trim(t: &mut Table) {
    while t.jobs.iter().filter(|j| j.status().is_final()).count() > KEEP_FINISHED {
        if let Some(i) = t.jobs.iter().position(|j| j.status().is_final()) {
            t.jobs.remove(i);
        }
    }
}
