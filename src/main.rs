//! The `active-damping` binary: parse the command line and call into the library.

use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;

use anyhow::Context;
use clap::{CommandFactory, Parser, error::ErrorKind};

use active_damping::cli::{Cli, Command, ServeArgs, SimulateArgs, SweepArgs};
use active_damping::experiment::{CSV_HEADER, csv_row};
use active_damping::sweep;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command.unwrap_or(Command::Serve(ServeArgs::default())) {
        Command::Serve(args) => active_damping::server::main(args),
        Command::Simulate(args) => simulate(args),
        Command::Sweep(args) => run_sweep(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let exp = args.experiment.experiment();
    let mut csv = match &args.csv {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut w = BufWriter::new(f);
            writeln!(w, "{CSV_HEADER}")?;
            Some(w)
        }
        None => None,
    };
    let mut rrd = match &args.rrd {
        Some(path) => Some(active_damping::server::telemetry::RrdWriter::create(
            path, &exp,
        )?),
        None => None,
    };
    let mut line = String::with_capacity(256);
    let mut io_error = None;
    let report = exp.run(|s| {
        if let Some(w) = csv.as_mut() {
            line.clear();
            csv_row(s, &mut line);
            if let Err(e) = writeln!(w, "{line}") {
                io_error.get_or_insert(e);
            }
        }
        if let Some(r) = rrd.as_mut() {
            r.push(s);
        }
    });
    if let Some(e) = io_error {
        return Err(e).context("writing the CSV");
    }
    if let Some(mut w) = csv {
        w.flush().context("writing the CSV")?;
    }
    if let Some(r) = rrd {
        r.finish()?;
    }
    if let Some(t) = report.metrics.diverged_at_s {
        eprintln!("run diverged at t = {t:.3} s; metrics below cover the run up to then");
    }
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<()> {
    if let Err((flag, msg)) = args.validate() {
        Cli::command()
            .error(
                ErrorKind::ValueValidation,
                format!("invalid value for '{flag}': {msg}"),
            )
            .exit();
    }
    let base = args.experiment.experiment();
    let values = args.values();
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(values.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let param = args.param;
    let points = sweep::run(&base, &values, |e, v| param.apply(e, v), || bar.inc(1));
    bar.finish_and_clear();
    let mut out = std::io::stdout().lock();
    for p in &points {
        let mut v = serde_json::to_value(p)?;
        v["param"] = serde_json::to_value(param)?;
        writeln!(out, "{v}")?;
    }
    let mut summary = serde_json::to_value(sweep::summarize(&points))?;
    summary["param"] = serde_json::to_value(param)?;
    writeln!(out, "{summary}")?;
    Ok(())
}
