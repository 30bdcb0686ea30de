//! The real cell's rig, as `[backend]` describes it: the UR arm over RTDE, the Robotiq gripper
//! on the configured transport, and the camera.

use super::robotiq::{
    ModbusLink, ModbusTransport, Robotiq, RobotiqSettings, SocketTransport, Transport,
};
use super::ur::{UrArm, UrSettings};
use super::zenoh_camera::{ZenohCamera, ZenohCameraError};
use super::Rig;
use crate::net::session::{zenoh_config, NetError};
use agile_shared::config::{CameraKind, EdgeConfig, GripperTransport, Node};
use std::time::Duration;

/// The real cell's devices.
pub type RealRig = Rig<UrArm, Robotiq<Box<dyn Transport>>, ZenohCamera>;

/// Why the rig could not be assembled (before any device is touched).
#[derive(Debug, thiserror::Error)]
pub enum RealRigError {
    /// The camera's Zenoh settings were refused.
    #[error("backend.camera: {0}")]
    CameraZenoh(#[from] NetError),
    /// The camera could not be set up.
    #[error("backend.camera: {0}")]
    Camera(#[from] ZenohCameraError),
    /// A camera kind this build does not carry.
    #[error(
        "backend.camera.kind = \"realsense\" needs agile-edge built with the `realsense` \
             feature and librealsense2 (see docs/real-cell.md); use kind = \"zenoh\" with a \
             camera node"
    )]
    NoRealsense,
}

/// The UR driver's settings from `[backend.ur]` and the control rate.
pub fn ur_settings(cfg: &EdgeConfig) -> UrSettings {
    let u = &cfg.backend.ur;
    UrSettings {
        host: u.host.clone(),
        rtde_port: u.rtde_port,
        script_port: u.script_port,
        dashboard_port: u.dashboard_port,
        control_period_s: 1.0 / cfg.control.rate_hz,
        watchdog_periods: u.watchdog_periods,
        lost_after_periods: u.lost_after_periods,
        timeout_s: u.timeout_s,
        stop_deceleration_rad_s2: u.stop_deceleration_rad_s2,
    }
}

/// Assembles the rig; nothing is connected until bring-up.
pub fn rig(cfg: &EdgeConfig) -> Result<RealRig, RealRigError> {
    let b = &cfg.backend;
    let g = &b.gripper;
    let host = g.host.clone().unwrap_or_else(|| b.ur.host.clone());
    let timeout = Duration::from_secs_f64(b.ur.timeout_s.max(0.5));
    let transport: Box<dyn Transport> = match g.transport {
        GripperTransport::Socket => Box::new(SocketTransport::new(host, g.port(), timeout)),
        GripperTransport::ModbusTcp => Box::new(ModbusTransport::new(
            ModbusLink::Tcp {
                host,
                port: g.port(),
            },
            timeout,
        )),
        GripperTransport::ModbusSerial => Box::new(ModbusTransport::new(
            ModbusLink::Serial {
                path: g.device.clone(),
                baud: g.baud,
            },
            timeout,
        )),
    };
    let gripper = Robotiq::new(
        transport,
        RobotiqSettings {
            poll_period_s: g.poll_period_s,
            activation_timeout_s: g.activation_timeout_s,
            ..RobotiqSettings::default()
        },
    );
    let camera = match b.camera.kind {
        CameraKind::Zenoh => {
            let robot = cfg.robot().map_err(|e| NetError::Config {
                key: e.key.clone(),
                detail: e.message.clone(),
            })?;
            let mut z = cfg.zenoh.clone();
            // The camera's own session dials the camera node and listens on nothing, so it
            // never competes with the link's session for its endpoints.
            z.listen.clear();
            if !b.camera.connect.is_empty() {
                z.connect = b.camera.connect.clone();
            }
            ZenohCamera::new(
                zenoh_config(&z, Node::Robot(&robot))?,
                &b.camera.id,
                Duration::from_secs_f64(b.camera.first_frame_timeout_s),
            )?
        }
        CameraKind::Realsense => return Err(RealRigError::NoRealsense),
    };
    Ok(Rig {
        arm: UrArm::new(ur_settings(cfg)),
        gripper,
        camera,
    })
}
