//! The notebook's schema, as versioned migrations (`rusqlite_migration`, tracked in SQLite's
//! `user_version`). Append only: a released migration is never edited, so every older file
//! upgrades step by step, and a file from a newer program is refused instead of damaged.

use rusqlite_migration::{M, Migrations};

/// Version 1: runs (the summary as JSON, with the columns the list filters on), their tags and
/// their traces. Version 2: an index for the trajectory filter and the newest-first order.
/// Version 3: studies (sweep, Monte Carlo and tune jobs) with their runs in brief.
/// Version 4: the server's jobs, from the moment each is accepted (its spec, state and
/// progress), so a restart finds them and their ids are never given out again.
const STEPS: &[&str] = &[
    "CREATE TABLE runs (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        started_at TEXT NOT NULL,
        source TEXT NOT NULL,
        motion TEXT NOT NULL,
        record TEXT NOT NULL CHECK (json_valid(record)),
        note TEXT NOT NULL DEFAULT ''
    );
    CREATE INDEX runs_started_at ON runs (started_at);
    CREATE TABLE run_tags (
        run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
        tag TEXT NOT NULL,
        PRIMARY KEY (run_id, tag)
    ) WITHOUT ROWID;
    CREATE INDEX run_tags_tag ON run_tags (tag);
    CREATE TABLE run_traces (
        run_id INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
        columns TEXT NOT NULL,
        rate_hz REAL NOT NULL,
        data BLOB NOT NULL
    );",
    "CREATE INDEX runs_motion_started_at ON runs (motion, started_at);",
    "CREATE TABLE studies (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        started_at TEXT NOT NULL,
        source TEXT NOT NULL,
        kind TEXT NOT NULL,
        runs INTEGER NOT NULL,
        request TEXT NOT NULL CHECK (json_valid(request)),
        answer TEXT NOT NULL CHECK (json_valid(answer)),
        results TEXT NOT NULL CHECK (json_valid(results))
    );
    CREATE INDEX studies_started_at ON studies (started_at);",
    "CREATE TABLE jobs (
        id INTEGER PRIMARY KEY AUTOINCREMENT,
        created_at TEXT NOT NULL,
        kind TEXT NOT NULL,
        status TEXT NOT NULL,
        done INTEGER NOT NULL DEFAULT 0,
        total INTEGER NOT NULL,
        results INTEGER NOT NULL DEFAULT 0,
        request TEXT NOT NULL CHECK (json_valid(request)),
        error TEXT,
        study_id INTEGER,
        study_error TEXT
    );
    CREATE INDEX jobs_status ON jobs (status);",
];

/// Every migration, oldest first.
pub fn migrations() -> Migrations<'static> {
    Migrations::new(STEPS.iter().map(|s| M::up(s)).collect())
}

/// The first `n` migrations (tests build older files with it).
pub fn first(n: usize) -> Migrations<'static> {
    Migrations::new(STEPS.iter().take(n).map(|s| M::up(s)).collect())
}

/// The schema version this program writes.
pub fn latest_version() -> usize {
    STEPS.len()
}

#[cfg(test)]
mod tests {
    #[test]
    fn migrations_are_valid() {
        super::migrations().validate().unwrap();
    }
}
