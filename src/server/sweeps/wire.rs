//! Sweep and tune jobs' answers on the wire: [`SweepCreated`], [`SweepJobBody`] with its
//! [`SweepResult`] rows, [`SweepList`], the stream's [`SweepProgress`], and the recorded
//! studies' [`StudyList`] and [`StudyDeleted`]. Each schema is derived from its type. The
//! request body is in [`super::request`].

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;
use utoipa::openapi::schema::{ObjectBuilder, Type};

pub use crate::study::compare::CompareResult;
pub use crate::study::job::JobKind;
use crate::study::stability::KbdLimit;
use crate::study::summary::Summary;
use crate::study::tune::TuneResult;

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting for the running job to finish.
    Queued,
    /// Running on the job pool.
    Running,
    /// Finished; `summary` (or `tune`) holds the answer.
    Done,
    /// Cancelled by `DELETE` (or the server stopping) before it finished.
    Cancelled,
    /// Stopped by an error (`error` says which).
    Failed,
    /// Queued or running when the server stopped (killed, SIGTERM, crash): read back from
    /// the notebook after the restart, with the runs it had finished counted in `progress`
    /// (their results are not kept). Never resumed.
    Interrupted,
}

impl JobStatus {
    /// Every status, in the order of a job's life.
    pub const ALL: [Self; 6] = [
        Self::Queued,
        Self::Running,
        Self::Done,
        Self::Cancelled,
        Self::Failed,
        Self::Interrupted,
    ];

    /// True once the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            Self::Done | Self::Cancelled | Self::Failed | Self::Interrupted
        )
    }

    /// Its name on the wire and in the notebook's job rows.
    pub fn name(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Done => "done",
            Self::Cancelled => "cancelled",
            Self::Failed => "failed",
            Self::Interrupted => "interrupted",
        }
    }

    /// The status named `name` (a notebook row's).
    pub fn named(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// `POST /api/sweeps` answer (202): the job's id, kind, status and run count.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepCreated {
    /// The job's id (`GET /api/sweeps/{id}`).
    #[schema(minimum = 1)]
    pub id: u64,
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// `queued` or `running`.
    pub status: JobStatus,
    /// Runs the job makes (the tuner: at most).
    pub total: usize,
}

/// Runs done of the total.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Progress {
    /// Runs finished.
    pub done: usize,
    /// Runs in the job (the tuner: at most; it may finish early).
    pub total: usize,
}

/// One finished run of a grid or Monte Carlo job.
pub use crate::study::output::ResultRow as SweepResult;

/// One sweep job: status, progress, the normalised request, the linear Kbd limit, the results
/// from `results_from` on, and the summary or tuner result once done (`GET /api/sweeps/{id}`).
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = SweepJob)]
pub struct SweepJobBody {
    /// The id.
    #[schema(minimum = 1)]
    pub id: u64,
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// When it was posted (RFC 3339, UTC).
    pub created_at: String,
    /// Wall time it has run (or ran) [s], `null` while queued.
    pub elapsed_s: Option<f64>,
    /// The request with every default filled in and the full base settings (a
    /// [`crate::study::job::JobRequest`], serialised once when the job is accepted).
    #[schema(value_type = Object)]
    pub request: Value,
    /// The Kbd stability limit of the linear analysis for the base settings at the motion's
    /// end posture (what a Kbd axis is marked with), if one exists in the Kbd range; `null`
    /// until the job starts.
    #[schema(value_type = Option<Object>)]
    pub kbd_limit: Option<KbdLimit>,
    /// Index in the job's result list of the first result in `results` (`?since=`).
    pub results_from: usize,
    /// Finished runs in the order they finished (grid and Monte Carlo jobs).
    pub results: Vec<SweepResult>,
    /// The study's summary line (as sweep prints it), once done (grid and Monte Carlo jobs).
    #[schema(value_type = Option<Object>)]
    pub summary: Option<Summary>,
    /// The tuner's answer (as tune prints it), once done (tune jobs).
    #[schema(value_type = Option<Object>)]
    pub tune: Option<TuneResult>,
    /// The comparison's rows (as `compare` prints them), once done (compare jobs).
    pub compare: Option<CompareResult>,
    /// Why it failed.
    pub error: Option<String>,
    /// Its id in the run notebook's studies, once recorded.
    pub notebook_id: Option<i64>,
    /// Why its study could not be recorded (full disk, read-only file…): the job is `done`,
    /// its answer is here, but the notebook does not have it. `null` otherwise.
    pub notebook_error: Option<String>,
}

/// One job in `GET /api/sweeps`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepListItem {
    /// The id.
    #[schema(minimum = 1)]
    pub id: u64,
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// When it was posted (RFC 3339, UTC).
    pub created_at: String,
}

/// `GET /api/sweeps` answer: the jobs the server holds, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepList {
    /// The jobs (finished ones are kept until newer ones push them out).
    pub jobs: Vec<SweepListItem>,
    /// Jobs that may wait behind the running one.
    pub max_queued: usize,
    /// Threads of the job pool (below the loop's priority).
    #[schema(minimum = 1)]
    pub threads: usize,
}

/// The stream's `{"type": "sweep", …}`: a job's progress (at most a few per second per job,
/// and always once at each status change).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct SweepProgress {
    /// The id.
    pub id: u64,
    /// Grid, Monte Carlo, tune or compare.
    pub kind: JobKind,
    /// Where it is.
    pub status: JobStatus,
    /// Runs done of the total.
    pub progress: Progress,
    /// Results available (`GET /api/sweeps/{id}?since=` with the count you have).
    pub results: usize,
}

/// `GET /api/studies` answer: recorded studies, newest first, without their runs.
#[derive(Debug, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyList {
    /// Newest first, without their runs.
    pub studies: Vec<crate::notebook::StoredStudy>,
    /// Studies in the notebook.
    pub total: u64,
}

/// `DELETE /api/studies/{id}` answer.
#[derive(Debug, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyDeleted {
    /// Study id.
    #[schema(minimum = 1)]
    pub id: i64,
    /// Always true.
    #[schema(schema_with = always_true)]
    pub deleted: bool,
}

fn always_true() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Boolean)
        .enum_values(Some([true]))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::experiment::Experiment;
    use crate::server::sweeps::request::parse_sweep_request;
    use crate::settings::Settings;
    use crate::study::job::JobSpec;
    use crate::study::tune;

    fn sweep_progress() -> SweepProgress {
        SweepProgress {
            id: 2,
            kind: JobKind::Grid,
            status: JobStatus::Running,
            progress: Progress { done: 8, total: 16 },
            results: 8,
        }
    }

    fn settings_json() -> Value {
        serde_json::to_value(Settings::default()).unwrap()
    }

    fn grid_spec() -> JobSpec {
        parse_sweep_request(
            &json!({"vary": [{"param": "kbd", "from": 0, "to": 100, "steps": 3}], "duration": 5}),
            &Settings::default(),
        )
        .unwrap()
    }

    fn job_body(spec: &JobSpec) -> SweepJobBody {
        SweepJobBody {
            id: 2,
            kind: JobKind::Grid,
            status: JobStatus::Done,
            progress: Progress { done: 3, total: 3 },
            created_at: "2026-12-14T10:00:00Z".into(),
            elapsed_s: Some(1.5),
            request: serde_json::to_value(&spec.request).unwrap(),
            kbd_limit: None,
            results_from: 0,
            results: vec![],
            summary: None,
            tune: None,
            compare: None,
            error: None,
            notebook_id: None,
            notebook_error: None,
        }
    }

    #[test]
    fn sweep_progress_and_created_golden() {
        assert_eq!(
            serde_json::to_value(crate::server::protocol::StreamMsg::Sweep(sweep_progress()))
                .unwrap(),
            json!({"type": "sweep", "id": 2, "kind": "grid", "status": "running",
                   "progress": {"done": 8, "total": 16}, "results": 8})
        );
        assert_eq!(
            serde_json::to_value(SweepCreated {
                id: 2,
                kind: JobKind::Tune,
                status: JobStatus::Queued,
                total: 45
            })
            .unwrap(),
            json!({"id": 2, "kind": "tune", "status": "queued", "total": 45})
        );
    }

    #[test]
    fn sweep_job_golden() {
        let spec = grid_spec();
        let mut body = serde_json::to_value(job_body(&spec)).unwrap();
        assert_eq!(body["request"]["settings"], settings_json());
        body["request"]["settings"] = json!("…");
        assert_eq!(
            body,
            json!({
                "id": 2, "kind": "grid", "status": "done",
                "progress": {"done": 3, "total": 3},
                "created_at": "2026-12-14T10:00:00Z", "elapsed_s": 1.5,
                "request": {
                    "kind": "grid",
                    "vary": [{"param": "kbd", "from": 0.0, "to": 100.0, "steps": 3}],
                    "monte_carlo": null, "duration": 5.0, "trajectory": "cubic",
                    "start_q": [0.0, 0.0],
                    "motions": ["cubic@0,0", "cubic@1,1", "circle@0,0"],
                    "aggregate": "worst", "settings": "…", "tune": null
                },
                "kbd_limit": null, "results_from": 0, "results": [],
                "summary": null, "tune": null, "compare": null, "error": null,
                "notebook_id": null,
                "notebook_error": null
            })
        );
        let tune = parse_sweep_request(
            &json!({"vary": [{"param": "kbd", "from": 0, "to": 100}], "tune": {}}),
            &Settings::default(),
        )
        .unwrap();
        assert_eq!(
            serde_json::to_value(&tune.request).unwrap()["tune"],
            json!({"objective": "settling_time", "max_tau": null, "max_tip_dev": null,
                   "margin": 0.2, "rounds": 4})
        );
        assert_eq!(tune.request.vary[0].steps, tune::DEFAULT_GRID_1D);
        let js =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/js/protocol.js"))
                .unwrap();
        let keys = |v: &Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        let listed = |name: &str| {
            let mut k = crate::server::protocol::golden::js_list(&js, name);
            k.sort();
            k
        };
        assert_eq!(listed("SWEEP_JOB_KEYS"), keys(&body), "SWEEP_JOB_KEYS");
        let mut progress = keys(&serde_json::to_value(sweep_progress()).unwrap());
        progress.retain(|k| k != "type");
        assert_eq!(
            listed("SWEEP_PROGRESS_KEYS"),
            progress,
            "SWEEP_PROGRESS_KEYS"
        );
    }

    #[test]
    fn compare_golden() {
        use crate::study::compare::{
            Candidate, CompareResult, CompareRow, NominalMetrics, SpreadMetrics,
        };
        let row = CompareRow {
            candidate: Candidate {
                name: "lqg".into(),
                label: "LQG (default weights)".into(),
                patch: json!({"law": "lqg"}),
            },
            unavailable: None,
            nominal: Some(NominalMetrics {
                settling_time_s: Some(1.5),
                settling_time_abs_s: None,
                peak_base_excursion_m: 0.004,
                max_abs_tau_nm: 2.5,
                max_track_err_rad: 0.01,
                residual_energy_m2s: Some(1e-6),
                stable: true,
            }),
            spread: Some(SpreadMetrics {
                plants: 2,
                p95_settling_time_s: Some(2.0),
                p95_settling_time_abs_s: None,
                p95_peak_base_excursion_m: Some(0.005),
                fraction_unstable: 0.5,
            }),
            law: Some(crate::control::Law::Lqg),
            past_edge: false,
            best: true,
            commands: vec!["active-damping simulate --law lqg".into()],
            sweep_command: None,
        };
        let r = CompareResult {
            rows: vec![row],
            motions: crate::study::motion::MotionSet::default(),
            evaluations: 9,
        };
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(
            v,
            json!({
                "rows": [{
                    "candidate": {"name": "lqg", "label": "LQG (default weights)",
                                  "patch": {"law": "lqg"}},
                    "unavailable": null,
                    "nominal": {"settling_time_s": 1.5, "settling_time_abs_s": null,
                                "peak_base_excursion_m": 0.004, "max_abs_tau_Nm": 2.5,
                                "max_track_err_rad": 0.01, "residual_energy_m2s": 1e-6,
                                "stable": true},
                    "spread": {"plants": 2, "p95_settling_time_s": 2.0,
                               "p95_settling_time_abs_s": null,
                               "p95_peak_base_excursion_m": 0.005, "fraction_unstable": 0.5},
                    "law": "lqg", "past_edge": false, "best": true,
                    "commands": ["active-damping simulate --law lqg"],
                    "sweep_command": null
                }],
                "motions": {"motions": ["cubic@0,0", "cubic@1,1", "circle@0,0"],
                            "aggregate": "worst"},
                "evaluations": 9
            })
        );
        let js =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/web/js/protocol.js"))
                .unwrap();
        let keys = |v: &Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        let listed = |name: &str| {
            let mut k = crate::server::protocol::golden::js_list(&js, name);
            k.sort();
            k
        };
        let row = &v["rows"][0];
        assert_eq!(listed("COMPARE_ROW_KEYS"), keys(row), "COMPARE_ROW_KEYS");
        assert_eq!(
            listed("COMPARE_NOMINAL_KEYS"),
            keys(&row["nominal"]),
            "COMPARE_NOMINAL_KEYS"
        );
        assert_eq!(
            listed("COMPARE_SPREAD_KEYS"),
            keys(&row["spread"]),
            "COMPARE_SPREAD_KEYS"
        );
    }

    #[test]
    fn compare_request_echo_golden() {
        let spec = parse_sweep_request(
            &json!({"kind": "compare", "runs": 2, "motions": ["cubic@0,0"],
                    "candidates": [{"name": "pd", "patch": {"damping": false}}]}),
            &Settings::default(),
        )
        .unwrap();
        assert_eq!(spec.kind(), JobKind::Compare);
        assert_eq!(spec.total(), 3);
        let mut req = serde_json::to_value(&spec.request).unwrap();
        req["settings"] = json!("…");
        assert_eq!(
            req,
            json!({
                "kind": "compare", "vary": [],
                "monte_carlo": {"runs": 2, "seed": 0, "spread": [
                    {"param": "base_stiffness", "fraction": 0.2},
                    {"param": "mhat", "fraction": 0.3},
                    {"param": "friction_scale", "fraction": 0.5}]},
                "duration": 30.0, "trajectory": "cubic", "start_q": [0.0, 0.0],
                "motions": ["cubic@0,0"], "aggregate": "worst", "settings": "…", "tune": null,
                "candidates": [{"name": "pd", "label": "pd", "patch": {"damping": false}}]
            })
        );
        // The defaults: the CLI's five candidates and plants.
        let d = parse_sweep_request(&json!({"kind": "compare"}), &Settings::default()).unwrap();
        let want = crate::study::compare::CompareSpec::default();
        match &d.work {
            crate::study::job::Work::Compare(c) => {
                assert_eq!(c.candidates, want.candidates);
                assert_eq!(c.plants, want.plants);
                assert_eq!(c.motions, want.motions);
            }
            other => panic!("not a comparison: {other:?}"),
        }
    }

    #[test]
    fn sweep_list_golden() {
        let item = SweepListItem {
            id: 3,
            kind: JobKind::MonteCarlo,
            status: JobStatus::Queued,
            progress: Progress { done: 0, total: 8 },
            created_at: "2026-12-14T10:00:00Z".into(),
        };
        assert_eq!(
            serde_json::to_value(SweepList {
                jobs: vec![item],
                max_queued: 4,
                threads: 2
            })
            .unwrap(),
            json!({"jobs": [{"id": 3, "kind": "monte_carlo", "status": "queued",
                             "progress": {"done": 0, "total": 8},
                             "created_at": "2026-12-14T10:00:00Z"}],
                   "max_queued": 4, "threads": 2})
        );
    }

    #[test]
    fn studies_golden() {
        let study = crate::notebook::StoredStudy {
            id: 7,
            record: crate::notebook::StudyRecord {
                started_at: "2026-12-14T10:00:00Z".into(),
                source: crate::notebook::StudySource::Cli,
                kind: "grid".into(),
                runs: 3,
                request: json!({"command": "sweep"}),
                answer: json!({"summary": true}),
            },
            results: None,
        };
        assert_eq!(
            serde_json::to_value(StudyList {
                studies: vec![study],
                total: 1
            })
            .unwrap(),
            json!({"studies": [{"id": 7, "started_at": "2026-12-14T10:00:00Z",
                                "source": "cli", "kind": "grid", "runs": 3,
                                "request": {"command": "sweep"},
                                "answer": {"summary": true}}],
                   "total": 1})
        );
        assert_eq!(
            serde_json::to_value(StudyDeleted {
                id: 7,
                deleted: true
            })
            .unwrap(),
            json!({"id": 7, "deleted": true})
        );
    }

    #[test]
    fn result_row_golden() {
        let report = Experiment {
            duration: 0.1,
            ..Default::default()
        }
        .run(|_| {});
        let row = SweepResult {
            index: 1,
            vary: [("kbd".to_string(), 40.0)].into(),
            stability: crate::study::stability::Stability::Undetermined,
            past_edge: None,
            motions: Vec::new(),
            metrics: report.metrics,
        };
        let v = serde_json::to_value(&row).unwrap();
        assert_eq!(v["index"], 1);
        assert_eq!(v["vary"], json!({"kbd": 40.0}));
        assert_eq!(v["stability"], "undetermined");
        let mut metrics = serde_json::to_value(report.metrics).unwrap();
        let mut want = json!({"index": 1, "vary": {"kbd": 40.0}, "stability": "undetermined"});
        want.as_object_mut()
            .unwrap()
            .append(metrics.as_object_mut().unwrap());
        assert_eq!(
            v, want,
            "the metrics flattened beside index, vary, stability"
        );
    }
}
