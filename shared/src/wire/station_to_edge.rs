//! Messages the station sends to a robot.

use super::codec::wire_message;
use super::common::{Face, Header};
use serde::{Deserialize, Serialize};

/// What the station asks a robot to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Command {
    /// Rectify the part on the table.
    StartTask {
        /// Part name (from the catalog or a user's part file).
        part: String,
        /// Goal position on the table `[x, y]` (m), base frame.
        goal_xy_m: [f64; 2],
        /// Goal yaw (rad).
        goal_yaw_rad: f64,
        /// Simulated cells only: put the part down with this face up (a real cell takes the
        /// part as it lies and ignores this).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        place_face: Option<Face>,
    },
    /// Simulated cells only: the cell's operator puts `part` down afresh at a new pose, with
    /// `face` up when given — what a person does between the frames `capture` takes of a new
    /// part. No task starts. A real cell refuses it (a person moves its parts); refused while a
    /// task runs or the e-stop holds.
    PlacePart {
        /// Part name (from the catalog or a user's part file).
        part: String,
        /// The face to put up (`None`: either, drawn by the cell).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        face: Option<Face>,
    },
    /// Finish the current motion segment and hold.
    Stop,
    /// Stop the servo within one control period.
    EStop,
    /// Clear a stop and return to idle.
    Reset,
    /// Open the gripper, letting go of what it holds (an operator freeing a part after a failed
    /// task). Refused while a task runs.
    OpenGripper,
    /// Move the arm home (straight up to the home height, then in joint space), as an operator
    /// does between tasks. Refused while a task runs or the e-stop holds.
    Home,
    /// Swap the model the last deployment replaced back in (the running one is kept in turn).
    RollbackModel,
    /// An operator's recovery step on the arm's controller (its dashboard server), after they
    /// have inspected the cell. Never sent by the edge itself. Refused while a task runs.
    Recover {
        /// Which step.
        action: RecoverAction,
    },
}

impl Command {
    /// Its name on the wire (the `cmd` tag).
    pub fn name(&self) -> &'static str {
        match self {
            Command::StartTask { .. } => "start_task",
            Command::PlacePart { .. } => "place_part",
            Command::Stop => "stop",
            Command::EStop => "e_stop",
            Command::Reset => "reset",
            Command::OpenGripper => "open_gripper",
            Command::Home => "home",
            Command::RollbackModel => "rollback_model",
            Command::Recover { .. } => "recover",
        }
    }

    /// The robot's queryable this command is asked on: the e-stop on its own `estop` key (which
    /// an access list can open to operators), everything else on `cmd`.
    pub fn topic(&self) -> crate::keyexpr::Topic {
        match self {
            Command::EStop => crate::keyexpr::Topic::EStop,
            _ => crate::keyexpr::Topic::Cmd,
        }
    }
}

/// A recovery step on a UR controller's dashboard server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecoverAction {
    /// `unlock protective stop` (UR allows it 5 s after the stop).
    UnlockProtectiveStop,
    /// `close safety popup`.
    CloseSafetyPopup,
    /// `power on`.
    PowerOn,
    /// `brake release`.
    BrakeRelease,
    /// `play` (the loaded program).
    Play,
}

impl RecoverAction {
    /// The dashboard command.
    pub fn dashboard_command(self) -> &'static str {
        match self {
            RecoverAction::UnlockProtectiveStop => "unlock protective stop",
            RecoverAction::CloseSafetyPopup => "close safety popup",
            RecoverAction::PowerOn => "power on",
            RecoverAction::BrakeRelease => "brake release",
            RecoverAction::Play => "play",
        }
    }

    /// How the dashboard's answer begins when the step was accepted.
    pub fn accepted_answer(self) -> &'static str {
        match self {
            RecoverAction::UnlockProtectiveStop => "Protective stop releasing",
            RecoverAction::CloseSafetyPopup => "closing safety popup",
            RecoverAction::PowerOn => "Powering on",
            RecoverAction::BrakeRelease => "Brake releasing",
            RecoverAction::Play => "Starting program",
        }
    }
}

/// Request of the `cmd` queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmdRequest {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// The command.
    pub command: Command,
}
wire_message!(CmdRequest, "cmd", 1);

/// Attachment of a `model` query; the payload is the ONNX file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelPushManifest {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// The model's manifest as JSON, exactly the bytes the station signed
    /// ([`crate::signing::verify_manifest`] checks them before parsing).
    pub manifest_json: String,
    /// ed25519 signature over `manifest_json`, hex.
    pub signature_hex: String,
    /// Station public key, hex, so the edge can say which key it did not trust; it signs the
    /// grant too.
    pub public_key_hex: String,
    /// This push's [`crate::signing::PushGrant`] as JSON, exactly the bytes signed: the robot,
    /// the model, an expiry and a nonce, so a captured push cannot be replayed.
    pub grant_json: String,
    /// ed25519 signature over `grant_json`, hex.
    pub grant_signature_hex: String,
}
wire_message!(ModelPushManifest, "model", 2);
