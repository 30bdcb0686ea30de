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
    pub(crate) model: String,
    /// The cells: one robot id, or several separated by commas (pushed at once, a verdict each).
    #[arg(
        long,
        value_delimiter = ',',
        required_unless_present = "all",
        conflicts_with = "all"
    )]
    pub(crate) robot: Vec<String>,
    /// Every cell alive now (their liveliness tokens, as `status` lists them).
    #[arg(long)]
    pub(crate) all: bool,
    /// The station TOML file (`[zenoh]`, `[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    pub(crate) config: PathBuf,
    /// How long to wait for the robot's verdict (s).
    #[arg(long, default_value_t = 20.0)]
    pub(crate) timeout_s: f64,
}

/// Arguments of `rollback`, and of any command to one robot that waits for its answer.
#[derive(clap::Args)]
pub struct RollbackArgs {
    /// The robot id.
    #[arg(long)]
    pub(crate) robot: String,
    /// The station TOML file (`[zenoh]`).
    #[arg(long, default_value = "configs/station.toml")]
    pub(crate) config: PathBuf,
    /// How long to wait for the robot's answer (s).
    #[arg(long, default_value_t = 10.0)]
    pub(crate) timeout_s: f64,
}

pub(crate) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

pub(crate) fn robot(id: &str) -> Result<RobotId> {
    RobotId::new(id.to_string()).map_err(|e| anyhow::anyhow!("--robot {id}: {e}"))
}

pub(crate) fn timeout(s: f64) -> Duration {
    Duration::from_secs_f64(s.clamp(0.5, 600.0))
}

/// Pushes a model to each cell and prints each verdict; a refusal or a cell that gave none is
/// an error (exit 1) once every cell has answered or timed out.
pub fn run_deploy(a: &DeployArgs) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let key = StationKey::load_or_create(&cfg.registry.key_path)?;
    let reg = Registry::open(&cfg.registry.dir)?;
    let entry = reg.resolve(&a.model, &key)?;
    let rt = runtime()?;
    let robots: Vec<RobotId> = if a.all {
        let alive = rt.block_on(agile_station::fleet::status(
            &cfg.zenoh,
            Duration::from_secs(1),
        ))?;
        if alive.is_empty() {
            bail!("--all: no robot is alive (`agile-station status` lists them)");
        }
        alive
            .iter()
            .map(|r| robot(&r.robot))
            .collect::<Result<_>>()?
    } else {
        a.robot.iter().map(|r| robot(r)).collect::<Result<_>>()?
    };
    let version = &entry.manifest.version;
    println!(
        "pushing {version} ({} bytes) to {} …",
        std::fs::metadata(entry.model_path()).map_or(0, |m| m.len()),
        robots
            .iter()
            .map(RobotId::as_str)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let verdicts = rt.block_on(deploy::deploy_to(
        &cfg.zenoh,
        &robots,
        &entry,
        &key,
        timeout(a.timeout_s),
    ))?;
    let mut failed = Vec::new();
    for v in &verdicts {
        let robot = &v.robot;
        let line = match &v.result {
            Ok(r) if r.accepted => {
                println!("{robot}: accepted — {}", r.detail);
                continue;
            }
            Ok(r) => format!(
                "{robot} refused {version}: {} check failed: {} ({} keeps running)",
                r.failed_check.as_deref().unwrap_or("?"),
                r.detail,
                r.running_version
            ),
            Err(e) => format!(
                "{robot}: no verdict: {}",
                agile_shared::error_chain::one_line(e)
            ),
        };
        if verdicts.len() > 1 {
            eprintln!("{line}");
        }
        failed.push(line);
    }
    match failed.len() {
        0 => Ok(()),
        // One cell: its own line is the error, as it always was.
        _ if verdicts.len() == 1 => bail!("{}", failed[0]),
        n => bail!(
            "{} of {} cells run {version}; {n} did not: {}",
            verdicts.len() - n,
            verdicts.len(),
            verdicts
                .iter()
                .filter(|v| !matches!(&v.result, Ok(r) if r.accepted))
                .map(|v| v.robot.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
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
