//! Joining Zenoh from the `[zenoh]` section: mode, endpoints, multicast scouting, mutual TLS
//! and this robot's access control, over an optional json5 file applied first so the section's
//! fields win.

use agile_shared::config::{Node, ZenohConfig};
use agile_shared::keyexpr::RobotId;

/// Why Zenoh could not be joined or used.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The Zenoh configuration was refused.
    #[error("zenoh config `{key}`: {detail}")]
    Config {
        /// The key that was refused.
        key: String,
        /// Zenoh's reason.
        detail: String,
    },
    /// A `[zenoh.tls]` file is missing or unreadable.
    #[error(transparent)]
    TlsFile(#[from] agile_shared::config::TlsFileError),
    /// The session could not be opened (an endpoint in use, a router unreachable, ...).
    #[error("opening the zenoh session: {0}")]
    Open(String),
    /// Another process already serves this robot id on the network.
    #[error(
        "robot {robot} is already alive on the network (its liveliness token answered from \
         another process): two edges must not share a robot_id; stop the other one or give \
         this one its own id"
    )]
    Duplicate {
        /// The robot id claimed twice.
        robot: String,
    },
    /// A publisher, queryable or token could not be declared.
    #[error("declaring the {what} on `{key}`: {detail}")]
    Declare {
        /// Publisher, queryable, liveliness token.
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's reason.
        detail: String,
    },
}

/// The Zenoh configuration `cfg` describes for `node` (its access control is the node's).
pub fn zenoh_config(cfg: &ZenohConfig, node: Node<'_>) -> Result<zenoh::Config, NetError> {
    let mut z = match &cfg.config_file {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| NetError::Config {
            key: path.display().to_string(),
            detail: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    for (key, value) in cfg.json5_entries(node) {
        z.insert_json5(key, &value).map_err(|e| NetError::Config {
            key: key.to_string(),
            detail: e.to_string(),
        })?;
    }
    Ok(z)
}

/// Opens the session of robot `robot` as `cfg` says, first logging what is unsafe about it.
pub async fn open(cfg: &ZenohConfig, robot: &RobotId) -> Result<zenoh::Session, NetError> {
    for w in cfg.warnings() {
        tracing::warn!("{w}");
    }
    if let Some(tls) = &cfg.tls {
        tls.check_files()?;
    }
    let z = zenoh_config(cfg, Node::Robot(robot))?;
    zenoh::open(z)
        .await
        .map_err(|e| NetError::Open(e.to_string()))
}

/// Refuses `robot` when another process on the network already holds its liveliness token:
/// asks for the token for `wait` before this process declares its own. A process that joins
/// later than `wait` after the other, or across a partition, is not seen.
pub async fn claim(
    session: &zenoh::Session,
    robot: &RobotId,
    wait: std::time::Duration,
) -> Result<(), NetError> {
    let key = robot.key(agile_shared::keyexpr::Topic::Alive);
    let replies = session
        .liveliness()
        .get(&key)
        .timeout(wait)
        .await
        .map_err(|e| NetError::Declare {
            what: "liveliness query",
            key: key.clone(),
            detail: e.to_string(),
        })?;
    while let Ok(reply) = replies.recv_async().await {
        if reply.result().is_ok() {
            return Err(NetError::Duplicate {
                robot: robot.to_string(),
            });
        }
    }
    Ok(())
}
