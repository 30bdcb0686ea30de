//! What every Agile-VLA binary does the same way at start and stop (feature `cli`): tracing to
//! stderr with one default filter, and waiting for the end of a long-running command.

use std::time::Duration;

/// The log filter when `RUST_LOG` is unset: our info, the libraries' warnings. The Zenoh
/// orchestrator's "Scouting delay elapsed" is a peer's start-up wait for endpoints that are not
/// up yet (every one-shot query against a station says it), not a fault: errors only.
pub const DEFAULT_LOG_FILTER: &str =
    "info,ort=warn,zenoh=warn,zenoh::net::runtime::orchestrator=error";

/// Logs to stderr, filtered by `RUST_LOG` or [`DEFAULT_LOG_FILTER`].
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

/// Why a long-running command stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// Its `--duration-s` ran out.
    Duration,
    /// Ctrl-C (SIGINT).
    Interrupt,
    /// SIGTERM: what systemd, docker and podman send.
    Terminate,
}

/// Resolves at Ctrl-C, SIGTERM, or after `duration_s` seconds, whichever comes first.
pub async fn until_stopped(duration_s: Option<f64>) -> StopReason {
    let timer = async {
        match duration_s {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s.max(0.0))).await,
            None => std::future::pending().await,
        }
    };
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::warn!("not listening for SIGTERM: {e}");
                std::future::pending::<()>().await;
            }
        }
    };
    let reason = tokio::select! {
        _ = timer => StopReason::Duration,
        r = tokio::signal::ctrl_c() => {
            if let Err(e) = r {
                tracing::error!("waiting for Ctrl-C: {e}");
            }
            StopReason::Interrupt
        }
        _ = terminate => StopReason::Terminate,
    };
    if reason != StopReason::Duration {
        tracing::info!("{reason:?}: stopping");
    }
    reason
}
