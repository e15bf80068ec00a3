//! What every command's driver shares: clap's usage error for a value the parser let through,
//! the experiment and settings of the flags, and the notebook file of `--db`.

use std::path::Path;

use clap::{CommandFactory, error::ErrorKind};

use super::{Cli, ExperimentArgs, SettingsArgs};
use crate::experiment::Experiment;
use crate::notebook::DbTarget;
use crate::settings::{Settings, SettingsError};

/// Exits with clap's usage error (exit code 2) for `flag`.
pub fn usage_error(flag: &str, msg: &str) -> ! {
    Cli::command()
        .error(
            ErrorKind::ValueValidation,
            format!("invalid value for '{flag}': {msg}"),
        )
        .exit()
}

/// Exits with the usage error of the setting `e` names.
fn settings_error(e: SettingsError) -> ! {
    usage_error(&format!("--{}", e.field.replace('_', "-")), &e.to_string())
}

/// The experiment of the flags, or the usage error of the setting that is out of range.
pub fn experiment_or_exit(args: &ExperimentArgs) -> Experiment {
    // The flags were range-checked while parsing; this only fails on a bug.
    args.experiment().unwrap_or_else(|e| settings_error(e))
}

/// The settings of the flags, or the usage error of the setting that is out of range.
pub(crate) fn settings_or_exit(args: &SettingsArgs) -> Settings {
    args.settings().unwrap_or_else(|e| settings_error(e))
}

/// The notebook file of `--db`; says so when `default` has no home directory to live in.
pub fn notebook_path(db: &DbTarget) -> Option<&Path> {
    if *db == DbTarget::NoHome {
        eprintln!(
            "warning: no home directory for the default run notebook; runs are not recorded (pass --db PATH)"
        );
    }
    db.path()
}
