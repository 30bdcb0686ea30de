//! `agile-station task`: start a task on a robot and, by default, wait for its outcome.

use agile_shared::config::StationConfig;
use agile_shared::keyexpr::RobotId;
use agile_station::task::{run_task, TaskRequest};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `task`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot id.
    #[arg(long)]
    robot: String,
    /// The part on the table (a name the robot's catalog or part files know).
    #[arg(long)]
    part: String,
    /// Goal position on the table, `X,Y` in metres (base frame).
    #[arg(long, value_delimiter = ',', default_values_t = [0.45, 0.0], allow_negative_numbers = true)]
    goal: Vec<f64>,
    /// Goal yaw of the part's major axis (degrees, base frame; modulo 180: an axis has no
    /// direction). Round or square parts, with no major axis, are placed at any yaw.
    #[arg(long, default_value_t = 0.0)]
    yaw_deg: f64,
    /// The station TOML file (`[zenoh]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// How long to wait for the outcome (s); 0: return once the robot has accepted the task.
    #[arg(long, default_value_t = 120.0)]
    wait_s: f64,
}

/// Starts the task and prints the robot's answer, then its outcome; a refusal, a failed
/// task or no outcome in time is an error (exit 1).
pub fn run(a: &Args) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let robot =
        RobotId::new(a.robot.clone()).map_err(|e| anyhow::anyhow!("--robot {}: {e}", a.robot))?;
    let &[x, y] = a.goal.as_slice() else {
        bail!(
            "--goal takes X,Y (two numbers, metres), got {} values",
            a.goal.len()
        );
    };
    if !(x.is_finite() && y.is_finite() && a.yaw_deg.is_finite()) {
        bail!("--goal and --yaw-deg must be finite numbers");
    }
    if !(0.0..=3600.0).contains(&a.wait_s) {
        bail!("--wait-s must be in 0..=3600 (got {})", a.wait_s);
    }
    let req = TaskRequest {
        part: a.part.clone(),
        goal_xy_m: [x, y],
        goal_yaw_rad: a.yaw_deg.to_radians(),
    };
    let wait = (a.wait_s > 0.0).then(|| Duration::from_secs_f64(a.wait_s));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let (reply, end) = rt.block_on(run_task(
        &cfg.zenoh,
        &robot,
        &req,
        Duration::from_secs(10),
        wait,
    ))?;
    println!("{robot}: {}", reply.detail);
    if let Some(end) = end {
        println!(
            "{robot}: task {} ended: {} after {:.1} s",
            end.task_id, end.outcome, end.duration_s
        );
        if end.outcome != "success" {
            bail!("task {} on {robot} failed: {}", end.task_id, end.outcome);
        }
    }
    Ok(())
}
