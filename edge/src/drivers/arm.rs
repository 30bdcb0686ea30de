//! The arm: servoJ targets in, joint state and wrist wrench out — the interface of a UR
//! controller streamed over RTDE, and of the simulated one.

use super::{DriverError, Lifecycle};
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

/// The arm. Called from the control thread once per cycle: `read` and `servo_j` must return
/// within a small part of the control period and must not allocate in steady state.
pub trait Arm: Lifecycle {
    /// The latest state.
    fn read(&mut self) -> Result<ArmState, DriverError>;
    /// Streams one joint target.
    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), DriverError>;
    /// Decelerates to rest and holds (UR's `stopj`): the e-stop path, so it cannot fail.
    fn stop_j(&mut self);
    /// After an operator's reset: make the arm commandable again where the controller needs
    /// it (a UR's control program restarted after a stop). Safety stops themselves are cleared
    /// by a person, never here. Default: nothing to do.
    fn rearm(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
}
