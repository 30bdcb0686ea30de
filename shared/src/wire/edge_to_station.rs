//! Messages the edge publishes or replies with.

use super::codec::wire_message;
use super::common::{Face, Header, Pose, Wrench};
use serde::{Deserialize, Serialize};

/// What the arm controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotMode {
    /// Idle, holding position.
    Idle,
    /// Executing a task.
    Running,
    /// Stopped by a protective stop or a fault.
    ProtectiveStop,
    /// Emergency stop engaged.
    EmergencyStop,
}

/// Gripper state as the Robotiq reports it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GripperState {
    /// Finger opening (mm, 0 = closed).
    pub width_mm: f64,
    /// Commanded grip force (N).
    pub force_n: f64,
    /// The fingers stopped on an object.
    pub object_detected: bool,
}

/// `agile/robot/<id>/state`, 50 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Measured joint positions (rad).
    pub q_rad: [f64; 6],
    /// Measured joint velocities (rad/s).
    pub qd_rad_s: [f64; 6],
    /// Commanded joint positions sent this cycle (rad).
    pub q_cmd_rad: [f64; 6],
    /// TCP pose in the base frame.
    pub tcp: Pose,
    /// Wrist wrench.
    pub wrench: Wrench,
    /// Gripper.
    pub gripper: GripperState,
    /// Controller mode.
    pub mode: RobotMode,
}
wire_message!(StateMsg, "state", 1);

/// One decoded anchor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnchorDetection {
    /// Which face is up.
    pub class: Face,
    /// Anchor pixel `[u, v]` at camera resolution.
    pub anchor_px: [f64; 2],
    /// Model confidence in 0..=1.
    pub confidence: f64,
    /// The anchor deprojected to the world (m), when depth was valid there.
    pub world_point_m: Option<[f64; 3]>,
    /// Unit edge tangent at the anchor in the world (for rim anchors).
    pub tangent: Option<[f64; 3]>,
    /// Part yaw from the mask's principal axis (rad).
    pub yaw_rad: Option<f64>,
}

/// `agile/robot/<id>/anchor`, 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnchorMsg {
    /// Header (`stamp_ns` is the image's capture time).
    #[serde(flatten)]
    pub header: Header,
    /// The detection, or `None` when no part was seen with enough confidence.
    pub detection: Option<AnchorDetection>,
    /// Inference latency (µs).
    pub t_inf_us: u64,
    /// Version of the model that produced it.
    pub model_version: String,
}
wire_message!(AnchorMsg, "anchor", 1);

/// Attachment of `agile/robot/<id>/camera/color`; the payload is the JPEG.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrameMeta {
    /// Header (`stamp_ns` is the capture time).
    #[serde(flatten)]
    pub header: Header,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Payload encoding, e.g. `jpeg`.
    pub encoding: String,
    /// Intrinsics `[fx, fy, cx, cy]`.
    pub intrinsics: [f64; 4],
    /// The camera's pose in the arm's base frame (its extrinsics), where the edge knows it;
    /// absent from older edges.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_from_camera: Option<Pose>,
    /// Metres per depth unit of a `mono16le` payload; absent from older edges (1 mm, the
    /// D435's default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_unit_m: Option<f64>,
    /// The table's top in the base frame, `[z0_m, dz_dx, dz_dy]` (`z = dz_dx·x + dz_dy·y +
    /// z0_m`), where the cell has one calibrated (`[camera] table`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<[f64; 3]>,
}
wire_message!(CameraFrameMeta, "camera/color", 1);

/// Severity of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    /// Normal progress.
    Info,
    /// Degraded but running.
    Warn,
    /// A fault: the task stopped.
    Error,
}

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// A task started.
    TaskStarted {
        /// Task id.
        task_id: u64,
        /// Part name.
        part: String,
    },
    /// A primitive entered a phase.
    Phase {
        /// Task id.
        task_id: u64,
        /// Primitive name.
        primitive: String,
        /// Phase name.
        phase: String,
    },
    /// A task ended.
    Outcome {
        /// Task id.
        task_id: u64,
        /// Outcome name (`success`, `slip`, ...).
        outcome: String,
        /// Task duration (s).
        duration_s: f64,
    },
    /// A fault.
    Fault {
        /// Fault code (`ik_failure`, `watchdog`, ...).
        code: String,
        /// Human-readable detail.
        detail: String,
    },
    /// A model was swapped in.
    ModelSwapped {
        /// New version.
        version: String,
        /// Previous version.
        previous: String,
    },
    /// A model pushed in shadow began running beside the live one, or its shadow ended.
    Shadow {
        /// The candidate's version.
        version: String,
        /// The live model's version it is compared with.
        live_version: String,
        /// Began, promoted, rolled back, dropped.
        status: super::shadow::ShadowStatus,
        /// Why, with the tally, for a person.
        detail: String,
    },
    /// A command the robot accepted (and so carries out), with the key it was asked on: `cmd`
    /// is the stations' alone, `estop` also operators' (Zenoh does not tell the robot which
    /// identity asked; the access list decides who may ask where).
    Command {
        /// The command's wire name (`start_task`, `e_stop`, …).
        command: String,
        /// The key expression it was asked on.
        via: String,
        /// The robot's answer.
        detail: String,
    },
    /// The edge is going offline on purpose (SIGTERM, Ctrl-C, the end of a timed run): its
    /// last event, so a recorder tells an edge that stopped from one that died.
    Shutdown {
        /// Why (`stopped`, ...).
        reason: String,
    },
}

impl std::fmt::Display for EventKind {
    /// One line a person reads in a log view.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventKind::TaskStarted { task_id, part } => {
                write!(f, "task {task_id} started on {part}")
            }
            EventKind::Phase {
                task_id,
                primitive,
                phase,
            } => write!(f, "task {task_id}: {primitive} {phase}"),
            EventKind::Outcome {
                task_id,
                outcome,
                duration_s,
            } => write!(f, "task {task_id}: {outcome} after {duration_s:.1} s"),
            EventKind::Fault { code, detail } => write!(f, "fault {code}: {detail}"),
            EventKind::ModelSwapped { version, previous } => {
                write!(f, "model {version} swapped in (was {previous})")
            }
            EventKind::Shadow {
                version,
                live_version,
                status,
                detail,
            } => write!(
                f,
                "shadow of {version} beside {live_version} {}: {detail}",
                status.name()
            ),
            EventKind::Command {
                command,
                via,
                detail,
            } => write!(f, "{command} accepted on {via}: {detail}"),
            EventKind::Shutdown { reason } => write!(f, "edge going offline: {reason}"),
        }
    }
}

/// `agile/robot/<id>/event`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventMsg {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Severity.
    pub level: Level,
    /// What happened.
    pub event: EventKind,
}
wire_message!(EventMsg, "event", 1);

/// Control loop statistics over one metrics window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlStats {
    /// Configured loop rate (Hz).
    pub rate_hz: f64,
    /// Median |actual − ideal wake-up| (µs).
    pub period_error_p50_us: f64,
    /// 99th percentile of the period error (µs).
    pub period_error_p99_us: f64,
    /// Largest period error (µs).
    pub period_error_max_us: f64,
    /// Cycles that started after their deadline, since start.
    pub deadline_misses: u64,
    /// Cycles run, since start.
    pub cycles: u64,
}

/// Perception statistics over one metrics window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PerceptionStats {
    /// Median inference latency (ms).
    pub t_inf_p50_ms: f64,
    /// 99th percentile inference latency (ms).
    pub t_inf_p99_ms: f64,
    /// Frames processed, since start.
    pub frames: u64,
    /// Image/state pairs rejected by soft sync, since start.
    pub sync_rejections: u64,
    /// The ONNX Runtime execution provider inference runs on (`cpu`, `cuda`, `tensorrt`),
    /// after any fallback; absent from robots that predate it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub execution_provider: Option<crate::config::ExecutionProvider>,
}

/// `agile/robot/<id>/metrics`, 1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsMsg {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Control loop.
    pub control: ControlStats,
    /// Perception stream.
    pub perception: PerceptionStats,
    /// Deployed model version.
    pub model_version: String,
    /// Seconds since the agent started.
    pub uptime_s: f64,
    /// The model in shadow and its tally, while one runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shadow: Option<super::shadow::ShadowProgress>,
}
wire_message!(MetricsMsg, "metrics", 1);

/// Reply of the `model` queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelReply {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Whether the model was taken: it now runs, or (`shadow`) runs in shadow.
    pub accepted: bool,
    /// The model was taken in shadow: it runs beside the live one without acting until the
    /// robot's rule promotes or rolls it back (an `event` of kind `shadow` tells which).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shadow: bool,
    /// Version now running (the new one if accepted, else the old one).
    pub running_version: String,
    /// The check that failed (`signature`, `sha256`, `shape`, `self_test`, ...), if any.
    pub failed_check: Option<String>,
    /// Detail for a person.
    pub detail: String,
}
wire_message!(ModelReply, "model_reply", 1);

/// Reply of the `cmd` queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmdReply {
    /// Header.
    #[serde(flatten)]
    pub header: Header,
    /// Whether the command was accepted.
    pub ok: bool,
    /// Detail (task id, or why it was refused).
    pub detail: String,
}
wire_message!(CmdReply, "cmd_reply", 1);
