//! The run notebook's wire messages, each with its OpenAPI schema derived from the type: a run
//! (`GET /api/runs`, `GET /api/runs/{id}` with its trace), the list and its query, the PATCH
//! body, the notebook status, the answers of `apply` and `DELETE`, and the stream's `notebook`
//! message (a run was recorded, or could not be). Golden JSON for each at the bottom.

use std::collections::BTreeMap;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use serde_json::Value;
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::{IntoParams, PartialSchema, ToSchema};

use crate::control::TrajectoryKind;
use crate::notebook::record::{TRACE_COLUMNS, TRACE_HZ};
use crate::notebook::store::{DEFAULT_PAGE, MAX_OFFSET, MAX_PAGE};
use crate::notebook::{
    AnnotationError, MAX_NOTE_CHARS, MAX_TAG_CHARS, MAX_TAGS, RunRecord, SORT_KEYS, StoredRun,
    Trace, validate_note, validate_tags,
};
use crate::server::http::body::object;
use crate::server::http::error::FieldError;
use crate::server::live::wire::{TRAJECTORIES, trajectory_names};
use crate::settings::Settings;

/// One recorded run: its id, everything recorded, the user's note and tags, and
/// (`GET /api/runs/{id}` only) the 50 Hz trace.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(as = Run)]
pub struct RunBody {
    /// Run id.
    #[schema(minimum = 1)]
    pub id: i64,
    /// What was recorded (`started_at`, `source`, `kind`, `motion`, `start_q`, `end_q`,
    /// `direction`, `kick_impulse_ns`, `duration_s`, `end`, `settings`,
    /// `settings_changed_at_s`, `start`, `live`, `twin`, `improvement_pct`, `fault`).
    #[serde(flatten)]
    pub record: RunRecord,
    /// The user's note.
    pub note: String,
    /// The user's tags, sorted.
    pub tags: Vec<String>,
    /// The trace, in `GET /api/runs/{id}` only (not in lists, nor in the PATCH answer).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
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

// The serialisation above is by hand (columns from rows), so its schema is too, from the same
// two constants: `rate_hz` and one array per `TRACE_COLUMNS` entry.
impl PartialSchema for TraceColumns {
    fn schema() -> RefOr<Schema> {
        let column = || {
            ArrayBuilder::new().items(
                ObjectBuilder::new().schema_type(SchemaType::from_iter([Type::Number, Type::Null])),
            )
        };
        let mut b = ObjectBuilder::new()
            .schema_type(Type::Object)
            .description(Some(
                "The 50 Hz trace as columns: rate_hz [Hz] and t [s since the motion start], y_b, y_b_twin [m], q1, q2, q1_d, q2_d [rad], tau1, tau2 [N m], tip_x, tip_y [m]; a missing value is null.",
            ))
            .property(
                "rate_hz",
                ObjectBuilder::new()
                    .schema_type(Type::Integer)
                    .enum_values(Some([TRACE_HZ])),
            )
            .required("rate_hz");
        for name in TRACE_COLUMNS {
            b = b.property(name, column()).required(name);
        }
        RefOr::T(b.into())
    }
}

impl ToSchema for TraceColumns {}

/// The notebook's state this session.
#[derive(Debug, Clone, Default, PartialEq, Serialize, ToSchema)]
pub struct NotebookStatus {
    /// The database file.
    pub path: String,
    /// Runs written since the server started.
    pub recorded: u64,
    /// Runs lost because the database thread was behind (its queue was full).
    pub dropped: u64,
    /// Runs the database refused (full disk, read-only file, I/O error).
    pub failed: u64,
    /// Motions not recorded because they ended before their first metrics report (250 ms):
    /// a motion interrupted at once by the next one, a reset or a fault.
    pub skipped: u64,
    /// Studies (finished sweep, Monte Carlo and tune jobs) written since the server started.
    pub studies_recorded: u64,
    /// Studies the database refused (the job says why in its `notebook_error`).
    pub studies_failed: u64,
    /// The last write error (run or study), until a write succeeds again.
    #[schema(required = true)]
    pub last_error: Option<String>,
}

/// `GET /api/notebook` answer: whether runs are recorded (`--db`), and the notebook's state.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NotebookInfo {
    /// False when the server was started with `--db none`.
    pub enabled: bool,
    /// The notebook's state (`null` when off).
    #[schema(required = true)]
    pub status: Option<NotebookStatus>,
}

/// A list's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SortOrder {
    /// Smallest first.
    Asc,
    /// Largest (newest) first.
    #[default]
    Desc,
}

/// `GET /api/runs` answer: one page of runs (no traces), how many match, and the notebook's
/// state; newest first unless sorted otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct RunList {
    /// The runs of this page (no traces).
    pub runs: Vec<RunBody>,
    /// Runs matching the filters in all.
    pub total: u64,
    /// Page size.
    #[schema(schema_with = limit_schema)]
    pub limit: u32,
    /// Runs skipped.
    #[schema(schema_with = offset_schema)]
    pub offset: u64,
    /// The sort key.
    #[schema(schema_with = sort_schema)]
    pub sort: String,
    /// `asc` or `desc`.
    pub order: SortOrder,
    /// The notebook's state.
    pub notebook: NotebookStatus,
}

/// `PATCH /api/runs/{id}` body: a new note and/or new tags.
// At least one field: `minProperties` is set by `UtoipaGaps`.
#[derive(Debug, Clone, Default, PartialEq, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunPatch {
    /// The new note.
    #[schema(schema_with = note_schema)]
    pub note: Option<String>,
    /// The new tags (replacing the old; stored sorted, without duplicates).
    #[schema(schema_with = tags_schema)]
    pub tags: Option<Vec<String>>,
}

impl RunPatch {
    /// The fields a patch may name.
    pub const FIELDS: [&str; 2] = ["note", "tags"];

    /// The patch of a JSON body (422 wording: the field, what is wrong, what is allowed).
    /// By hand, not serde's derive: its errors name neither the field (`tags[3]`) nor what
    /// is allowed.
    pub fn from_json(v: &Value) -> Result<Self, FieldError> {
        let obj = object(v)?;
        let allowed = Self::FIELDS.join(", ");
        if let Some(k) = obj.keys().find(|k| !Self::FIELDS.contains(&k.as_str())) {
            return Err(FieldError::new(k, format!("unknown field {k:?}"), allowed));
        }
        if obj.is_empty() {
            return Err(FieldError::new(
                "",
                "the body must name at least one field",
                allowed,
            ));
        }
        let field = |e: AnnotationError| FieldError::new(&e.field, e.message, e.allowed);
        Ok(Self {
            note: obj
                .get("note")
                .map(validate_note)
                .transpose()
                .map_err(field)?,
            tags: obj
                .get("tags")
                .map(validate_tags)
                .transpose()
                .map_err(field)?,
        })
    }
}

/// What utoipa-gen 5.5 does not derive, added to the document: [`RunPatch`]'s
/// `minProperties: 1` (it writes `#[schema(min_properties = 1)]` as `maxProperties`), and the
/// description of a parameter with `schema_with` (it drops the doc comment; the schema
/// carries it, and it is copied up).
pub struct UtoipaGaps;

impl utoipa::Modify for UtoipaGaps {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let patch = doc
            .components
            .as_mut()
            .and_then(|c| c.schemas.get_mut(RunPatch::name().as_ref()));
        if let Some(RefOr::T(Schema::Object(o))) = patch {
            o.min_properties = Some(1);
        }
        for item in doc.paths.paths.values_mut() {
            let ops = [
                &mut item.get,
                &mut item.post,
                &mut item.patch,
                &mut item.delete,
            ];
            for op in ops.into_iter().flatten() {
                for p in op.parameters.iter_mut().flatten() {
                    if let (None, Some(RefOr::T(Schema::Object(o)))) = (&p.description, &p.schema) {
                        p.description.clone_from(&o.description);
                    }
                }
            }
        }
    }
}

/// `POST /api/runs/{id}/apply` answer: every setting as the loop now has it.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunApplied {
    /// The run whose settings were applied.
    #[schema(minimum = 1)]
    pub id: i64,
    /// Every setting, as the loop now has it.
    pub settings: Settings,
    /// Whether the run was reset for it (a filter or plant change).
    pub reset: bool,
}

/// `DELETE /api/runs/{id}` answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunDeleted {
    /// Run id.
    #[schema(minimum = 1)]
    pub id: i64,
    /// Always true.
    #[schema(schema_with = always_true)]
    pub deleted: bool,
}

/// The `{id}` of `/api/runs/{id}…`.
#[derive(Debug, Clone, Copy, PartialEq, IntoParams)]
#[into_params(parameter_in = Path)]
pub struct RunIdParam {
    /// Run id (GET /api/runs); an unknown one is answered 404.
    #[param(minimum = 1)]
    pub id: i64,
}

/// The query of `GET /api/runs`; other parameters are answered 400 (`token`, checked by the
/// access guard, aside).
#[derive(Debug, Clone, Default, PartialEq, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RunListParams {
    /// Only runs of this trajectory.
    #[param(inline)]
    pub trajectory: Option<TrajectoryKind>,
    /// Only runs with this tag. (A parameter with `schema_with` says it in its schema, see
    /// [`UtoipaGaps`].)
    #[param(schema_with = tag_param)]
    pub tag: Option<String>,
    /// Sort key: started_at (default), duration_s, or any live., twin., improvement_pct. or
    /// settings. value.
    #[param(schema_with = sort_param)]
    pub sort: Option<String>,
    /// asc or desc (default).
    #[param(inline)]
    pub order: Option<SortOrder>,
    /// Page size (range and default in the schema).
    #[param(schema_with = limit_schema)]
    pub limit: Option<u32>,
    /// Runs skipped (default 0).
    #[param(schema_with = offset_param)]
    pub offset: Option<u64>,
}

impl RunListParams {
    /// The parameters `from_query` takes (and names when one is unknown).
    pub const NAMES: [&str; 6] = ["trajectory", "tag", "sort", "order", "limit", "offset"];

    /// The query of a URL's parameters (400 wording: the parameter, what is wrong, what is
    /// allowed). By hand, not serde's derive, for the same reason as [`RunPatch::from_json`].
    pub fn from_query(q: &BTreeMap<String, String>) -> Result<Self, FieldError> {
        let bad =
            |field: &str, error: String, allowed: String| FieldError::new(field, error, allowed);
        let mut out = Self::default();
        for (k, v) in q {
            match k.as_str() {
                "trajectory" => {
                    let names = trajectory_names();
                    let i = names.iter().position(|n| n == v).ok_or_else(|| {
                        bad(
                            "trajectory",
                            format!("trajectory = {v:?} is not one of the options"),
                            names.join(" | "),
                        )
                    })?;
                    out.trajectory = Some(TRAJECTORIES[i]);
                }
                "tag" => {
                    validate_tags(&Value::from(vec![v.clone()]))
                        .map_err(|e| bad("tag", e.message, e.allowed))?;
                    out.tag = Some(v.clone());
                }
                "sort" => {
                    if !SORT_KEYS.iter().any(|s| s == v) {
                        return Err(bad(
                            "sort",
                            format!("sort = {v:?} is not a sort key"),
                            SORT_KEYS.join(" | "),
                        ));
                    }
                    out.sort = Some(v.clone());
                }
                "order" => {
                    out.order = Some(match v.as_str() {
                        "asc" => SortOrder::Asc,
                        "desc" => SortOrder::Desc,
                        _ => {
                            return Err(bad(
                                "order",
                                format!("order = {v:?} is not one of the options"),
                                "asc | desc".into(),
                            ));
                        }
                    });
                }
                "limit" => {
                    out.limit = Some(
                        v.parse::<u32>()
                            .ok()
                            .filter(|n| (1..=MAX_PAGE).contains(n))
                            .ok_or_else(|| {
                                bad(
                                    "limit",
                                    format!("limit = {v:?} is out of range"),
                                    format!("1 ≤ limit ≤ {MAX_PAGE} (integer)"),
                                )
                            })?,
                    );
                }
                "offset" => {
                    out.offset = Some(
                        v.parse::<u64>()
                            .ok()
                            .filter(|n| *n <= MAX_OFFSET)
                            .ok_or_else(|| {
                                bad(
                                    "offset",
                                    format!("offset = {v:?} is out of range"),
                                    format!("0 ≤ offset ≤ {MAX_OFFSET} (integer)"),
                                )
                            })?,
                    );
                }
                // Checked by the access guard (download links carry it).
                "token" => {}
                other => {
                    return Err(bad(
                        other,
                        format!("unknown parameter {other:?}"),
                        Self::NAMES.join(", "),
                    ));
                }
            }
        }
        Ok(out)
    }
}

/// What happened in the notebook.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum NotebookEvent {
    /// A run was written (`id`).
    Recorded,
    /// A run could not be written (`error`); the loop goes on.
    Failed,
    /// A run was dropped: the database thread was behind.
    Dropped,
    /// A motion ended before its first metrics report (250 ms): not recorded, counted.
    Skipped,
    /// A finished job's study was written (`id`: the study's).
    StudyRecorded,
    /// A finished job's study could not be written (`error`); the job says so too.
    StudyFailed,
}

/// The stream's `notebook` message.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct NotebookMsg {
    /// What happened.
    pub event: NotebookEvent,
    /// The run written (`recorded`) or the study written (`study_recorded`).
    #[schema(required = true)]
    pub id: Option<i64>,
    /// Why it failed (`failed`, `study_failed`).
    #[schema(required = true)]
    pub error: Option<String>,
    /// The notebook's state after it.
    pub status: NotebookStatus,
}

fn limit_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(1))
        .maximum(Some(MAX_PAGE))
        .default(Some(DEFAULT_PAGE.into()))
        .description(Some(format!(
            "Page size, 1 ≤ limit ≤ {MAX_PAGE}, default {DEFAULT_PAGE}"
        )))
}

fn tag_param() -> ObjectBuilder {
    tag_schema().description(Some("Only runs with this tag"))
}

fn sort_param() -> ObjectBuilder {
    sort_schema().description(Some("Sort key: started_at (default), duration_s, or any live., twin., improvement_pct. or settings. value"))
}

fn offset_param() -> ObjectBuilder {
    offset_schema().description(Some("Runs skipped (default 0)"))
}

fn offset_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .description(Some("Runs skipped"))
        .schema_type(Type::Integer)
        .minimum(Some(0))
        .maximum(Some(MAX_OFFSET as f64))
        .default(Some(0.into()))
}

fn sort_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(SORT_KEYS.iter().cloned()))
}

/// A tag: what [`validate_tags`] accepts.
fn tag_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .min_length(Some(1))
        .max_length(Some(MAX_TAG_CHARS))
        .pattern(Some("^[A-Za-z0-9_.:+=-]+$"))
}

fn tags_schema() -> ArrayBuilder {
    ArrayBuilder::new()
        .max_items(Some(MAX_TAGS))
        .items(tag_schema())
}

/// A note: what [`validate_note`] accepts.
fn note_schema() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .max_length(Some(MAX_NOTE_CHARS))
        .pattern(Some("^[^\\u0000-\\u0008\\u000b-\\u001f\\u007f-\\u009f]*$"))
}

fn always_true() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Boolean)
        .enum_values(Some([true]))
}

#[cfg(test)]
impl NotebookMsg {
    /// The message of a recorded run (the golden tests').
    pub(crate) fn example() -> Self {
        Self {
            event: NotebookEvent::Recorded,
            id: Some(3),
            error: None,
            status: NotebookStatus {
                path: "/tmp/n.sqlite".into(),
                recorded: 1,
                dropped: 0,
                failed: 0,
                skipped: 0,
                studies_recorded: 0,
                studies_failed: 0,
                last_error: None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::server::protocol::StreamMsg;
    use crate::server::protocol::golden::{default_settings_json, js_list, keys, sorted};

    fn run_body(trace: bool) -> RunBody {
        RunBody {
            id: 3,
            record: RunRecord::example(),
            note: "Kbd 40".into(),
            tags: vec!["paper".into()],
            trace: trace.then(|| {
                TraceColumns(Trace {
                    rows: vec![[
                        0.02,
                        0.001,
                        f64::NAN,
                        0.1,
                        0.2,
                        0.1,
                        0.2,
                        0.5,
                        -0.5,
                        0.4,
                        0.3,
                    ]],
                })
            }),
        }
    }

    fn status() -> NotebookStatus {
        NotebookMsg::example().status
    }

    #[test]
    fn run_golden() {
        let v = serde_json::to_value(run_body(true)).unwrap();
        let want = [
            "end",
            "direction",
            "duration_s",
            "end_q",
            "fault",
            "id",
            "improvement_pct",
            "kick_impulse_ns",
            "kind",
            "live",
            "motion",
            "note",
            "settings",
            "settings_changed_at_s",
            "source",
            "start",
            "start_q",
            "started_at",
            "tags",
            "trace",
            "twin",
        ];
        assert_eq!(
            keys(&v),
            sorted(want.iter().map(|s| s.to_string()).collect())
        );
        assert_eq!(v["id"], 3);
        assert_eq!(v["note"], "Kbd 40");
        assert_eq!(v["tags"], json!(["paper"]));
        assert_eq!(v["settings"], default_settings_json());
        assert_eq!(v["motion"], "cubic");
        assert_eq!(v["kind"], "cubic");
        assert_eq!(v["start_q"], json!([0.0, 0.0]));
        assert_eq!(v["end_q"], json!([1.0, 1.0]));
        assert_eq!(v["direction"], "cubic (0,0) → (1,1)");
        assert_eq!(v["kick_impulse_ns"], Value::Null);
        assert_eq!(v["source"], "live");
        assert_eq!(v["end"], "settled");
        assert_eq!(v["duration_s"], 0.0);
        assert_eq!(v["settings_changed_at_s"], Value::Null);
        assert_eq!(v["fault"], Value::Null);
        assert_eq!(v["started_at"], "2026-01-01T00:00:00.000Z");
        assert_eq!(
            v["start"],
            json!({"q": [0.0, 0.0], "q_dot": [0.0, 0.0], "y_b": 0.0, "y_b_dot": 0.0})
        );
        assert_eq!(
            v["trace"],
            json!({"rate_hz": 50, "t": [0.02], "y_b": [0.001], "y_b_twin": [null], "q1": [0.1],
                   "q2": [0.2], "q1_d": [0.1], "q2_d": [0.2], "tau1": [0.5], "tau2": [-0.5],
                   "tip_x": [0.4], "tip_y": [0.3]})
        );
        assert_eq!(v["live"]["status"], "running");
        assert_eq!(
            keys(&v["improvement_pct"]),
            ["peak", "rms_base", "settling_time"]
        );
        let listed = serde_json::to_value(run_body(false)).unwrap();
        assert!(listed.get("trace").is_none(), "lists carry no traces");
        // The page reads the keys it lists.
        let js =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/js/protocol.js"))
                .unwrap();
        let mut run_keys = keys(&listed);
        run_keys.retain(|k| k != "trace");
        assert_eq!(sorted(js_list(&js, "RUN_KEYS")), run_keys, "RUN_KEYS");
    }

    #[test]
    fn run_list_golden() {
        let v = serde_json::to_value(RunList {
            runs: vec![run_body(false)],
            total: 7,
            limit: 1,
            offset: 2,
            sort: "live.peak_base_excursion_m".into(),
            order: SortOrder::Asc,
            notebook: status(),
        })
        .unwrap();
        assert_eq!(
            keys(&v),
            [
                "limit", "notebook", "offset", "order", "runs", "sort", "total"
            ]
        );
        assert_eq!(v["runs"][0], serde_json::to_value(run_body(false)).unwrap());
        assert_eq!(
            [&v["total"], &v["limit"], &v["offset"]],
            [&json!(7), &json!(1), &json!(2)]
        );
        assert_eq!(v["sort"], "live.peak_base_excursion_m");
        assert_eq!(v["order"], "asc");
        assert_eq!(
            v["notebook"],
            json!({"path": "/tmp/n.sqlite", "recorded": 1, "dropped": 0, "failed": 0, "skipped": 0,
                   "studies_recorded": 0, "studies_failed": 0, "last_error": null})
        );
    }

    #[test]
    fn notebook_info_golden() {
        let on = NotebookInfo {
            enabled: true,
            status: Some(NotebookStatus {
                last_error: Some("disk full".into()),
                failed: 2,
                ..status()
            }),
        };
        assert_eq!(
            serde_json::to_value(on).unwrap(),
            json!({"enabled": true, "status": {"path": "/tmp/n.sqlite", "recorded": 1,
                   "dropped": 0, "failed": 2, "skipped": 0, "studies_recorded": 0,
                   "studies_failed": 0, "last_error": "disk full"}})
        );
        let off = NotebookInfo {
            enabled: false,
            status: None,
        };
        assert_eq!(
            serde_json::to_value(off).unwrap(),
            json!({"enabled": false, "status": null})
        );
    }

    #[test]
    fn notebook_message_golden() {
        assert_eq!(
            serde_json::to_value(StreamMsg::Notebook(NotebookMsg::example())).unwrap(),
            json!({"type": "notebook", "event": "recorded", "id": 3, "error": null,
                   "status": {"path": "/tmp/n.sqlite", "recorded": 1, "dropped": 0, "failed": 0, "skipped": 0,
                   "studies_recorded": 0, "studies_failed": 0, "last_error": null}})
        );
        let failed = NotebookMsg {
            event: NotebookEvent::Failed,
            id: None,
            error: Some("disk full".into()),
            ..NotebookMsg::example()
        };
        let v = serde_json::to_value(failed).unwrap();
        assert_eq!(
            (&v["event"], &v["id"], &v["error"]),
            (&json!("failed"), &Value::Null, &json!("disk full"))
        );
        for (e, name) in [
            (NotebookEvent::Dropped, "dropped"),
            (NotebookEvent::Skipped, "skipped"),
            (NotebookEvent::StudyRecorded, "study_recorded"),
            (NotebookEvent::StudyFailed, "study_failed"),
        ] {
            assert_eq!(serde_json::to_value(e).unwrap(), name);
        }
    }

    #[test]
    fn apply_and_delete_answers_golden() {
        assert_eq!(
            serde_json::to_value(RunApplied {
                id: 3,
                settings: Settings::default(),
                reset: false
            })
            .unwrap(),
            json!({"id": 3, "settings": default_settings_json(), "reset": false})
        );
        assert_eq!(
            serde_json::to_value(RunDeleted {
                id: 3,
                deleted: true
            })
            .unwrap(),
            json!({"id": 3, "deleted": true})
        );
    }

    #[test]
    fn the_patch_body_keeps_its_422_wording() {
        let p = RunPatch::from_json(&json!({"note": "n", "tags": ["b", "a", "b"]})).unwrap();
        assert_eq!(
            p,
            RunPatch {
                note: Some("n".into()),
                tags: Some(vec!["a".into(), "b".into()])
            }
        );
        let e = RunPatch::from_json(&json!({"colour": 1})).unwrap_err();
        assert_eq!(
            (e.field.as_deref(), e.error.as_str(), e.allowed.as_deref()),
            (
                Some("colour"),
                "unknown field \"colour\"",
                Some("note, tags")
            )
        );
        let e = RunPatch::from_json(&json!({})).unwrap_err();
        assert_eq!(e.error, "the body must name at least one field");
        let e = RunPatch::from_json(&json!({"tags": ["ok", "no space"]})).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("tags[1]"));
        let e = RunPatch::from_json(&json!([1])).unwrap_err();
        assert_eq!(e.error, "the body must be a JSON object");
    }

    #[test]
    fn the_list_query_keeps_its_400_wording() {
        let q = |pairs: &[(&str, &str)]| {
            RunListParams::from_query(
                &pairs
                    .iter()
                    .map(|(k, v)| (k.to_string(), v.to_string()))
                    .collect(),
            )
        };
        let p = q(&[
            ("trajectory", "circle"),
            ("order", "asc"),
            ("limit", "5"),
            ("token", "x"),
        ])
        .unwrap();
        assert_eq!(p.trajectory, Some(TrajectoryKind::Circle));
        assert_eq!(
            (p.order, p.limit, p.offset),
            (Some(SortOrder::Asc), Some(5), None)
        );
        let e = q(&[("limit", "0")]).unwrap_err();
        assert_eq!(e.error, "limit = \"0\" is out of range");
        assert_eq!(
            e.allowed.unwrap(),
            format!("1 ≤ limit ≤ {MAX_PAGE} (integer)")
        );
        let e = q(&[("page", "2")]).unwrap_err();
        assert_eq!(
            (e.error.as_str(), e.allowed.as_deref()),
            (
                "unknown parameter \"page\"",
                Some("trajectory, tag, sort, order, limit, offset")
            )
        );
        assert!(
            q(&[("sort", "live.nope")])
                .unwrap_err()
                .error
                .contains("not a sort key")
        );
    }

    /// The derived schemas say what the goldens show (names kept from the hand-built ones).
    #[test]
    fn schemas_are_derived_with_their_names_and_ranges() {
        assert_eq!(RunBody::name(), "Run");
        let list = serde_json::to_value(RunList::schema()).unwrap();
        assert_eq!(list["properties"]["limit"]["maximum"], json!(MAX_PAGE));
        assert_eq!(
            list["properties"]["runs"]["items"]["$ref"],
            "#/components/schemas/Run"
        );
        let sorts = list["properties"]["sort"]["enum"].as_array().unwrap().len();
        assert_eq!(sorts, SORT_KEYS.len());
        let mut doc = utoipa::openapi::OpenApiBuilder::new()
            .components(Some(
                utoipa::openapi::ComponentsBuilder::new()
                    .schema(RunPatch::name(), RunPatch::schema())
                    .build(),
            ))
            .build();
        utoipa::Modify::modify(&UtoipaGaps, &mut doc);
        let doc = serde_json::to_value(doc).unwrap();
        let patch = &doc["components"]["schemas"]["RunPatch"];
        assert_eq!(patch["additionalProperties"], false);
        assert_eq!(patch["minProperties"], 1);
        assert!(patch.get("maxProperties").is_none(), "{patch}");
        assert_eq!(patch["properties"]["tags"]["maxItems"], json!(MAX_TAGS));
        let trace = serde_json::to_value(TraceColumns::schema()).unwrap();
        assert_eq!(
            trace["required"].as_array().unwrap().len(),
            TRACE_COLUMNS.len() + 1
        );
        let deleted = serde_json::to_value(RunDeleted::schema()).unwrap();
        assert_eq!(deleted["properties"]["deleted"]["enum"], json!([true]));
    }
}
