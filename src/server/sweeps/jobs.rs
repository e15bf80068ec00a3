//! Sweep, tune and compare jobs: the table of jobs the server holds (one running, at most
//! [`MAX_QUEUED`] waiting, the last [`KEEP_FINISHED`] finished ones kept), the worker thread
//! that runs them one at a time on a pool of its own below the loop's priority (`SCHED_IDLE`,
//! else nice 19; `cores − 1` threads by default), their progress on the stream, and their
//! record in the run notebook: a row from the moment a job is accepted (its id is the row's,
//! so ids never repeat across restarts), its state and progress as it goes, its study when it
//! is done; a job the last server left unfinished reads `interrupted`. The 500 Hz loop never
//! touches any of it.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::broadcast;

use serde_json::Value;

use super::wire::{JobStatus, Progress, SweepJobBody, SweepListItem, SweepProgress, SweepResult};
use crate::notebook::jobs::{JobProgress, JobRow};
use crate::notebook::{StudyRecord, StudySource};
use crate::server::protocol::StreamMsg;
use crate::server::realtime::frames::Frame;
use crate::server::runs::notebook::Notebook;
use crate::sim::LANES;
use crate::study::Point;
use crate::study::compare::{CompareResult, CompareSpec, compare_cancellable};
use crate::study::job::{JobKind, JobSpec, Work};
use crate::study::output::Row;
use crate::study::stability::KbdLimit;
use crate::study::summary::{Summary, summarize};
use crate::study::tune::{TuneResult, tune_cancellable};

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

    /// Starts the worker thread and its pool.
    pub fn start_worker(self: &Arc<Self>) -> std::io::Result<std::thread::JoinHandle<()>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(self.threads)
            .thread_name(|i| format!("sweep-{i}"))
            .start_handler(|_| below_the_loop())
            .build()
            .map_err(std::io::Error::other)?;
        let jobs = self.clone();
        std::thread::Builder::new()
            .name("sweep-jobs".into())
            .spawn(move || {
                below_the_loop();
                while let Some(job) = jobs.next() {
                    // A panic is a bug; it fails this job, not the worker or the jobs after it.
                    let run = std::panic::AssertUnwindSafe(|| jobs.execute(&job, &pool));
                    if let Err(e) = std::panic::catch_unwind(run) {
                        let why = e
                            .downcast_ref::<&str>()
                            .map(|s| s.to_string())
                            .or_else(|| e.downcast_ref::<String>().cloned())
                            .unwrap_or_else(|| "the job panicked".into());
                        tracing::error!("sweep job {} failed: {why}", job.id);
                        let mut s = job.state();
                        s.status = Some(JobStatus::Failed);
                        s.error = Some(format!("internal error: {why}"));
                        s.finished = Some(Instant::now());
                        drop(s);
                        jobs.tell(&job);
                    }
                }
            })
    }

    /// Waits for the next queued job; `None` once stopping. The worker asks as soon as a job
    /// ends, so finished jobs beyond the budget are forgotten when they finish, not only when
    /// a new job is posted.
    fn next(&self) -> Option<Arc<Job>> {
        let mut t = self.table();
        trim(&mut t);
        loop {
            if t.stopping {
                return None;
            }
            if let Some(id) = t.queue.pop_front() {
                let job = t.jobs.iter().find(|j| j.id == id).cloned();
                if let Some(j) = job {
                    let mut s = j.state();
                    s.status = Some(JobStatus::Running);
                    s.started = Some(Instant::now());
                    drop(s);
                    return Some(j);
                }
                continue;
            }
            t = self.wake.wait(t).unwrap_or_else(|e| e.into_inner());
        }
    }

    fn execute(&self, job: &Arc<Job>, pool: &rayon::ThreadPool) {
        // Only jobs posted to this server are queued; one read back has nothing to run.
        let Some(job_spec) = &job.spec else {
            return;
        };
        self.tell(job);
        // The linear analysis (tens of ms), here at the job's priority, not per request.
        job.state().kbd_limit = crate::study::stability::kbd_limit(&job_spec.base);
        let cancelled = || job.cancelled();
        let finished = match &job_spec.work {
            Work::Study(plan) => self.run_study(job, plan, pool, &cancelled),
            Work::Tune(spec) => {
                let base = job_spec.base;
                let r = pool.install(|| {
                    tune_cancellable(
                        &base,
                        spec,
                        |_, _, _, runs| {
                            job.state().done = runs;
                            self.tell(job);
                        },
                        &cancelled,
                    )
                });
                r.map(|t| {
                    let mut s = job.state();
                    s.done = t.evaluations;
                    s.total = t.evaluations;
                    s.tune = Some(t);
                })
            }
            Work::Compare(spec) => {
                match self.run_compare(job, &job_spec.base, spec, pool, &cancelled) {
                    Ok(r) => r,
                    Err(e) => {
                        let mut s = job.state();
                        s.status = Some(JobStatus::Failed);
                        s.error = Some(e);
                        s.finished = Some(Instant::now());
                        drop(s);
                        self.tell(job);
                        return;
                    }
                }
            }
        };
        // Recorded first, so a client that sees `done` also sees its `notebook_id` (or why
        // there is none: the failure is counted and announced by the notebook, and said here).
        let recorded = match (&finished, &self.notebook) {
            (Some(()), Some(nb)) => {
                let (record, results) = study_record(&job.body(0));
                Some(nb.record_study(&record, &results).map_err(|e| {
                    tracing::warn!("run notebook: could not record sweep job {}: {e}", job.id);
                    e.to_string()
                }))
            }
            _ => None,
        };
        // Read before the job's lock: the table's is always taken first.
        let stopping = self.stopping();
        let mut s = job.state();
        s.finished = Some(Instant::now());
        match recorded {
            Some(Ok(id)) => s.notebook_id = Some(id),
            Some(Err(e)) => s.notebook_error = Some(e),
            None => {}
        }
        s.status = Some(match finished {
            Some(()) => JobStatus::Done,
            None if stopping => {
                s.error = Some(INTERRUPTED.into());
                JobStatus::Interrupted
            }
            None => JobStatus::Cancelled,
        });
        drop(s);
        self.tell(job);
    }

    /// Runs a comparison on the pool: its runs counted into the job's progress as each
    /// lock-step batch finishes (announced at most every [`PROGRESS_EVERY`]), cancelled within
    /// one batch; `Err` if the comparison refuses its input (checked when the job was posted,
    /// so not expected).
    fn run_compare(
        &self,
        job: &Arc<Job>,
        base: &crate::experiment::Experiment,
        spec: &CompareSpec,
        pool: &rayon::ThreadPool,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<Option<()>, String> {
        let done = AtomicUsize::new(0);
        let last = Mutex::new(Instant::now());
        let progress = |n: usize| {
            let d = done.fetch_add(n, Ordering::Relaxed) + n;
            job.state().done = d;
            // One pool thread tells; the others never wait for it.
            if let Ok(mut t) = last.try_lock()
                && t.elapsed() >= PROGRESS_EVERY
            {
                *t = Instant::now();
                self.tell(job);
            }
        };
        let r = pool
            .install(|| compare_cancellable(base, spec, progress, cancelled))
            .map_err(|e| e.to_string())?;
        Ok(r.map(|r| {
            let mut s = job.state();
            s.done = r.evaluations;
            s.compare = Some(r);
        }))
    }

    /// Runs a grid or Monte Carlo in chunks (so results and progress arrive as it goes and a
    /// cancel stops it within a chunk), then summarises it.
    fn run_study(
        &self,
        job: &Arc<Job>,
        plan: &crate::study::plan::Plan,
        pool: &rayon::ThreadPool,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Option<()> {
        // One lane batch per thread per motion: results arrive in steps of 2 × LANES points on
        // two threads (a 31-point sweep fills its plot in two steps, not at once).
        let chunk = self.threads * LANES;
        let n = plan.runs();
        let mut rows = Vec::with_capacity(n);
        let mut last = Instant::now();
        // The known limits first (a Kbd grid scans its simulated edge; cached per settings),
        // so that no row past one is ever the summary's best.
        let known = pool.install(|| plan.edges(cancelled))?;
        let per_point = plan.motions.motions.len();
        for start in (0..n).step_by(chunk) {
            let points: Vec<Point> = (start..(start + chunk).min(n))
                .map(|i| plan.point(i))
                .collect();
            let outcomes = pool.install(|| plan.run_points(&points, &known, &|_| {}, cancelled))?;
            let mut s = job.state();
            for o in &outcomes {
                rows.push(Row::of(o));
                s.results.push(SweepResult::of(o));
            }
            s.done = s.results.len() * per_point;
            drop(s);
            if last.elapsed() >= PROGRESS_EVERY {
                last = Instant::now();
                self.tell(job);
            }
        }
        job.state().summary = Some(summarize(&plan.info(), None, &rows));
        Some(())
    }
}

/// Puts the calling thread below every normal thread: `SCHED_IDLE` (runs only on a core
/// nothing else wants), else the lowest nice value. Best effort: a failure is logged once.
pub(crate) fn below_the_loop() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain syscalls on the calling thread (pid 0), with a valid parameter struct.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        if libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) != 0
            && libc::setpriority(libc::PRIO_PROCESS, 0, 19) != 0
        {
            tracing::warn!("sweep jobs: could not lower the pool's priority");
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

/// What the notebook stores of a finished job: the record and its runs.
fn study_record(body: &SweepJobBody) -> (StudyRecord, serde_json::Value) {
    let answer = match (&body.summary, &body.tune, &body.compare) {
        (Some(s), _, _) => json(s),
        (None, Some(t), _) => json(t),
        (None, None, Some(c)) => json(c),
        (None, None, None) => serde_json::Value::Null,
    };
    (
        StudyRecord {
            started_at: body.created_at.clone(),
            source: StudySource::Server,
            kind: body.kind.name().into(),
            runs: body.progress.done,
            request: json(&body.request),
            answer,
        },
        json(&body.results),
    )
}
