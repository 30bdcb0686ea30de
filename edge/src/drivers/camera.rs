//! The fixed RGB-D camera: registered colour + depth frames, and the calibration that says where
//! its pixels are in the arm's base frame.

use super::{DriverError, Lifecycle};
use agile_vision::camera::MountedCamera;

/// One RGB-D frame, depth registered to colour.
#[derive(Debug, Clone)]
pub struct Capture {
    /// Exposure time on the agent's clock (ns).
    pub stamp_ns: u64,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Depth in camera units ([`agile_vision::PinholeCamera::depth_unit_m`]), row-major.
    pub depth: Vec<u16>,
}

/// The camera.
pub trait Camera: Lifecycle {
    /// The calibration the frames are taken with: intrinsics and the camera's pose in the arm's
    /// base frame. Perception deprojects anchors with it; the frames' size is its size.
    fn calibration(&self) -> MountedCamera;
    /// Grabs a frame stamped `now_ns`; `Ok(None)` when the camera has nothing to deliver.
    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, DriverError>;
}
