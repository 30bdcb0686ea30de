//! `agile-station sessions`: the recorded sessions with duration, message counts and gaps.

use agile_shared::config::StationConfig;
use agile_station::recorder::inspect::inspect;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `sessions`.
#[derive(clap::Args)]
pub struct Args {
    /// The station TOML file (its `[recorder] dir` is listed).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// List this folder instead of the configured one.
    #[arg(long)]
    dir: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    let dir = match &a.dir {
        Some(d) => d.clone(),
        None => StationConfig::load(&a.config)?.recorder.dir,
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        println!("no sessions in {}", dir.display());
        return Ok(());
    }
    println!(
        "{:<40} {:<10} {:>9} {:>9} {:>6}  state",
        "file", "robot", "duration", "messages", "gaps"
    );
    for f in files {
        match inspect(&f) {
            Ok(s) => {
                let name = f
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into());
                let n: u64 = s.messages.values().sum();
                let gaps: u64 = s.gaps.values().sum();
                println!(
                    "{:<40} {:<10} {:>8.1}s {:>9} {:>6}  {}",
                    name,
                    if s.robot.is_empty() { "?" } else { &s.robot },
                    s.duration_s(),
                    n,
                    gaps,
                    if s.complete {
                        "closed"
                    } else {
                        "cut short (recovered)"
                    }
                );
            }
            // One unreadable file does not hide the others.
            Err(e) => println!("{}: {e}", f.display()),
        }
    }
    Ok(())
}
