//! Why a driver refused or failed, typed so the agent (and a person reading the event) can tell
//! a refused command from a lost connection from a device fault.

use std::error::Error;
use std::fmt;

/// Which device of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    /// The arm (its controller).
    Arm,
    /// The gripper.
    Gripper,
    /// The RGB-D camera.
    Camera,
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Device::Arm => "arm",
            Device::Gripper => "gripper",
            Device::Camera => "camera",
        })
    }
}

/// A driver's failure. Device-specific detail travels as the typed `source` (a simulator's
/// `ArmFault`, an RTDE protocol error), so callers can downcast it; nothing is flattened into a
/// string here.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// A command came before `connect` / `start`, or after `stop`.
    #[error("{device}: not started (connect and start it first)")]
    NotStarted {
        /// The device.
        device: Device,
    },
    /// The device could not be reached or the connection broke.
    #[error("{device}: connection to {endpoint}: {source}")]
    Io {
        /// The device.
        device: Device,
        /// What was being talked to (`host:port`, a serial port, a camera serial number).
        endpoint: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The device did not answer in time.
    #[error("{device}: no answer within {waited_ms} ms")]
    Timeout {
        /// The device.
        device: Device,
        /// How long the driver waited (ms).
        waited_ms: u64,
    },
    /// The device refused a command or is in a fault state (protective stop, out-of-range
    /// target, a gripper fault register).
    #[error("{device}: {source}")]
    Fault {
        /// The device.
        device: Device,
        /// The device's own error.
        #[source]
        source: Box<dyn Error + Send + Sync>,
    },
}

impl DriverError {
    /// The device the error is about.
    pub fn device(&self) -> Device {
        match self {
            DriverError::NotStarted { device }
            | DriverError::Io { device, .. }
            | DriverError::Timeout { device, .. }
            | DriverError::Fault { device, .. } => *device,
        }
    }

    /// A device fault with `source` as its cause.
    pub fn fault(device: Device, source: impl Error + Send + Sync + 'static) -> Self {
        DriverError::Fault {
            device,
            source: Box::new(source),
        }
    }
}
