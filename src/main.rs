//! The `active-damping` binary: parse the command line, hand each command to its driver in the
//! library (`cli::serve`, `cli::simulate`, `cli::analyze`, `cli::study_run`) and turn the
//! result into the exit code.

use std::process::ExitCode;

use clap::Parser;

use active_damping::cli::{
    self, Cli, Command, CompareArgs, MergeArgs, ServeArgs, SweepArgs, TuneArgs, experiment_or_exit,
    notebook_path, study_run, usage_error,
};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli
        .command
        .unwrap_or_else(|| Command::Serve(ServeArgs::default()))
    {
        Command::Serve(args) => cli::serve(args),
        Command::Simulate(args) => cli::simulate(args),
        Command::Sweep(args) => run_sweep(args),
        Command::Analyze(args) => cli::analyze(args),
        Command::Merge(args) => merge(args),
        Command::Tune(args) => tune(args),
        Command::Compare(args) => compare(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<()> {
    let base = experiment_or_exit(&args.experiment);
    let plan = args
        .plan(base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    let shard = args
        .shard()
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    study_run::sweep(&plan, shard, args.db.as_ref().and_then(notebook_path))
}

fn merge(args: MergeArgs) -> anyhow::Result<()> {
    study_run::merge(&args.files)
}

fn tune(args: TuneArgs) -> anyhow::Result<()> {
    let base = experiment_or_exit(&args.experiment);
    let spec = args
        .spec(&base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    study_run::tune(&base, &spec, args.db.as_ref().and_then(notebook_path))
}

fn compare(args: CompareArgs) -> anyhow::Result<()> {
    let base = experiment_or_exit(&args.experiment);
    let spec = args
        .spec(&base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    study_run::compare(&base, &spec, args.db.as_ref().and_then(notebook_path))
}
