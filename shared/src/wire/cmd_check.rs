//! A `cmd` request as the edge accepts it: bounded in size, no field the protocol does not
//! have (as configs deny unknown keys), and every string and number a command carries within its
//! bounds — refused with the field named, before any of it is acted on or echoed back.

use super::codec::{decode, WireError};
use super::station_to_edge::{CmdRequest, Command};
use serde_json::Value;

/// A `cmd` request larger than this is refused unread (bytes): the largest valid one is a few
/// hundred bytes.
pub const MAX_CMD_BYTES: usize = 4096;
/// A part name longer than this is refused (bytes): catalog names are `did-NNN`, part files'
/// names a few words.
pub const MAX_PART_NAME_BYTES: usize = 64;
/// A goal yaw beyond ± this is refused (rad): two turns either way.
pub const MAX_GOAL_YAW_RAD: f64 = 4.0 * std::f64::consts::PI;

/// The fields of a request object besides its command.
const REQUEST_FIELDS: &[&str] = &["schema", "stamp_ns", "seq", "command"];
/// The fields of a `start_task` command besides its tag.
const START_TASK_FIELDS: &[&str] = &["part", "goal_xy_m", "goal_yaw_rad", "place_face"];
const RECOVER_FIELDS: &[&str] = &["action"];
const PLACE_PART_FIELDS: &[&str] = &["part", "face"];

/// Why a `cmd` request was refused.
#[derive(Debug, thiserror::Error)]
pub enum CmdError {
    /// Too large to be a command.
    #[error("the request is {bytes} bytes; a cmd request is at most {max}")]
    TooLarge {
        /// Its size.
        bytes: usize,
        /// The limit.
        max: usize,
    },
    /// A field the protocol does not have.
    #[error("unknown field `{0}`")]
    UnknownField(String),
    /// A field out of its bounds.
    #[error("`{field}` {message}")]
    Field {
        /// The field's path, e.g. `command.part`.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Not a `cmd` message (syntax, types, schema).
    #[error(transparent)]
    Wire(#[from] WireError),
}

/// Decodes a `cmd` request as the edge accepts it.
pub fn decode_cmd(bytes: &[u8]) -> Result<CmdRequest, CmdError> {
    if bytes.len() > MAX_CMD_BYTES {
        return Err(CmdError::TooLarge {
            bytes: bytes.len(),
            max: MAX_CMD_BYTES,
        });
    }
    // Types and schema first, so a malformed request gets the codec's own message.
    let req: CmdRequest = decode(bytes)?;
    // The codec parsed these bytes as an object already; unknown fields are all that is left.
    if let Ok(Value::Object(top)) = serde_json::from_slice::<Value>(bytes) {
        if let Some(k) = top.keys().find(|k| !REQUEST_FIELDS.contains(&k.as_str())) {
            return Err(CmdError::UnknownField(k.clone()));
        }
        if let Some(Value::Object(cmd)) = top.get("command") {
            let allowed: &[&str] = match req.command {
                Command::StartTask { .. } => START_TASK_FIELDS,
                Command::Recover { .. } => RECOVER_FIELDS,
                Command::PlacePart { .. } => PLACE_PART_FIELDS,
                _ => &[],
            };
            if let Some(k) = cmd
                .keys()
                .find(|k| k.as_str() != "cmd" && !allowed.contains(&k.as_str()))
            {
                return Err(CmdError::UnknownField(format!("command.{k}")));
            }
        }
    }
    check_bounds(&req.command)?;
    Ok(req)
}

fn check_bounds(c: &Command) -> Result<(), CmdError> {
    let field = |field, message: String| Err(CmdError::Field { field, message });
    let (part, goal_xy_m, goal_yaw_rad) = match c {
        Command::StartTask {
            part,
            goal_xy_m,
            goal_yaw_rad,
            ..
        } => (part, goal_xy_m, goal_yaw_rad),
        Command::PlacePart { part, .. } => return check_part_name(part),
        _ => return Ok(()),
    };
    check_part_name(part)?;
    if !goal_xy_m.iter().all(|v| v.is_finite()) {
        return field(
            "command.goal_xy_m",
            format!("must be finite (got {goal_xy_m:?})"),
        );
    }
    if !goal_yaw_rad.is_finite() || goal_yaw_rad.abs() > MAX_GOAL_YAW_RAD {
        return field(
            "command.goal_yaw_rad",
            format!("must be within ±{MAX_GOAL_YAW_RAD:.3} rad (got {goal_yaw_rad})"),
        );
    }
    Ok(())
}

/// A part name as a command may carry it: 1 to [`MAX_PART_NAME_BYTES`] bytes, no control
/// characters (it is echoed in replies and logs).
fn check_part_name(part: &str) -> Result<(), CmdError> {
    let field = |message: String| {
        Err(CmdError::Field {
            field: "command.part",
            message,
        })
    };
    if part.is_empty() || part.len() > MAX_PART_NAME_BYTES {
        return field(format!(
            "must be 1 to {MAX_PART_NAME_BYTES} bytes (got {})",
            part.len()
        ));
    }
    if part.chars().any(char::is_control) {
        return field("must not hold control characters".into());
    }
    Ok(())
}
