//! The asking side of a robot's `cmd` queryable, for operators holding a session: the
//! simulated operator of `agile-edge run --auto-task` and the demo's.

use agile_shared::keyexpr::RobotId;
use agile_shared::wire::{self, CmdReply, CmdRequest, Command, Header, WireError, WireMessage};
use std::time::Duration;

/// Why a command got no usable reply.
#[derive(Debug, thiserror::Error)]
pub enum CmdError {
    /// The request could not be encoded.
    #[error(transparent)]
    Encode(#[from] WireError),
    /// Zenoh refused the query.
    #[error("querying {key}: {detail}")]
    Query {
        /// The key.
        key: String,
        /// Zenoh's reason.
        detail: String,
    },
    /// Nobody answered in time.
    #[error("no reply from {key} within {timeout_s} s")]
    NoReply {
        /// The key.
        key: String,
        /// How long we waited.
        timeout_s: f64,
    },
    /// The queryable answered with an error, or with something that is not a reply.
    #[error("the reply from {key} is not usable: {detail}")]
    BadReply {
        /// The key.
        key: String,
        /// Why.
        detail: String,
    },
}

/// Sends `command` to `robot` and returns its reply.
pub async fn command(
    session: &zenoh::Session,
    robot: &RobotId,
    command: Command,
    timeout: Duration,
) -> Result<CmdReply, CmdError> {
    let key = robot.key(command.topic());
    let req = CmdRequest {
        header: Header {
            schema: CmdRequest::SCHEMA,
            stamp_ns: 0,
            seq: 0,
        },
        command,
    };
    let replies = session
        .get(&key)
        .payload(wire::encode(&req)?)
        .timeout(timeout)
        .await
        .map_err(|e| CmdError::Query {
            key: key.clone(),
            detail: e.to_string(),
        })?;
    let reply = replies.recv_async().await.map_err(|_| CmdError::NoReply {
        key: key.clone(),
        timeout_s: timeout.as_secs_f64(),
    })?;
    let sample = reply.into_result().map_err(|e| CmdError::BadReply {
        key: key.clone(),
        detail: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
    })?;
    wire::decode::<CmdReply>(&sample.payload().to_bytes()).map_err(|e| CmdError::BadReply {
        key,
        detail: e.to_string(),
    })
}
