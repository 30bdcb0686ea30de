//! When a long-running command stops: Ctrl-C, or after `--duration-s` when given.

use std::time::Duration;

/// Resolves at Ctrl-C or after `duration_s` seconds, whichever comes first.
pub async fn until_stopped(duration_s: Option<f64>) {
    let timer = async {
        match duration_s {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s.max(0.0))).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = timer => {},
        r = tokio::signal::ctrl_c() => {
            if let Err(e) = r {
                tracing::error!("waiting for Ctrl-C: {e}");
            }
            tracing::info!("interrupted: stopping");
        }
    }
}
