//! The run notebook's wire messages: a run (`GET /api/runs`, `GET /api/runs/{id}` with its
//! trace), the list, the notebook status, the answers of `apply` and `DELETE`, and the
//! stream's `notebook` message (a run was recorded, or could not be).

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

use crate::notebook::record::{TRACE_COLUMNS, TRACE_HZ};
use crate::notebook::{RunRecord, StoredRun, Trace};
use crate::settings::Settings;

/// One run: its id, everything recorded, the user's note and tags, and (single-run answers
/// only) the 50 Hz trace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunBody {
    /// Row id.
    pub id: i64,
    /// What was recorded (`started_at`, `source`, `motion`, `duration_s`, `end`, `settings`,
    /// `settings_changed_at_s`, `start`, `live`, `twin`, `improvement_pct`, `fault`).
    #[serde(flatten)]
    pub record: RunRecord,
    /// The user's note.
    pub note: String,
    /// The user's tags, sorted.
    pub tags: Vec<String>,
    /// The trace, in `GET /api/runs/{id}` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trace: Option<TraceColumns>,
}

impl From<StoredRun> for RunBody {
    fn from(r: StoredRun) -> Self {
        Self {
            id: r.id,
            record: r.record,
            note: r.note,
            tags: r.tags,
            trace: r.trace.map(TraceColumns),
        }
    }
}

/// A trace as columns: `{"rate_hz": 50, "t": […], "y_b": […], …}` in `TRACE_COLUMNS` order
/// (time since the motion started [s], y_b and y_b_twin [m], q1, q2, q1_d, q2_d [rad],
/// tau1, tau2 [N m], tip_x, tip_y [m]); a missing value is `null`.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceColumns(pub Trace);

impl Serialize for TraceColumns {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(TRACE_COLUMNS.len() + 1))?;
        m.serialize_entry("rate_hz", &TRACE_HZ)?;
        for (j, name) in TRACE_COLUMNS.iter().enumerate() {
            let col: Vec<Option<f64>> = self
                .0
                .rows
                .iter()
                .map(|r| Some(r[j]).filter(|x| x.is_finite()))
                .collect();
            m.serialize_entry(name, &col)?;
        }
        m.end()
    }
}

/// The notebook's state this session.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NotebookStatus {
    /// The database file.
    pub path: String,
    /// Runs written since the server started.
    pub recorded: u64,
    /// Runs lost because the database thread was behind (its queue was full).
    pub dropped: u64,
    /// Runs the database refused (full disk, read-only file, I/O error).
    pub failed: u64,
    /// The last write error, until a write succeeds again.
    pub last_error: Option<String>,
}

/// `GET /api/notebook` answer: whether runs are recorded, and the notebook's state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NotebookInfo {
    /// False when the server was started with `--db none`.
    pub enabled: bool,
    /// The notebook's state (`null` when off).
    pub status: Option<NotebookStatus>,
}

/// `GET /api/runs` answer: one page, newest first unless sorted otherwise.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunList {
    /// The runs of this page (no traces).
    pub runs: Vec<RunBody>,
    /// Runs matching the filters in all.
    pub total: u64,
    /// Page size.
    pub limit: u32,
    /// Runs skipped.
    pub offset: u64,
    /// The sort key.
    pub sort: String,
    /// `asc` or `desc`.
    pub order: &'static str,
    /// The notebook's state.
    pub notebook: NotebookStatus,
}

/// `POST /api/runs/{id}/apply` answer: the settings now handed to the loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunApplied {
    /// The run whose settings were applied.
    pub id: i64,
    /// Every setting, as the loop now has it.
    pub settings: Settings,
    /// Whether the run was reset for it (a filter or plant change).
    pub reset: bool,
}

/// `DELETE /api/runs/{id}` answer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunDeleted {
    /// The run.
    pub id: i64,
    /// Always true.
    pub deleted: bool,
}

/// What happened in the notebook.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NotebookEvent {
    /// A run was written (`id`).
    Recorded,
    /// A run could not be written (`error`); the loop goes on.
    Failed,
    /// A run was dropped: the database thread was behind.
    Dropped,
}

/// The stream's `notebook` message.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NotebookMsg {
    /// What happened.
    pub event: NotebookEvent,
    /// The run written (`recorded` only).
    pub id: Option<i64>,
    /// Why it failed (`failed` only).
    pub error: Option<String>,
    /// The notebook's state after it.
    pub status: NotebookStatus,
}
