//! `agile-station serve`: the recorder service until Ctrl-C or `--duration-s`.

use agile_shared::config::StationConfig;
use agile_station::serve::serve;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `serve`.
#[derive(clap::Args)]
pub struct Args {
    /// The station TOML file.
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
}

pub fn run(a: &Args) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    // A file-size limit (`ulimit -f`, a container's) must surface as the recorder's write
    // error ("File too large") with its files closed as far as they can be, not as SIGXFSZ
    // killing the process with everything unflushed.
    // SAFETY: signal(2) with SIG_IGN installs no handler code; done before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let sessions = rt.block_on(async {
        let (tx, rx) = tokio::sync::watch::channel(false);
        let mut server = tokio::spawn({
            let cfg = cfg.clone();
            async move { serve(&cfg, rx).await }
        });
        // A server that fails (no network, an unreadable key) ends the process with its
        // cause, rather than idling until a signal.
        tokio::select! {
            _ = agile_shared::cli::until_stopped(a.duration_s) => {}
            ended = &mut server => {
                return ended.context("the serve task")?.map_err(anyhow::Error::from);
            }
        }
        tracing::info!("closing sessions");
        let _ = tx.send(true);
        server
            .await
            .context("the serve task")?
            .map_err(anyhow::Error::from)
    })?;
    for r in &sessions {
        let s = &r.mcap;
        let n: u64 = s.messages.values().sum();
        let gaps: u64 = s.gaps.values().sum();
        println!(
            "{}: {n} messages, {gaps} lost on the way, {} malformed{}",
            s.path.display(),
            s.rejected,
            r.rrd
                .as_ref()
                .map_or(String::new(), |p| format!("; dashboard {}", p.display()))
        );
    }
    Ok(())
}
