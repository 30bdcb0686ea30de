//! `agile-station deploy` and `agile-station rollback`.

use agile_shared::config::StationConfig;
use agile_shared::keyexpr::RobotId;
use agile_shared::wire::ShadowStatus;
use agile_station::deploy;
use agile_station::registry::key::StationKey;
use agile_station::registry::Registry;
use agile_station::shadow::ShadowWatch;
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
    /// Deploy in shadow: the model runs beside the live one on the same frames without acting,
    /// and the robot's `[deploy.shadow]` rule promotes or rolls it back; waits for that verdict
    /// (one robot; `agile-station serve` must be recording, or the robot drops the shadow).
    #[arg(long, conflicts_with = "all")]
    pub(crate) shadow: bool,
    /// With --shadow: return once the robot took the model in shadow, without its verdict.
    #[arg(long, requires = "shadow")]
    pub(crate) no_wait: bool,
    /// With --shadow: how long to wait for the verdict (s).
    #[arg(long, default_value_t = 900.0, requires = "shadow")]
    pub(crate) verdict_timeout_s: f64,
    /// With --shadow: read the robot's metrics this long before the push, to print its
    /// deadline misses and inference time without the shadow beside those with it (0: skip).
    #[arg(long, default_value_t = 5.0, requires = "shadow")]
    pub(crate) baseline_s: f64,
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
    if a.shadow {
        let [robot] = &robots[..] else {
            bail!("--shadow deploys to one robot at a time (its verdict is its own)");
        };
        return rt.block_on(shadow(a, &cfg, robot, &entry, &key));
    }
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
        false,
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

/// Pushes in shadow and waits for the verdict: promoted is success, rolled back or dropped an
/// error naming the rule's figures.
async fn shadow(
    a: &DeployArgs,
    cfg: &StationConfig,
    robot: &RobotId,
    entry: &agile_station::registry::Entry,
    key: &StationKey,
) -> Result<()> {
    let version = entry.manifest.version.clone();
    let session = zenoh::open(agile_station::serve::zenoh_config(&cfg.zenoh)?)
        .await
        .map_err(|e| anyhow::anyhow!("joining zenoh: {e}"))?;
    // Before the push: the verdict can come quickly.
    let watch = ShadowWatch::declare(&session, robot).await?;
    let before = if a.baseline_s > 0.0 && !a.no_wait {
        println!(
            "reading {robot}'s metrics for {:.0} s before the push …",
            a.baseline_s
        );
        Some(
            watch
                .load_over(Duration::from_secs_f64(a.baseline_s.min(600.0)))
                .await,
        )
    } else {
        None
    };
    println!("pushing {version} to {robot} in shadow …");
    let mut verdicts = deploy::deploy_on(
        &session,
        std::slice::from_ref(robot),
        entry,
        key,
        timeout(a.timeout_s),
        true,
    )
    .await?;
    let reply = match verdicts.pop().map(|v| v.result) {
        Some(Ok(r)) => r,
        Some(Err(e)) => bail!(
            "{robot}: no verdict: {}",
            agile_shared::error_chain::one_line(&e)
        ),
        None => bail!("{robot}: no verdict"),
    };
    if !reply.accepted {
        bail!(
            "{robot} refused {version}: {} check failed: {} ({} keeps running)",
            reply.failed_check.as_deref().unwrap_or("?"),
            reply.detail,
            reply.running_version
        );
    }
    if !reply.shadow {
        bail!(
            "{robot} took {version} live, not in shadow: is its edge older than shadow deployment?"
        );
    }
    println!("{robot}: accepted — {}", reply.detail);
    if a.no_wait {
        return Ok(());
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "shadow {msg} {bar:30} {pos}/{len} confident frames",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let verdict = watch
        .verdict(
            &version,
            Duration::from_secs_f64(a.verdict_timeout_s.clamp(1.0, 86_400.0)),
            |t| {
                bar.set_length(t.counted_needed);
                bar.set_position(t.counted);
                bar.set_message(format!(
                    "faces agree {:.0} %, anchors {}",
                    t.face_agreement * 100.0,
                    t.anchor_median_px
                        .map_or("—".into(), |m| format!("{m:.1} px"))
                ));
            },
        )
        .await;
    bar.finish_and_clear();
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    let v = verdict?;
    if let Some(before) = before {
        println!("{robot} without the shadow: {before}");
    }
    println!("{robot} with the shadow:    {}", v.during);
    match v.status {
        ShadowStatus::Promoted => {
            println!("{robot}: {version} promoted — {}", v.detail);
            Ok(())
        }
        s => bail!(
            "{robot}: {version} {} — {} ({} keeps running)",
            s.name().replace('_', " "),
            v.detail,
            reply.running_version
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
