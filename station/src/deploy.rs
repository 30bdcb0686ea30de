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
    /// A shadow gave no verdict in time.
    #[error(
        "robot {robot} gave no verdict on {version}'s shadow within {timeout_s:.0} s (it goes on \
         judging it: `agile-station status`; does the part lie in the camera's view?)"
    )]
    NoVerdict {
        /// Robot.
        robot: String,
        /// The candidate.
        version: String,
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
    let mut verdicts =
        deploy_to(cfg, std::slice::from_ref(robot), entry, key, timeout, false).await?;
    match verdicts.pop() {
        Some(v) => v.result,
        // One robot asked, one verdict back (deploy_to keeps one per robot).
        None => Err(DeployError::NoReply {
            key: robot.key(Topic::Model),
            robot: robot.to_string(),
            timeout_s: timeout.as_secs_f64(),
        }),
    }
}

/// One cell's part of a deployment to several.
#[derive(Debug)]
pub struct CellVerdict {
    /// The cell.
    pub robot: RobotId,
    /// Its verdict, or why none came (a cell that is down, unreachable or slow).
    pub result: Result<ModelReply, DeployError>,
}

/// Pushes `entry` to every cell of `robots` at once over one session, each push with its own
/// grant (asking for a shadow deployment when `shadow`); one verdict per cell, in the order
/// given. A cell that does not answer within `timeout` is reported as such and holds up no
/// other.
pub async fn deploy_to(
    cfg: &ZenohConfig,
    robots: &[RobotId],
    entry: &Entry,
    key: &StationKey,
    timeout: Duration,
    shadow: bool,
) -> Result<Vec<CellVerdict>, DeployError> {
    let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
    let session = zenoh::open(zenoh_config(cfg)?).await.map_err(z)?;
    let out = deploy_on(&session, robots, entry, key, timeout, shadow).await;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    out
}

/// [`deploy_to`] on an open session.
pub async fn deploy_on(
    session: &zenoh::Session,
    robots: &[RobotId],
    entry: &Entry,
    key: &StationKey,
    timeout: Duration,
    shadow: bool,
) -> Result<Vec<CellVerdict>, DeployError> {
    let onnx = entry.read_model()?;
    let mut pushes = tokio::task::JoinSet::new();
    for (i, robot) in robots.iter().enumerate() {
        let attachment = entry
            .push_manifest_as(robot, key, now_ns(), shadow)
            .map_err(DeployError::from)
            .and_then(|push| {
                wire::encode(&push).map_err(|e| DeployError::BadReply {
                    key: robot.key(Topic::Model),
                    detail: format!("encoding the manifest: {e}"),
                })
            });
        let (session, robot, onnx) = (session.clone(), robot.clone(), onnx.clone());
        pushes.spawn(async move {
            let result = match attachment {
                Ok(a) => query_on(&session, &robot, Topic::Model, onnx, Some(a), timeout).await,
                Err(e) => Err(e),
            };
            (i, CellVerdict { robot, result })
        });
    }
    let mut verdicts = Vec::with_capacity(robots.len());
    while let Some(done) = pushes.join_next().await {
        match done {
            Ok(v) => verdicts.push(v),
            Err(e) => tracing::error!("a push task ended abnormally: {e}"),
        }
    }
    // Every cell gets a line, even one whose push task died.
    let mut out: Vec<Option<CellVerdict>> = robots.iter().map(|_| None).collect();
    for (i, v) in verdicts {
        // `i` indexes `robots`, which `out` mirrors.
        if let Some(slot) = out.get_mut(i) {
            *slot = Some(v);
        }
    }
    Ok(out
        .into_iter()
        .zip(robots)
        .map(|(v, robot)| {
            v.unwrap_or_else(|| CellVerdict {
                robot: robot.clone(),
                result: Err(DeployError::BadReply {
                    key: robot.key(Topic::Model),
                    detail: "the push task ended abnormally (see the log)".into(),
                }),
            })
        })
        .collect())
}

/// Asks `robot` to swap its previous model back in.
pub async fn rollback(
    cfg: &ZenohConfig,
    robot: &RobotId,
    timeout: Duration,
) -> Result<CmdReply, DeployError> {
    command(cfg, robot, Command::RollbackModel, timeout).await
}

/// Sends `command` to `robot`'s `cmd` queryable (an e-stop to its `estop`) and returns its answer (which may be a
/// refusal: `ok` false, the robot's reason in `detail`).
pub async fn command(
    cfg: &ZenohConfig,
    robot: &RobotId,
    command: Command,
    timeout: Duration,
) -> Result<CmdReply, DeployError> {
    // The e-stop has its own key, which operators may ask too (docs/securing-a-cell.md).
    let topic = command.topic();
    let payload = cmd_payload(robot, command)?;
    query(cfg, robot, topic, payload, None, timeout).await
}
