//! The run notebook: every run (live or headless) recorded in a local SQLite file with its
//! settings, metrics and 50 Hz traces, and read back for the runs table, the CSV and the
//! experiment card. Pure of server concerns: no threads, channels or HTTP here (the server's
//! `runs` module owns those: the handlers and the notebook thread).
//!
//! Files: `record` (what a run is), `store` (the file: open, insert, list, annotate, delete),
//! `migrations` (the schema), `recorder` (cuts the live loop's batches into runs), `card` (the
//! self-contained HTML card), `headless` (recording a `simulate` run), `studies` (sweep, Monte
//! Carlo and tune jobs), `jobs` (the server's jobs from the moment each is accepted).

pub mod card;
pub mod headless;
pub mod jobs;
pub mod migrations;
pub mod record;
pub mod recorder;
pub mod store;
pub mod studies;

use std::path::PathBuf;
use std::sync::LazyLock;

use serde_json::Value;

pub use record::{EndReason, RunFault, RunRecord, Source, StartState, Trace};
pub use store::{ListQuery, Page, Sort, Store, StoreError, StoredRun};
pub use studies::{StoredStudy, StudyRecord, StudySource};

/// File name of the notebook in the user's data directory.
pub const FILE_NAME: &str = "notebook.sqlite";
/// Longest note [characters].
pub const MAX_NOTE_CHARS: usize = 2000;
/// Most tags per run.
pub const MAX_TAGS: usize = 16;
/// Longest tag [characters].
pub const MAX_TAG_CHARS: usize = 32;

/// The default notebook: `notebook.sqlite` in the user's data directory
/// (`$XDG_DATA_HOME/active-damping/` or `~/.local/share/active-damping/` on Linux,
/// `~/Library/Application Support/active-damping/` on macOS); `None` when the platform
/// has no home directory.
pub fn default_path() -> Option<PathBuf> {
    directories::ProjectDirs::from("", "", "active-damping").map(|d| d.data_dir().join(FILE_NAME))
}

/// Where to keep the notebook, as `--db` reads: `none` (off), or a path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DbTarget {
    /// No notebook.
    Off,
    /// This file.
    File(PathBuf),
    /// `default`, but the platform has no home directory: off (the binary says so).
    NoHome,
}

impl DbTarget {
    /// `--db VALUE`: `none` is off, `default` is [`default_path`], anything else a path.
    pub fn parse(value: &str) -> Result<Self, String> {
        match value.trim() {
            "" => Err("empty; allowed: none | default | PATH".into()),
            "none" => Ok(Self::Off),
            "default" => Ok(default_path().map_or(Self::NoHome, Self::File)),
            p => Ok(Self::File(PathBuf::from(p))),
        }
    }

    /// The file, if any.
    pub fn path(&self) -> Option<&std::path::Path> {
        match self {
            Self::Off | Self::NoHome => None,
            Self::File(p) => Some(p),
        }
    }
}

/// A rejected note or tag list: the field, what is wrong, what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotationError {
    /// `note`, `tags` or `tags[i]`.
    pub field: String,
    /// What is wrong.
    pub message: String,
    /// What is allowed.
    pub allowed: String,
}

fn bad(
    field: impl Into<String>,
    message: impl Into<String>,
    allowed: impl Into<String>,
) -> AnnotationError {
    AnnotationError {
        field: field.into(),
        message: message.into(),
        allowed: allowed.into(),
    }
}

/// The allowed note, in words.
pub fn note_allowed() -> String {
    format!(
        "a string of at most {MAX_NOTE_CHARS} characters (no control characters but newline and tab)"
    )
}

/// The allowed tags, in words.
pub fn tags_allowed() -> String {
    format!(
        "at most {MAX_TAGS} tags, each 1 to {MAX_TAG_CHARS} characters of A-Z a-z 0-9 - _ . : + ="
    )
}

/// Checks a note.
pub fn validate_note(v: &Value) -> Result<String, AnnotationError> {
    let Some(s) = v.as_str() else {
        return Err(bad("note", "note must be a string", note_allowed()));
    };
    if s.chars().count() > MAX_NOTE_CHARS {
        return Err(bad(
            "note",
            format!("note is longer than {MAX_NOTE_CHARS} characters"),
            note_allowed(),
        ));
    }
    if s.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
        return Err(bad(
            "note",
            "note contains a control character",
            note_allowed(),
        ));
    }
    Ok(s.to_string())
}

/// Checks a tag list; returns it sorted without duplicates.
pub fn validate_tags(v: &Value) -> Result<Vec<String>, AnnotationError> {
    let Some(a) = v.as_array() else {
        return Err(bad(
            "tags",
            "tags must be an array of strings",
            tags_allowed(),
        ));
    };
    if a.len() > MAX_TAGS {
        return Err(bad(
            "tags",
            format!("{} tags; at most {MAX_TAGS}", a.len()),
            tags_allowed(),
        ));
    }
    let mut tags = Vec::with_capacity(a.len());
    for (i, t) in a.iter().enumerate() {
        let field = format!("tags[{i}]");
        let Some(t) = t.as_str() else {
            return Err(bad(field, "a tag must be a string", tags_allowed()));
        };
        let n = t.chars().count();
        let ok_char = |c: char| c.is_ascii_alphanumeric() || "-_.:+=".contains(c);
        if n == 0 || n > MAX_TAG_CHARS || !t.chars().all(ok_char) {
            return Err(bad(
                field,
                format!("tag {t:?} is not allowed"),
                tags_allowed(),
            ));
        }
        tags.push(t.to_string());
    }
    tags.sort();
    tags.dedup();
    Ok(tags)
}

/// The keys a list can be sorted by ([`sort_keys`], computed once).
pub static SORT_KEYS: LazyLock<Vec<String>> = LazyLock::new(sort_keys);

/// The keys a list can be sorted by: `started_at`, `duration_s`, and every scalar of the
/// record's `live`, `twin`, `improvement_pct` and `settings` objects as `live.settling_time_s`
/// (pairs as `settings.kp[0]`), derived from the record's own serialisation.
pub fn sort_keys() -> Vec<String> {
    let sample = RunRecord::example();
    let v = serde_json::to_value(&sample).expect("a record serialises");
    let mut keys = vec!["started_at".to_string(), "duration_s".to_string()];
    for group in ["live", "twin", "improvement_pct", "settings"] {
        if let Some(o) = v[group].as_object() {
            for (k, x) in o {
                match x {
                    Value::Array(a) => {
                        keys.extend((0..a.len()).map(|i| format!("{group}.{k}[{i}]")));
                    }
                    Value::Object(_) => {}
                    _ => keys.push(format!("{group}.{k}")),
                }
            }
        }
    }
    keys
}

/// The order of `key` (one of [`SORT_KEYS`]).
pub fn sort_of(key: &str, descending: bool) -> Option<Sort> {
    if !SORT_KEYS.iter().any(|k| k == key) {
        return None;
    }
    let path = (key != "started_at").then(|| format!("$.{key}"));
    Some(Sort { path, descending })
}
