//! The hardware seam: what the agent drives, as traits a backend implements and nothing more.
//!
//! A cell is a [`Rig`] of an [`Arm`], a [`Gripper`] and a [`Camera`], each with the same
//! [`Lifecycle`] (connect, start, stop). The agent, its real-time runner and the Zenoh link are
//! generic over the rig; none of them knows which backend is behind it. A cell that can set
//! itself up for a task (the simulator) also hands the link a [`CellOperator`].
//!
//! Backends: [`sim`] (feature `sim`) drives one simulated world; real-cell drivers (UR RTDE,
//! Robotiq, RealSense) implement the same traits.

mod arm;
mod camera;
mod error;
mod gripper;
mod operator;
pub mod real;
mod recovery;
pub mod robotiq;
#[cfg(feature = "sim")]
pub mod sim;
pub mod ur;
pub mod zenoh_camera;

pub use arm::{Arm, ArmState, ServoSettings};
pub use camera::{Camera, Capture};
pub use error::{Device, DriverError};
pub use gripper::{Gripper, GripperState};
pub use operator::{CellOperator, OperatorError};
pub use recovery::{CellRecovery, RecoveryError};

/// A device's session with its hardware.
///
/// `connect` opens the connection (socket, bus, device handle); `start` begins streaming (the
/// arm's control program, the camera's frames); `stop` ends streaming, leaves the device safe
/// (an arm at rest, a camera released) and closes the connection. The agent calls each once,
/// in that order: `connect` and `start` before its threads run, `stop` as each thread ends.
pub trait Lifecycle {
    /// Opens the connection.
    fn connect(&mut self) -> Result<(), DriverError>;
    /// Begins streaming.
    fn start(&mut self) -> Result<(), DriverError>;
    /// Ends streaming and releases the device.
    fn stop(&mut self) -> Result<(), DriverError>;
}

/// One cell's hardware.
pub struct Rig<A, G, C> {
    /// The arm.
    pub arm: A,
    /// The gripper.
    pub gripper: G,
    /// The camera.
    pub camera: C,
}

impl<A: Arm, G: Gripper, C: Camera> Rig<A, G, C> {
    /// Connects and starts the arm, the gripper and the camera, in that order. On a failure the
    /// devices already started are stopped again (their own stop errors are logged) and the
    /// first error is returned.
    pub fn bring_up(&mut self) -> Result<(), DriverError> {
        let mut started: Vec<&mut dyn Lifecycle> = Vec::with_capacity(3);
        let devices: [&mut dyn Lifecycle; 3] = [&mut self.arm, &mut self.gripper, &mut self.camera];
        for d in devices {
            let up = d.connect().map(|()| d.start());
            // A device that connected is stopped on a failure, started or not: its connection
            // has to be closed.
            if up.is_ok() {
                started.push(d);
            }
            if let Err(e) | Ok(Err(e)) = up {
                for s in started.iter_mut().rev() {
                    stop_logged(&mut **s);
                }
                return Err(e);
            }
        }
        Ok(())
    }
}

/// Stops `d` on the way out of a failed start, logging what its `stop` says.
pub(crate) fn stop_logged(d: &mut dyn Lifecycle) {
    if let Err(e) = d.stop() {
        tracing::error!("stopping after a failed start: {e}");
    }
}
