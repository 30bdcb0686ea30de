//! The hardware the agent drives, as traits: the arm (servoJ in, joint state out), the gripper,
//! and the camera. The simulator implements them in [`super::sim`]; real drivers implement the
//! same traits.

use agile_shared::kinematics::Joints;

/// One reading of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Joint positions (rad).
    pub q: Joints,
    /// Joint velocities (rad/s).
    pub qd: Joints,
    /// Wrist force/torque `[fx, fy, fz, tx, ty, tz]` (N, N·m), base frame.
    pub wrench: [f64; 6],
}

/// servoJ timing, as on a UR controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSettings {
    /// Time the command is valid for (s): the control period.
    pub t_s: f64,
    /// Lookahead (s), 0.03..=0.2.
    pub lookahead_s: f64,
    /// Gain, 100..=2000.
    pub gain: f64,
}

/// Why the hardware refused or failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The arm refused or stopped.
    #[error("arm: {0}")]
    Arm(String),
    /// The gripper refused.
    #[error("gripper: {0}")]
    Gripper(String),
    /// The camera failed.
    #[error("camera: {0}")]
    Camera(String),
}

/// The arm.
pub trait Arm {
    /// The latest state.
    fn read(&mut self) -> Result<ArmState, BackendError>;
    /// Streams one joint target.
    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), BackendError>;
    /// Decelerates to rest and holds.
    fn stop(&mut self);
}

/// The gripper's read-back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperState {
    /// Opening (mm).
    pub width_mm: f64,
    /// Stopped on an object.
    pub object: bool,
}

/// The gripper.
pub trait Gripper {
    /// Moves the fingers to `width_mm` at `speed_mm_s`, stopping at `force_n` on an object.
    fn command(&mut self, width_mm: f64, speed_mm_s: f64, force_n: f64)
        -> Result<(), BackendError>;
    /// The latest state.
    fn read(&mut self) -> Result<GripperState, BackendError>;
}

/// One RGB-D frame.
#[derive(Debug, Clone)]
pub struct Capture {
    /// Exposure time on the agent's clock (ns).
    pub stamp_ns: u64,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Depth in camera units, row-major.
    pub depth: Vec<u16>,
}

/// The camera.
pub trait Camera {
    /// Grabs a frame stamped `now_ns`; `Ok(None)` when the camera has nothing to deliver.
    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, BackendError>;
}
