//! The sweep jobs' worker: the thread that takes queued jobs one at a time and runs each on a
//! pool of its own below the 500 Hz loop's priority, reporting progress as it goes and
//! recording the finished study in the run notebook.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::{INTERRUPTED, Job, Jobs, PROGRESS_EVERY, json, trim};
use crate::notebook::{StudyRecord, StudySource};
use crate::server::sweeps::wire::{JobStatus, SweepJobBody, SweepResult};
use crate::sim::LANES;
use crate::study::Point;
use crate::study::compare::{CompareSpec, compare_cancellable};
use crate::study::job::Work;
use crate::study::output::Row;
use crate::study::summary::summarize;
use crate::study::tune::tune_cancellable;

impl Jobs {
    /// Starts the worker thread and its pool.
    pub fn start_worker(self: &Arc<Self>) -> std::io::Result<std::thread::JoinHandle<()>> {
        let pool = pool_below_the_loop(self.threads, "sweep")?;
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

/// A pool of `threads` threads named `name-i`, each [`below_the_loop`].
pub(crate) fn pool_below_the_loop(
    threads: usize,
    name: &'static str,
) -> std::io::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(move |i| format!("{name}-{i}"))
        .start_handler(|_| below_the_loop())
        .build()
        .map_err(std::io::Error::other)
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
