//! Studies in the notebook: sweep, Monte Carlo, tune and compare jobs (from the server or the
//! CLI), each stored in one transaction with its request, its answer (the summary line, the
//! tuner's result or the comparison's rows) and its runs in brief.

use rusqlite::{OptionalExtension, params};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::store::{Store, StoreError};

/// Where a study ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StudySource {
    /// A server job (`POST /api/sweeps`).
    Server,
    /// `active-damping sweep` or `tune` with `--db`.
    Cli,
}

/// What a study is, in the notebook's words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StudyKind {
    /// A 1-D sweep: one varied parameter (a grid of one axis).
    Sweep,
    /// A grid of two or three varied parameters.
    Grid,
    /// Monte Carlo samples around the base.
    MonteCarlo,
    /// The auto-tuner.
    Tune,
    /// A comparison of damping strategies (`compare`): its answer holds the rows.
    Compare,
}

/// The kind a study is stored and shown as: a `grid` that varies one parameter is a
/// `sweep`. Applied when a study is written and when it is read, so rows written as `grid`
/// by earlier versions read as `sweep` too. `request` is the stored request: the server's
/// (`vary`) or the CLI's (`study.vary`).
pub fn shown_kind(kind: &str, request: &Value) -> String {
    let axes = request["vary"]
        .as_array()
        .or_else(|| request["study"]["vary"].as_array())
        .map_or(0, Vec::len);
    if kind == "grid" && axes == 1 {
        "sweep".into()
    } else {
        kind.into()
    }
}

/// One study as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StudyRecord {
    /// Wall-clock start, RFC 3339 UTC.
    pub started_at: String,
    /// Server job or CLI.
    pub source: StudySource,
    /// `sweep` (one varied parameter), `grid` (two or three), `monte_carlo`, `tune` or
    /// `compare` (see [`shown_kind`]).
    #[schema(value_type = StudyKind)]
    pub kind: String,
    /// Runs it made.
    pub runs: usize,
    /// What was asked (the server's normalised request, or the CLI's command line and base
    /// settings).
    #[schema(value_type = Object)]
    pub request: Value,
    /// The summary line (grid, Monte Carlo), the tuner's result or the comparison's answer.
    #[schema(value_type = Object)]
    pub answer: Value,
}

/// A stored study: id, record and, if asked for, its runs (one object per run: index,
/// varied values, verdict, metrics) — the `GET /api/studies/{id}` answer.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[schema(as = Study)]
pub struct StoredStudy {
    /// Row id.
    #[schema(minimum = 1)]
    pub id: i64,
    /// The record.
    #[serde(flatten)]
    pub record: StudyRecord,
    /// The runs in brief, with `GET /api/studies/{id}` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<Object>>, nullable = false)]
    pub results: Option<Value>,
}

fn corrupt(id: i64, e: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt {
        id,
        why: e.to_string(),
    }
}

impl Store {
    /// Stores a study and its runs (`results`: a JSON array) in one transaction; its id.
    pub fn insert_study(
        &mut self,
        record: &StudyRecord,
        results: &Value,
    ) -> Result<i64, StoreError> {
        let text = |v: &Value| serde_json::to_string(v).map_err(|e| corrupt(0, e));
        let tx = self
            .connection_mut()
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        tx.execute(
            "INSERT INTO studies (started_at, source, kind, runs, request, answer, results) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![
                record.started_at,
                serde_json::to_value(record.source)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from)),
                shown_kind(&record.kind, &record.request),
                record.runs as i64,
                text(&record.request)?,
                text(&record.answer)?,
                text(results)?,
            ],
        )?;
        let id = tx.last_insert_rowid();
        tx.commit()?;
        Ok(id)
    }

    /// The newest studies first (no runs), at most `limit` from `offset`; and how many there are.
    pub fn list_studies(
        &self,
        limit: u32,
        offset: u64,
    ) -> Result<(Vec<StoredStudy>, u64), StoreError> {
        let conn = self.connection();
        let total: i64 = conn.query_row("SELECT COUNT(*) FROM studies", [], |r| r.get(0))?;
        let mut stmt = conn.prepare_cached(
            "SELECT id, started_at, source, kind, runs, request, answer FROM studies \
             ORDER BY started_at DESC, id DESC LIMIT ?1 OFFSET ?2",
        )?;
        let rows = stmt.query_map(
            params![
                i64::from(limit.clamp(1, super::store::MAX_PAGE)),
                i64::try_from(offset).unwrap_or(i64::MAX)
            ],
            row_of,
        )?;
        let mut out = Vec::new();
        for r in rows {
            out.push(parse(r?, None)?);
        }
        Ok((out, total.max(0) as u64))
    }

    /// The study `id` with its runs, `None` if there is none.
    pub fn get_study(&self, id: i64) -> Result<Option<StoredStudy>, StoreError> {
        let row = self
            .connection()
            .query_row(
                "SELECT id, started_at, source, kind, runs, request, answer, results FROM studies WHERE id = ?1",
                [id],
                |r| Ok((row_of(r)?, r.get::<_, String>(7)?)),
            )
            .optional()?;
        row.map(|(r, results)| {
            let v: Value = serde_json::from_str(&results).map_err(|e| corrupt(id, e))?;
            parse(r, Some(v))
        })
        .transpose()
    }

    /// Deletes study `id`; false if there was none.
    pub fn delete_study(&mut self, id: i64) -> Result<bool, StoreError> {
        Ok(self
            .connection()
            .execute("DELETE FROM studies WHERE id = ?1", [id])?
            > 0)
    }
}

type Raw = (i64, String, String, String, i64, String, String);

fn row_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<Raw> {
    Ok((
        r.get(0)?,
        r.get(1)?,
        r.get(2)?,
        r.get(3)?,
        r.get(4)?,
        r.get(5)?,
        r.get(6)?,
    ))
}

fn parse(
    (id, started_at, source, kind, runs, request, answer): Raw,
    results: Option<Value>,
) -> Result<StoredStudy, StoreError> {
    let json = |s: &str| serde_json::from_str::<Value>(s).map_err(|e| corrupt(id, e));
    let request = json(&request)?;
    Ok(StoredStudy {
        id,
        record: StudyRecord {
            started_at,
            source: serde_json::from_value(Value::String(source)).map_err(|e| corrupt(id, e))?,
            kind: shown_kind(&kind, &request),
            runs: runs.max(0) as usize,
            request,
            answer: json(&answer)?,
        },
        results,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_study_round_trips_and_lists_newest_first() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Store::open(&dir.path().join("nb.sqlite")).unwrap();
        let rec = |t: &str, kind: &str| StudyRecord {
            started_at: t.into(),
            source: StudySource::Cli,
            kind: kind.into(),
            runs: 2,
            request: serde_json::json!({"vary": [{"param": "kbd"}, {"param": "kp1"}]}),
            answer: serde_json::json!({"summary": true, "best_value": 40.0}),
        };
        let rows = serde_json::json!([{"index": 0}, {"index": 1}]);
        let a = s
            .insert_study(&rec("2026-12-14T10:00:00Z", "grid"), &rows)
            .unwrap();
        let b = s
            .insert_study(&rec("2026-12-14T11:00:00Z", "tune"), &Value::Array(vec![]))
            .unwrap();
        let (list, total) = s.list_studies(10, 0).unwrap();
        assert_eq!(total, 2);
        assert_eq!(list.iter().map(|x| x.id).collect::<Vec<_>>(), vec![b, a]);
        assert!(list[0].results.is_none());
        let got = s.get_study(a).unwrap().unwrap();
        assert_eq!(got.record, rec("2026-12-14T10:00:00Z", "grid"));
        assert_eq!(got.results, Some(rows.clone()));
        assert!(s.delete_study(a).unwrap());
        // A grid of one axis is a sweep: stored so, and an older row stored as `grid` reads so.
        let one = |req| StudyRecord {
            request: req,
            ..rec("2026-12-14T12:00:00Z", "grid")
        };
        let server = s
            .insert_study(&one(serde_json::json!({"vary": [{"param": "kbd"}]})), &rows)
            .unwrap();
        let cli = s
            .insert_study(
                &one(serde_json::json!({"study": {"vary": [{"param": "kbd"}]}})),
                &rows,
            )
            .unwrap();
        let two = s
            .insert_study(
                &one(serde_json::json!({"vary": [{"param": "kbd"}, {"param": "kp1"}]})),
                &rows,
            )
            .unwrap();
        let stored = |id: i64| -> String {
            s.connection()
                .query_row("SELECT kind FROM studies WHERE id = ?1", [id], |r| r.get(0))
                .unwrap()
        };
        assert_eq!(
            [stored(server), stored(cli), stored(two)],
            ["sweep", "sweep", "grid"]
        );
        s.connection()
            .execute("UPDATE studies SET kind = 'grid' WHERE id = ?1", [server])
            .unwrap();
        assert_eq!(s.get_study(server).unwrap().unwrap().record.kind, "sweep");
        assert_eq!(s.get_study(two).unwrap().unwrap().record.kind, "grid");
        assert!(!s.delete_study(a).unwrap());
        assert!(s.get_study(a).unwrap().is_none());
    }
}
