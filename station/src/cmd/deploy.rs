//! `agile-station deploy` and `agile-station rollback`.

use agile_shared::config::StationConfig;
use agile_shared::keyexpr::RobotId;
use agile_station::deploy;
use agile_station::registry::key::StationKey;
use agile_station::registry::Registry;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `deploy`.
#[derive(clap::Args)]
pub struct DeployArgs {
    /// A registry version, or an .onnx file with its manifest beside it (registered first).
    #[arg(long)]
    model: String,
    /// The robot id.
    #[arg(long)]
    robot: String,
    /// The station TOML file (`[zenoh]`, `[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// How long to wait for the robot's verdict (s).
    #[arg(long, default_value_t = 20.0)]
    timeout_s: f64,
}

/// Arguments of `rollback`.
#[derive(clap::Args)]
pub struct RollbackArgs {
    /// The robot id.
    #[arg(long)]
    robot: String,
    /// The station TOML file (`[zenoh]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// How long to wait for the robot's answer (s).
    #[arg(long, default_value_t = 10.0)]
    timeout_s: f64,
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

fn robot(id: &str) -> Result<RobotId> {
    RobotId::new(id.to_string()).map_err(|e| anyhow::anyhow!("--robot {id}: {e}"))
}

fn timeout(s: f64) -> Duration {
    Duration::from_secs_f64(s.clamp(0.5, 600.0))
}

/// Pushes a model and prints the robot's verdict; a refusal is an error (exit 1).
pub fn run_deploy(a: &DeployArgs) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let robot = robot(&a.robot)?;
    let key = StationKey::load_or_create(&cfg.registry.key_path)?;
    let reg = Registry::open(&cfg.registry.dir)?;
    let entry = reg.resolve(&a.model, &key)?;
    println!(
        "pushing {} ({} bytes) to {robot} …",
        entry.manifest.version,
        std::fs::metadata(entry.model_path()).map_or(0, |m| m.len())
    );
    let reply = runtime()?.block_on(deploy::deploy(
        &cfg.zenoh,
        &robot,
        &entry,
        &key,
        timeout(a.timeout_s),
    ))?;
    if reply.accepted {
        println!("{robot}: accepted — {}", reply.detail);
        Ok(())
    } else {
        bail!(
            "{robot} refused {}: {} check failed: {} ({} keeps running)",
            entry.manifest.version,
            reply.failed_check.as_deref().unwrap_or("?"),
            reply.detail,
            reply.running_version
        )
    }
}

/// Asks a robot to roll back and prints its answer; a refusal is an error (exit 1).
pub fn run_rollback(a: &RollbackArgs) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let robot = robot(&a.robot)?;
    let reply = runtime()?.block_on(deploy::rollback(&cfg.zenoh, &robot, timeout(a.timeout_s)))?;
    if reply.ok {
        println!("{robot}: {}", reply.detail);
        Ok(())
    } else {
        bail!("{robot}: {}", reply.detail)
    }
}
