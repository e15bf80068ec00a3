//! The server's sweep, Monte Carlo and tune jobs as rows of the notebook: one from the moment
//! a job is accepted (its request, state and progress), so the ids come from the file and are
//! never given out twice, and a job still queued or running when the server died reads
//! `interrupted` after the restart. Pure storage: the server decides when to write.

use rusqlite::params;
use serde_json::Value;

use super::store::{Store, StoreError};

/// The state a job the server lost (killed, stopped) is given at the next start.
pub const INTERRUPTED: &str = "interrupted";
/// The states of a job that was not finished.
const UNFINISHED: [&str; 2] = ["queued", "running"];

/// A job's row.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRow {
    /// Row id: the job's id.
    pub id: i64,
    /// When it was accepted (RFC 3339 UTC).
    pub created_at: String,
    /// `grid`, `monte_carlo` or `tune` (the job's kind, as the server names it).
    pub kind: String,
    /// The server's name of its state (`queued`, `running`, `done`, …, `interrupted`).
    pub status: String,
    /// The job's progress and outcome.
    pub progress: JobProgress,
    /// The normalised request.
    pub request: Value,
}

/// What changes while a job runs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JobProgress {
    /// Runs finished.
    pub done: usize,
    /// Runs in the job (the tuner: at most).
    pub total: usize,
    /// Results it had (grid and Monte Carlo rows).
    pub results: usize,
    /// Why it failed or was interrupted.
    pub error: Option<String>,
    /// Its study's id, once recorded.
    pub study_id: Option<i64>,
    /// Why its study could not be recorded.
    pub study_error: Option<String>,
}

impl Store {
    /// Stores a job just accepted; its id (never one given before, even to a deleted row).
    pub fn insert_job(
        &mut self,
        created_at: &str,
        kind: &str,
        status: &str,
        total: usize,
        request: &Value,
    ) -> Result<i64, StoreError> {
        let request = serde_json::to_string(request).map_err(|e| StoreError::Corrupt {
            id: 0,
            why: e.to_string(),
        })?;
        let c = self.connection();
        c.execute(
            "INSERT INTO jobs (created_at, kind, status, total, request) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![created_at, kind, status, total as i64, request],
        )?;
        Ok(c.last_insert_rowid())
    }

    /// Writes job `id`'s state and progress.
    pub fn update_job(&mut self, id: i64, status: &str, p: &JobProgress) -> Result<(), StoreError> {
        self.connection().execute(
            "UPDATE jobs SET status = ?2, done = ?3, total = ?4, results = ?5, error = ?6, \
             study_id = ?7, study_error = ?8 WHERE id = ?1",
            params![
                id,
                status,
                p.done as i64,
                p.total as i64,
                p.results as i64,
                p.error,
                p.study_id,
                p.study_error
            ],
        )?;
        Ok(())
    }

    /// Marks every job still queued or running as [`INTERRUPTED`] (the server that held them
    /// is gone) and returns the newest `limit` interrupted jobs (marked now or by an earlier
    /// start, or by the server itself as it stopped), newest first.
    pub fn interrupt_jobs(&mut self, limit: usize) -> Result<Vec<JobRow>, StoreError> {
        let tx = self
            .connection_mut()
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        tx.execute(
            "UPDATE jobs SET status = ?1, error = COALESCE(error, ?2) WHERE status IN (?3, ?4)",
            params![
                INTERRUPTED,
                "interrupted: the server stopped before the job finished",
                UNFINISHED[0],
                UNFINISHED[1]
            ],
        )?;
        let rows: Vec<(JobRow, String)> = {
            let mut stmt = tx.prepare(
                "SELECT id, created_at, kind, status, done, total, results, request, error, \
                 study_id, study_error FROM jobs WHERE status = ?1 ORDER BY id DESC LIMIT ?2",
            )?;
            stmt.query_map(
                params![INTERRUPTED, i64::try_from(limit).unwrap_or(i64::MAX)],
                row_of,
            )?
            .collect::<Result<_, _>>()?
        };
        tx.commit()?;
        rows.into_iter()
            .map(|(row, request)| {
                let request = serde_json::from_str(&request).map_err(|e| StoreError::Corrupt {
                    id: row.id,
                    why: e.to_string(),
                })?;
                Ok(JobRow { request, ..row })
            })
            .collect()
    }
}

fn row_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<(JobRow, String)> {
    let n = |i: usize| r.get::<_, i64>(i).map(|v| v.max(0) as usize);
    Ok((
        JobRow {
            id: r.get(0)?,
            created_at: r.get(1)?,
            kind: r.get(2)?,
            status: r.get(3)?,
            progress: JobProgress {
                done: n(4)?,
                total: n(5)?,
                results: n(6)?,
                error: r.get(8)?,
                study_id: r.get(9)?,
                study_error: r.get(10)?,
            },
            request: Value::Null,
        },
        r.get(7)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unfinished_jobs_read_interrupted_and_ids_never_repeat() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nb.sqlite");
        let req = serde_json::json!({"kind": "grid"});
        let (a, b, c) = {
            let mut s = Store::open(&path).unwrap();
            let a = s.insert_job("t0", "grid", "queued", 10, &req).unwrap();
            let b = s.insert_job("t1", "grid", "queued", 10, &req).unwrap();
            let c = s.insert_job("t2", "tune", "queued", 5, &req).unwrap();
            let p = JobProgress {
                done: 4,
                total: 10,
                results: 4,
                ..Default::default()
            };
            s.update_job(b, "running", &p).unwrap();
            s.update_job(a, "done", &JobProgress::default()).unwrap();
            // The newest row deleted: AUTOINCREMENT still never gives its id again.
            s.connection()
                .execute("DELETE FROM jobs WHERE id = ?1", [c])
                .unwrap();
            (a, b, c)
        };
        let mut s = Store::open(&path).unwrap();
        let rows = s.interrupt_jobs(10).unwrap();
        assert_eq!(rows.len(), 1, "{rows:?}");
        assert_eq!((rows[0].id, rows[0].status.as_str()), (b, INTERRUPTED));
        assert_eq!(rows[0].progress.done, 4);
        assert_eq!(rows[0].request, req);
        assert!(
            rows[0]
                .progress
                .error
                .as_deref()
                .unwrap()
                .contains("interrupted")
        );
        let again = s.interrupt_jobs(10).unwrap();
        assert_eq!(again, rows, "read back again at the next start, unchanged");
        let d = s.insert_job("t3", "grid", "queued", 1, &req).unwrap();
        assert!(d > c && c > b && b > a, "{a} {b} {c} {d}");
    }
}
