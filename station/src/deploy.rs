//! Remote deployment, the station's side: push a registry entry over a robot's `model`
//! queryable and wait for its verdict; ask a robot to roll back over its `cmd` queryable.

use crate::registry::key::StationKey;
use crate::registry::{Entry, RegistryError};
use crate::serve::{zenoh_config, ServeError};
use agile_shared::config::ZenohConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, CmdReply, CmdRequest, Command, Header, ModelReply, WireMessage};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Why a deployment got no verdict (a refusal is a verdict: [`ModelReply::accepted`] false).
#[derive(Debug, thiserror::Error)]
pub enum DeployError {
    /// Joining Zenoh failed.
    #[error(transparent)]
    Zenoh(#[from] ServeError),
    /// The entry could not be read.
    #[error(transparent)]
    Registry(#[from] RegistryError),
    /// Nobody answered.
    #[error(
        "no reply on {key} within {timeout_s:.0} s: is robot {robot} running and reachable? \
         (`agile-station status` lists the robots alive)"
    )]
    NoReply {
        /// The queried key.
        key: String,
        /// Robot.
        robot: String,
        /// How long we waited.
        timeout_s: f64,
    },
    /// The robot answered with an error or something unreadable.
    #[error("the reply on {key} is not usable: {detail}")]
    BadReply {
        /// The queried key.
        key: String,
        /// Why.
        detail: String,
    },
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

async fn query<T: WireMessage>(
    cfg: &ZenohConfig,
    robot: &RobotId,
    topic: Topic,
    payload: Vec<u8>,
    attachment: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<T, DeployError> {
    let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
    let session = zenoh::open(zenoh_config(cfg)?).await.map_err(z)?;
    let out = query_on(&session, robot, topic, payload, attachment, timeout).await;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    out
}

/// One query of `robot`'s `topic` on an open session, its first reply decoded as `T`.
pub(crate) async fn query_on<T: WireMessage>(
    session: &zenoh::Session,
    robot: &RobotId,
    topic: Topic,
    payload: Vec<u8>,
    attachment: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<T, DeployError> {
    let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
    let key = robot.key(topic);
    let mut get = session.get(&key).payload(payload).timeout(timeout);
    if let Some(a) = attachment {
        get = get.attachment(a);
    }
    let replies = get.await.map_err(z)?;
    let first = replies.recv_async().await;
    match first {
        Err(_) => Err(DeployError::NoReply {
            key: key.clone(),
            robot: robot.to_string(),
            timeout_s: timeout.as_secs_f64(),
        }),
        Ok(r) => match r.result() {
            Ok(s) => {
                wire::decode::<T>(&s.payload().to_bytes()).map_err(|e| DeployError::BadReply {
                    key: key.clone(),
                    detail: e.to_string(),
                })
            }
            Err(e) => Err(DeployError::BadReply {
                key: key.clone(),
                detail: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            }),
        },
    }
}

/// `command` as a `cmd` request's payload.
pub(crate) fn cmd_payload(robot: &RobotId, command: Command) -> Result<Vec<u8>, DeployError> {
    let req = CmdRequest {
        header: Header {
            schema: CmdRequest::SCHEMA,
            stamp_ns: now_ns(),
            seq: 0,
        },
        command,
    };
    wire::encode(&req).map_err(|e| DeployError::BadReply {
        key: robot.key(Topic::Cmd),
        detail: format!("encoding the request: {e}"),
    })
}

/// Pushes `entry` to `robot`, granted by `key` for this push alone, and returns its verdict.
pub async fn deploy(
    cfg: &ZenohConfig,
    robot: &RobotId,
    entry: &Entry,
    key: &StationKey,
    timeout: Duration,
) -> Result<ModelReply, DeployError> {
    let onnx = entry.read_model()?;
    let push = entry.push_manifest(robot, key, now_ns())?;
    let attachment = wire::encode(&push).map_err(|e| DeployError::BadReply {
        key: robot.key(Topic::Model),
        detail: format!("encoding the manifest: {e}"),
    })?;
    query(cfg, robot, Topic::Model, onnx, Some(attachment), timeout).await
}

/// Asks `robot` to swap its previous model back in.
pub async fn rollback(
    cfg: &ZenohConfig,
    robot: &RobotId,
    timeout: Duration,
) -> Result<CmdReply, DeployError> {
    let payload = cmd_payload(robot, Command::RollbackModel)?;
    query(cfg, robot, Topic::Cmd, payload, None, timeout).await
}
