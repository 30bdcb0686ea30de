//! `agile-station status`: the robots alive now, with model version and loop metrics.

use agile_shared::config::StationConfig;
use agile_station::fleet::status;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `status`.
#[derive(clap::Args)]
pub struct Args {
    /// The station TOML file (its `[zenoh]` section).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// How long to listen for metrics (s); robots publish them every second.
    #[arg(long, default_value_t = 2.0)]
    listen_s: f64,
}

/// A wire enum as the protocol writes it (`idle`, `tensorrt`).
fn wire_name<T: serde::Serialize + std::fmt::Debug>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|j| j.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{v:?}"))
}

pub fn run(a: &Args) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let listen = Duration::from_secs_f64(a.listen_s.clamp(0.1, 60.0));
    let robots = rt.block_on(status(&cfg.zenoh, listen))?;
    if robots.is_empty() {
        println!("no robots alive");
        return Ok(());
    }
    println!(
        "{:<16} {:<15} {:<22} {:>10} {:>10} {:>7} {:>9} {:>9} {:>11}",
        "robot", "mode", "model", "p99 µs", "max µs", "misses", "T_inf ms", "uptime s", "last seen"
    );
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    for r in robots {
        let seen = r.last_seen_ns.map_or("-".to_string(), |t| {
            format!("{:.1} s ago", now_ns.saturating_sub(t) as f64 / 1e9)
        });
        let mode = r.mode.map_or("-".to_string(), |m| wire_name(&m));
        match &r.metrics {
            Some(m) => println!(
                "{:<16} {:<15} {:<22} {:>10.0} {:>10.0} {:>7} {:>9.2} {:>9.0} {:>11}",
                r.robot,
                mode,
                // The model, and the execution provider it runs on when the robot says.
                match &m.perception.execution_provider {
                    Some(p) => format!("{} ({})", m.model_version, wire_name(p)),
                    None => m.model_version.clone(),
                },
                m.control.period_error_p99_us,
                m.control.period_error_max_us,
                m.control.deadline_misses,
                m.perception.t_inf_p50_ms,
                m.uptime_s,
                seen
            ),
            None => println!(
                "{:<16} {:<15} (alive, no metrics heard in {} s)",
                r.robot, mode, a.listen_s
            ),
        }
    }
    Ok(())
}
