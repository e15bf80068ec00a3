//! The notebook file: a SQLite database (bundled SQLite, WAL, versioned migrations) created
//! user-only (0600). Each run is written in one transaction — its summary, tags and trace
//! land together or not at all, so a `kill -9` can never leave half a run. Blocking calls:
//! the server runs them on its notebook thread or in `spawn_blocking`, never on the loop.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rusqlite::{Connection, OpenFlags, OptionalExtension, params};
use serde_json::Value;
use thiserror::Error;

use super::migrations;
use super::record::{RunRecord, TRACE_COLUMNS, TRACE_HZ, Trace};
use crate::control::TrajectoryKind;
use crate::live::RunKind;

/// Most runs one list page returns.
pub const MAX_PAGE: u32 = 500;
/// Default page size.
pub const DEFAULT_PAGE: u32 = 100;
/// Largest `offset` of a list [runs or studies].
pub const MAX_OFFSET: u64 = 1_000_000_000;

/// What can go wrong with the notebook file.
#[derive(Debug, Error)]
pub enum StoreError {
    /// The file or its directory could not be created or opened.
    #[error("cannot open the run notebook {path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file (or its directory, for the WAL) is not writable.
    #[error(
        "the run notebook {path} is read-only ({why}); pass --db PATH for a writable file or --db none"
    )]
    ReadOnly {
        /// The file.
        path: PathBuf,
        /// What SQLite said.
        why: String,
    },
    /// The schema could not be brought up to date (e.g. a file from a newer program).
    #[error("the run notebook {path} has a schema this program cannot use: {source}")]
    Schema {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rusqlite_migration::Error,
    },
    /// Any other SQLite error (full disk, I/O error, corrupt file).
    #[error("run notebook: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// A stored row that does not read back.
    #[error("run notebook: stored run {id} is unreadable: {why}")]
    Corrupt {
        /// The run.
        id: i64,
        /// Why.
        why: String,
    },
}

/// A stored run: its id, the user's note and tags, the record and, if asked for, its trace.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredRun {
    /// Row id (increasing, never reused).
    pub id: i64,
    /// The user's note.
    pub note: String,
    /// The user's tags, sorted.
    pub tags: Vec<String>,
    /// What was recorded.
    pub record: RunRecord,
    /// The 50 Hz trace (`None` in lists).
    pub trace: Option<Trace>,
}

/// Sort order of a list.
#[derive(Debug, Clone, PartialEq)]
pub struct Sort {
    /// A JSON path into the record (`$.live.settling_time_s`), or `None` for the start time.
    pub path: Option<String>,
    /// Largest first.
    pub descending: bool,
}

/// A list request: filters, order and page.
#[derive(Debug, Clone, PartialEq)]
pub struct ListQuery {
    /// Only this trajectory.
    pub trajectory: Option<TrajectoryKind>,
    /// Only runs with this tag.
    pub tag: Option<String>,
    /// Order (runs without the key last, then newest first).
    pub sort: Sort,
    /// Page size, 1 ≤ limit ≤ [`MAX_PAGE`].
    pub limit: u32,
    /// Runs skipped.
    pub offset: u64,
}

impl Default for ListQuery {
    fn default() -> Self {
        Self {
            trajectory: None,
            tag: None,
            sort: Sort {
                path: None,
                descending: true,
            },
            limit: DEFAULT_PAGE,
            offset: 0,
        }
    }
}

/// One page of runs and how many match in all.
#[derive(Debug, Clone, PartialEq)]
pub struct Page {
    /// The runs of this page (no traces).
    pub runs: Vec<StoredRun>,
    /// Runs matching the filters.
    pub total: u64,
}

/// An open notebook file.
pub struct Store {
    conn: Connection,
    path: PathBuf,
}

fn name(kind: TrajectoryKind) -> String {
    match serde_json::to_value(kind) {
        Ok(Value::String(s)) => s,
        _ => format!("{kind:?}").to_lowercase(),
    }
}

impl Store {
    /// Opens (creating it user-only if needed) the notebook at `path` and brings its schema
    /// up to date. Fails with a clear error on a read-only file or directory, or a file from
    /// a newer program.
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        let io = |source| StoreError::Open {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            && !dir.exists()
        {
            create_private_dir(dir).map_err(io)?;
        }
        create_private_file(path).map_err(io)?;
        let flags = OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let mut conn = Connection::open_with_flags(path, flags)?;
        let read_only = |why: String| StoreError::ReadOnly {
            path: path.to_path_buf(),
            why,
        };
        if conn.is_readonly(rusqlite::MAIN_DB)? {
            return Err(read_only("SQLite opened it read-only".into()));
        }
        conn.busy_timeout(Duration::from_secs(5))?;
        let mode: String = conn
            .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
            .map_err(|e| read_only(e.to_string()))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(read_only(format!(
                "could not switch to WAL (journal mode {mode}); is the directory writable?"
            )));
        }
        // WAL + NORMAL: a committed run survives a killed process; only a power cut can lose
        // the last few commits (never corrupt the file).
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        migrations::migrations()
            .to_latest(&mut conn)
            .map_err(|source| match source {
                rusqlite_migration::Error::RusqliteError { err, .. } if is_read_only(&err) => {
                    read_only(err.to_string())
                }
                source => StoreError::Schema {
                    path: path.to_path_buf(),
                    source,
                },
            })?;
        // Take the write lock once, so a file we cannot write fails now, not at the first run.
        conn.execute_batch("BEGIN IMMEDIATE; COMMIT;")
            .map_err(|e| read_only(e.to_string()))?;
        Ok(Self {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The underlying connection (tests and benchmarks: pragmas, integrity checks).
    pub fn connection(&self) -> &Connection {
        &self.conn
    }

    /// The connection, for transactions of the notebook's other tables.
    pub(super) fn connection_mut(&mut self) -> &mut Connection {
        &mut self.conn
    }

    /// Stores a run with its trace in one transaction; returns its id.
    pub fn insert(&mut self, record: &RunRecord, trace: &Trace) -> Result<i64, StoreError> {
        self.insert_annotated(record, trace, "", &[])
    }

    /// [`Store::insert`] with a note and tags (validated by the caller), in the same transaction.
    pub fn insert_annotated(
        &mut self,
        record: &RunRecord,
        trace: &Trace,
        note: &str,
        tags: &[String],
    ) -> Result<i64, StoreError> {
        let json = serde_json::to_string(record).map_err(|e| StoreError::Corrupt {
            id: 0,
            why: e.to_string(),
        })?;
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        tx.execute(
            "INSERT INTO runs (started_at, source, motion, record, note) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![
                record.started_at,
                serde_json::to_value(record.source)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from)),
                if record.kind == RunKind::Kick {
                    "kick".to_string()
                } else {
                    name(record.motion)
                },
                json,
                note
            ],
        )?;
        let id = tx.last_insert_rowid();
        tx.execute(
            "INSERT INTO run_traces (run_id, columns, rate_hz, data) VALUES (?1, ?2, ?3, ?4)",
            params![
                id,
                TRACE_COLUMNS.join(","),
                TRACE_HZ as f64,
                trace.to_blob()
            ],
        )?;
        for t in tags {
            tx.execute(
                "INSERT OR IGNORE INTO run_tags (run_id, tag) VALUES (?1, ?2)",
                params![id, t],
            )?;
        }
        tx.commit()?;
        Ok(id)
    }

    /// One page of runs (no traces).
    pub fn list(&self, q: &ListQuery) -> Result<Page, StoreError> {
        let motion = q.trajectory.map(name);
        let filter = "(?1 IS NULL OR motion = ?1) AND (?2 IS NULL OR EXISTS \
                      (SELECT 1 FROM run_tags t WHERE t.run_id = runs.id AND t.tag = ?2))";
        let total: i64 = self.conn.query_row(
            &format!("SELECT COUNT(*) FROM runs WHERE {filter}"),
            params![motion, q.tag],
            |r| r.get(0),
        )?;
        let dir = if q.sort.descending { "DESC" } else { "ASC" };
        // The key is a bound parameter (a JSON path from the allow-list); only the direction
        // is spliced in, and it is one of two literals.
        let order = match &q.sort.path {
            Some(_) => format!(
                "(json_extract(record, ?3) IS NULL), json_extract(record, ?3) {dir}, started_at DESC, id DESC"
            ),
            None => format!("started_at {dir}, id {dir}"),
        };
        let sql = format!(
            "SELECT id, record, note FROM runs WHERE {filter} \
             ORDER BY {order} LIMIT ?4 OFFSET ?5"
        );
        let mut stmt = self.conn.prepare_cached(&sql)?;
        let rows = stmt.query_map(
            params![
                motion,
                q.tag,
                q.sort.path,
                i64::from(q.limit.clamp(1, MAX_PAGE)),
                i64::try_from(q.offset).unwrap_or(i64::MAX)
            ],
            |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                ))
            },
        )?;
        let mut runs = Vec::new();
        for row in rows {
            let (id, record, note) = row?;
            runs.push(StoredRun {
                id,
                tags: self.tags(id)?,
                note,
                record: parse_record(id, &record)?,
                trace: None,
            });
        }
        Ok(Page {
            runs,
            total: total.max(0) as u64,
        })
    }

    /// The run `id` (with its trace if `with_trace`), `None` if there is none.
    pub fn get(&self, id: i64, with_trace: bool) -> Result<Option<StoredRun>, StoreError> {
        let row: Option<(String, String)> = self
            .conn
            .query_row("SELECT record, note FROM runs WHERE id = ?1", [id], |r| {
                Ok((r.get(0)?, r.get(1)?))
            })
            .optional()?;
        let Some((record, note)) = row else {
            return Ok(None);
        };
        let trace = if with_trace {
            let blob: Option<Vec<u8>> = self
                .conn
                .query_row("SELECT data FROM run_traces WHERE run_id = ?1", [id], |r| {
                    r.get(0)
                })
                .optional()?;
            let trace = match blob {
                Some(b) => Trace::from_blob(&b).ok_or_else(|| StoreError::Corrupt {
                    id,
                    why: format!("trace of {} bytes is not whole rows", b.len()),
                })?,
                None => Trace::default(),
            };
            Some(trace)
        } else {
            None
        };
        Ok(Some(StoredRun {
            id,
            tags: self.tags(id)?,
            note,
            record: parse_record(id, &record)?,
            trace,
        }))
    }

    /// Sets the note and/or replaces the tags of run `id` (validated by the caller), in one
    /// transaction; the run after the change, `None` if there is none.
    pub fn annotate(
        &mut self,
        id: i64,
        note: Option<&str>,
        tags: Option<&[String]>,
    ) -> Result<Option<StoredRun>, StoreError> {
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let exists: bool = tx
            .query_row("SELECT 1 FROM runs WHERE id = ?1", [id], |_| Ok(()))
            .optional()?
            .is_some();
        if !exists {
            return Ok(None);
        }
        if let Some(note) = note {
            tx.execute("UPDATE runs SET note = ?2 WHERE id = ?1", params![id, note])?;
        }
        if let Some(tags) = tags {
            tx.execute("DELETE FROM run_tags WHERE run_id = ?1", [id])?;
            for t in tags {
                tx.execute(
                    "INSERT OR IGNORE INTO run_tags (run_id, tag) VALUES (?1, ?2)",
                    params![id, t],
                )?;
            }
        }
        tx.commit()?;
        self.get(id, false)
    }

    /// Deletes run `id` with its tags and trace; false if there was none.
    pub fn delete(&mut self, id: i64) -> Result<bool, StoreError> {
        Ok(self.conn.execute("DELETE FROM runs WHERE id = ?1", [id])? > 0)
    }

    /// `PRAGMA integrity_check`'s answer (`"ok"` for a sound file).
    pub fn integrity_check(&self) -> Result<String, StoreError> {
        Ok(self
            .conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))?)
    }

    fn tags(&self, id: i64) -> Result<Vec<String>, StoreError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT tag FROM run_tags WHERE run_id = ?1 ORDER BY tag")?;
        let tags = stmt
            .query_map([id], |r| r.get(0))?
            .collect::<Result<_, _>>()?;
        Ok(tags)
    }
}

fn parse_record(id: i64, json: &str) -> Result<RunRecord, StoreError> {
    let corrupt = |e: serde_json::Error| StoreError::Corrupt {
        id,
        why: e.to_string(),
    };
    let mut v: Value = serde_json::from_str(json).map_err(corrupt)?;
    // A run recorded before it carried its kind, posture and direction.
    RunRecord::upgrade_json(&mut v);
    serde_json::from_value(v).map_err(corrupt)
}

fn is_read_only(e: &rusqlite::Error) -> bool {
    matches!(
        e.sqlite_error_code(),
        Some(rusqlite::ErrorCode::ReadOnly | rusqlite::ErrorCode::CannotOpen)
    )
}

/// Creates `dir` (and its parents) readable by the user only.
fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    let mut b = std::fs::DirBuilder::new();
    b.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        b.mode(0o700);
    }
    b.create(dir)
}

/// Creates the file user-only (0600) if it does not exist yet: SQLite itself would create it
/// with 0644 less the umask, and its `-wal`/`-shm` files copy the database file's mode.
fn create_private_file(path: &Path) -> std::io::Result<()> {
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(0o600);
    }
    match o.open(path) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}
