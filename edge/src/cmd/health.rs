//! `agile-edge health`: whether this config's robot is alive on the network, asked the way a
//! station asks (its liveliness token), for container healthchecks and operators.

use agile_edge::net;
use agile_shared::config::{EdgeConfig, Override, ZenohConfig, ZenohMode};
use agile_shared::keyexpr::Topic;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `health`.
#[derive(clap::Args)]
pub struct Args {
    /// The edge TOML file the agent runs with.
    #[arg(long, default_value = "configs/edge.toml")]
    config: PathBuf,
    /// The same overrides the agent was started with (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// How long to wait for the token (s).
    #[arg(long, default_value_t = 3.0)]
    timeout_s: f64,
}

/// How the checker joins: as the agent does, but listening nowhere (the agent holds its
/// ports); a peer that only listens is reached on its own listen endpoints instead.
fn checker_zenoh(agent: &ZenohConfig) -> ZenohConfig {
    let mut z = agent.clone();
    if z.mode == ZenohMode::Peer && z.connect.is_empty() {
        z.connect = agent
            .listen
            .iter()
            .map(|ep| {
                ep.replace("/0.0.0.0:", "/127.0.0.1:")
                    .replace("/[::]:", "/127.0.0.1:")
            })
            .collect();
    }
    z.listen.clear();
    z
}

/// Runs `agile-edge health`: exit 0 when the robot's token answers within the timeout.
pub fn run(a: &Args) -> Result<()> {
    let cfg = EdgeConfig::load_with(&a.config, &a.overrides)?;
    let robot = cfg
        .robot()
        .map_err(|e| anyhow::anyhow!("{}: {}", e.key, e.message))?;
    let timeout = Duration::from_secs_f64(a.timeout_s.clamp(0.1, 60.0));
    // Zenoh's runtime refuses tokio's current-thread scheduler.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let alive = rt.block_on(async {
        let session = net::open(&checker_zenoh(&cfg.zenoh), &robot).await?;
        let key = robot.key(Topic::Alive);
        let replies = session
            .liveliness()
            .get(&key)
            .timeout(timeout)
            .await
            .map_err(|e| anyhow::anyhow!("asking for {key}: {e}"))?;
        let mut alive = false;
        while let Ok(reply) = replies.recv_async().await {
            alive |= reply.result().is_ok();
        }
        let _ = session.close().await;
        anyhow::Ok(alive)
    })?;
    if !alive {
        bail!(
            "robot {robot} is not alive: no liveliness token answered within {:.1} s",
            timeout.as_secs_f64()
        );
    }
    println!("robot {robot} is alive");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_listening_peer_is_checked_on_its_own_endpoints_and_the_checker_listens_nowhere() {
        let agent = ZenohConfig {
            listen: vec!["tcp/0.0.0.0:7450".into(), "tls/[::]:7451".into()],
            ..ZenohConfig::default()
        };
        let c = checker_zenoh(&agent);
        assert!(c.listen.is_empty());
        assert_eq!(c.connect, ["tcp/127.0.0.1:7450", "tls/127.0.0.1:7451"]);
    }

    #[test]
    fn a_client_checks_through_its_router() {
        let agent = ZenohConfig {
            mode: ZenohMode::Client,
            connect: vec!["tls/router:7447".into()],
            ..ZenohConfig::default()
        };
        let c = checker_zenoh(&agent);
        assert_eq!(c.connect, ["tls/router:7447"]);
        assert!(c.listen.is_empty());
    }
}
