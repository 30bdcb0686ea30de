//! The parallel gripper (a Robotiq 2F-85 or the simulated one): position, speed and force in,
//! opening and object detection out.

use super::{DriverError, Lifecycle};

/// The gripper's read-back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperState {
    /// Opening (mm).
    pub width_mm: f64,
    /// Stopped on an object.
    pub object: bool,
}

/// The gripper.
pub trait Gripper: Lifecycle {
    /// Moves the fingers to `width_mm` at `speed_mm_s`, stopping at `force_n` on an object.
    fn command(&mut self, width_mm: f64, speed_mm_s: f64, force_n: f64) -> Result<(), DriverError>;
    /// The latest state.
    fn read(&mut self) -> Result<GripperState, DriverError>;
}
