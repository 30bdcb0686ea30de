//! The fleet load test: N synthetic cells at a real cell's rates, through one router (mutual
//! TLS, the generated access policy) to one `agile-station serve`, then the recordings read
//! back. `--cells 8,16,32,64` runs one after another to find where it breaks.
//!
//! ```text
//! cargo build -p agile-station --bins
//! cargo run -p agile-station --example fleet_load -- --cells 32 --seconds 60
//! ```

use agile_station::fleet_bench::{run, FleetOptions, FleetReport};
use anyhow::{bail, Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;

/// N synthetic cells through one router to one station; lost messages, one-way latency,
/// station CPU and memory.
#[derive(Parser)]
#[command(
    after_help = "Example:\n  cargo run -p agile-station --example fleet_load -- --cells 8,32 --seconds 30"
)]
struct Args {
    /// Cells per run; several separated by commas run one after another.
    #[arg(long, value_delimiter = ',', default_value = "32")]
    cells: Vec<usize>,
    /// Seconds each run publishes.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Output folder (a run each, and report.json).
    #[arg(long, default_value = "out/fleet")]
    out: PathBuf,
    /// The agile-station binary (default: beside this example's folder, as cargo builds it).
    #[arg(long)]
    station_bin: Option<PathBuf>,
}

fn main() -> Result<()> {
    agile_shared::cli::init_tracing();
    let a = Args::parse();
    if !(1.0..=3600.0).contains(&a.seconds) {
        bail!("--seconds must be in 1..=3600");
    }
    let station_bin = match &a.station_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()?
            .parent()
            .and_then(|examples| examples.parent())
            .map(|debug| debug.join("agile-station"))
            .context("locating agile-station next to this example")?,
    };
    if !station_bin.is_file() {
        bail!(
            "{} not found: `cargo build -p agile-station --bins` first, or pass --station-bin",
            station_bin.display()
        );
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let mut reports: Vec<FleetReport> = Vec::new();
    println!(
        "{:>5} {:>7} {:>10} {:>10} {:>6} {:>6} {:>9} {:>9} {:>9} {:>8} {:>8} {:>6}",
        "cells",
        "s",
        "published",
        "recorded",
        "lost",
        "gaps",
        "p50 ms",
        "p99 ms",
        "max ms",
        "st. CPU",
        "st. MiB",
        "late"
    );
    for &n in &a.cells {
        let dir = a.out.join(format!("cells-{n}"));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        std::fs::create_dir_all(&dir)?;
        let r = rt.block_on(run(&FleetOptions {
            cells: n,
            duration: Duration::from_secs_f64(a.seconds),
            dir,
            station_bin: station_bin.clone(),
        }))?;
        println!(
            "{:>5} {:>7.1} {:>10} {:>10} {:>6} {:>6} {:>9.2} {:>9.2} {:>9.2} {:>8.2} {:>8.0} {:>6}",
            r.cells,
            r.duration_s,
            r.published.values().sum::<u64>(),
            r.recorded.values().sum::<u64>(),
            r.lost,
            r.recorder_gaps,
            r.state_latency_ms[0],
            r.state_latency_ms[1],
            r.state_latency_ms[2],
            r.station_cpu_cores,
            r.station_rss_mib,
            r.late_ticks
        );
        reports.push(r);
    }
    let path = a.out.join("report.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&reports)?)?;
    println!("report: {}", path.display());
    Ok(())
}
