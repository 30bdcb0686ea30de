//! `agile-station sessions`: the recorded sessions with duration, message counts, gaps and how
//! each ended; `--repair` rewrites a file cut short so that standard readers open it.

use agile_shared::config::StationConfig;
use agile_station::recorder::inspect::{inspect, SessionInfo};
use agile_station::recorder::repair::repair;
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
    /// Repair these session files cut short (station killed, disk full): the readable messages
    /// into a file with a summary, under the same name; the original kept as `<file>.cut`.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    repair: Vec<PathBuf>,
}

/// What the listing's last column says of a file.
fn state(s: &SessionInfo) -> String {
    let ended = ended(s);
    if s.duplicate_robot_id {
        format!(
            "{ended}; TWO PUBLISHERS AS {}: check for a second edge with this robot_id",
            s.robot
        )
    } else {
        ended
    }
}

/// How the file ended.
fn ended(s: &SessionInfo) -> String {
    match (s.complete, s.end, s.being_written) {
        (true, Some(end), _) => end.describe().to_string(),
        (true, None, _) => "closed".to_string(),
        (false, _, true) => "being written".to_string(),
        (false, _, false) => format!(
            "cut short (recorder killed or out of disk): agile-station sessions --repair {}",
            s.path.display()
        ),
    }
}

pub fn run(a: &Args) -> Result<()> {
    if !a.repair.is_empty() {
        for f in &a.repair {
            let r = repair(f)?;
            println!(
                "repaired {}: {} messages over {:.1} s; the original is {}",
                r.path.display(),
                r.messages,
                r.span_ns.1.saturating_sub(r.span_ns.0) as f64 / 1e9,
                r.original.display()
            );
        }
        return Ok(());
    }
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
                    state(&s)
                );
            }
            // One unreadable file does not hide the others.
            Err(e) => println!("{}: {e}", f.display()),
        }
    }
    Ok(())
}
