//! Wire messages of the edge–station protocol, split by direction, and their one JSON codec.
//!
//! Every message carries a [`Header`] (`schema`, `stamp_ns`, `seq`) flattened into its JSON object,
//! so a receiver can tell loss (a `seq` gap) from silence and refuse a schema it does not speak.
//! Images and models travel as raw bytes; their JSON metadata ([`CameraFrameMeta`],
//! [`ModelPushManifest`]) goes in the Zenoh attachment.

pub mod camera;
mod cmd_check;
mod codec;
mod common;
mod edge_to_station;
mod shadow;
mod station_to_edge;

pub use cmd_check::{decode_cmd, CmdError, MAX_CMD_BYTES, MAX_GOAL_YAW_RAD, MAX_PART_NAME_BYTES};
pub use codec::{decode, encode, WireError, WireMessage};
pub use common::{Face, Header, Pose, PoseProblem, Wrench};
pub use edge_to_station::{
    AnchorDetection, AnchorMsg, CameraFrameMeta, CmdReply, ControlStats, EventKind, EventMsg,
    GripperState, Level, MetricsMsg, ModelReply, PerceptionStats, RobotMode, StateMsg,
};
pub use shadow::{ShadowMsg, ShadowProgress, ShadowStatus, ShadowTally};
pub use station_to_edge::{CmdRequest, Command, ModelPushManifest, RecoverAction};
