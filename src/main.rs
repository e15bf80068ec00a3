//! The `active-damping` binary: parse the command line, set up tracing, the runtime and the
//! token, and call into the library (`server::run`, `Experiment::run`, `study`).

use std::io::{BufWriter, Write};
use std::net::{IpAddr, SocketAddr};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{CommandFactory, Parser, error::ErrorKind};
use tokio::net::TcpListener;

use active_damping::cli::{
    AnalyzeArgs, Cli, Command, MergeArgs, ServeArgs, SimulateArgs, SweepArgs, TuneArgs, study_run,
};
use active_damping::experiment::{CSV_HEADER, Experiment, csv_row};
use active_damping::notebook::Store;
use active_damping::notebook::headless::HeadlessRecorder;
use active_damping::server::{self, ServerOptions};
use active_damping::telemetry::RrdWriter;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli
        .command
        .unwrap_or_else(|| Command::Serve(ServeArgs::default()))
    {
        Command::Serve(args) => serve(args),
        Command::Simulate(args) => simulate(args),
        Command::Sweep(args) => run_sweep(args),
        Command::Analyze(args) => analyze(args),
        Command::Merge(args) => merge(args),
        Command::Tune(args) => tune(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Exits with clap's usage error (exit code 2) for `flag`.
fn usage_error(flag: &str, msg: &str) -> ! {
    Cli::command()
        .error(
            ErrorKind::ValueValidation,
            format!("invalid value for '{flag}': {msg}"),
        )
        .exit()
}

fn experiment(args: &active_damping::cli::ExperimentArgs) -> Experiment {
    // The flags were range-checked while parsing; this only fails on a bug.
    args.experiment().unwrap_or_else(|e| {
        usage_error(&format!("--{}", e.field.replace('_', "-")), &e.to_string())
    })
}

/// 128 bits from the OS's random source, as hex.
fn random_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes)
        .map_err(|e| anyhow::anyhow!("no random source for the token: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down");
}

/// `active-damping serve`: bind, print the URLs, serve until Ctrl-C or SIGTERM.
fn serve(args: ServeArgs) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,tower_http=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let rerun = args.rerun_options().map_err(|e| anyhow::anyhow!(e))?;
    let settings = args.settings.settings().unwrap_or_else(|e| {
        usage_error(&format!("--{}", e.field.replace('_', "-")), &e.to_string())
    });
    let token = match (&args.token, args.bind.is_loopback()) {
        (Some(t), _) => Some(t.clone()),
        (None, true) => None,
        (None, false) => {
            let t = random_token()?;
            println!(
                "Binding to {} (not loopback): mutating requests need 'Authorization: Bearer {t}'",
                args.bind
            );
            Some(t)
        }
    };
    let bind: IpAddr = args.bind;
    let port = args.port;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = TcpListener::bind(SocketAddr::new(bind, port))
            .await
            .with_context(|| format!("binding {bind}:{port}"))?;
        let opts = ServerOptions {
            token,
            allow_hosts: args.allow_hosts,
            rerun,
            settings,
            db: notebook_path(&args.db).map(|p| p.to_path_buf()),
            sweep_threads: args.sweep_threads.map(usize::from),
        };
        let (done_tx, done_rx) = tokio::sync::oneshot::channel::<()>();
        let shutdown = async move {
            shutdown_signal().await;
            let _ = done_tx.send(());
        };
        let mut server = tokio::spawn(server::run(listener, opts, shutdown));
        tokio::select! {
            // The server stopped on its own: an error at start-up or while serving.
            r = &mut server => return r?,
            _ = done_rx => {}
        }
        // After the signal the orderly shutdown gets 1.8 s (in-flight requests 0.5 s, then the
        // loop, the hub and the Rerun flush); past that, exit anyway — with an error, since a
        // `--rerun save=` file may then be incomplete.
        match tokio::time::timeout(Duration::from_millis(1800), server).await {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => Err(e.into()),
            Err(_) => Err(anyhow::anyhow!(
                "shutdown took longer than 1.8 s; exiting anyway (a --rerun save= file may be incomplete)"
            )),
        }
    })?;
    tracing::debug!("server stopped; shutting the runtime down");
    runtime.shutdown_timeout(Duration::from_millis(200));
    tracing::debug!("runtime down");
    Ok(())
}

fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let exp = experiment(&args.experiment);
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
        Some(path) => Some(RrdWriter::create(path, &exp)?),
        None => None,
    };
    // Open the notebook first: a file we cannot write fails before the run, not after it.
    let mut notebook = match args.db.as_ref().and_then(notebook_path) {
        Some(path) => Some((Store::open(path)?, HeadlessRecorder::new(&exp))),
        None => None,
    };
    let mut line = String::with_capacity(256);
    let mut io_error = None;
    let report = exp.run(|s| {
        if let Some((_, rec)) = notebook.as_mut() {
            rec.push(s);
        }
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
    if let Some((mut store, rec)) = notebook {
        let (record, trace) = rec.finish(&report);
        let id = store.insert(&record, &trace)?;
        eprintln!("recorded as run {id} in {}", store.path().display());
    }
    if let Some(t) = report.metrics.diverged_at_s {
        eprintln!("run diverged at t = {t:.3} s; metrics below cover the run up to then");
    }
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<()> {
    let base = experiment(&args.experiment);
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
    let base = experiment(&args.experiment);
    let spec = args
        .spec(&base)
        .unwrap_or_else(|(flag, msg)| usage_error(&flag, &msg));
    study_run::tune(&base, &spec, args.db.as_ref().and_then(notebook_path))
}

fn analyze(args: AnalyzeArgs) -> anyhow::Result<()> {
    let settings = args.settings.settings().unwrap_or_else(|e| {
        usage_error(&format!("--{}", e.field.replace('_', "-")), &e.to_string())
    });
    let analysis = active_damping::analysis::analyze(&settings, &args.request());
    let report = active_damping::analysis::Report { analysis, settings };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// The notebook file of `--db`; says so when `default` has no home directory to live in.
fn notebook_path(db: &active_damping::notebook::DbTarget) -> Option<&std::path::Path> {
    if *db == active_damping::notebook::DbTarget::NoHome {
        eprintln!(
            "warning: no home directory for the default run notebook; runs are not recorded (pass --db PATH)"
        );
    }
    db.path()
}
