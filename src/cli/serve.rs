//! `active-damping serve`: tracing, the bearer token, the async runtime and the signals around
//! `server::run`, and the bounded orderly shutdown after Ctrl-C or SIGTERM.

use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

use anyhow::Context;
use tokio::net::TcpListener;

use super::ServeArgs;
use super::shared::{notebook_path, settings_or_exit};
use crate::server::{self, ServerOptions};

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

/// Runs `serve`: bind, print the URLs, serve until Ctrl-C or SIGTERM.
pub fn serve(args: ServeArgs) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,tower_http=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let rerun = args.rerun_options().map_err(|e| anyhow::anyhow!(e))?;
    let settings = settings_or_exit(&args.settings);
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
            edges: args.edges == "on",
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
