//! `[backend]`: which cell the agent drives, and for a real one how each device is reached.
//!
//! ```toml
//! [backend]
//! kind = "real"
//! [backend.ur]
//! host = "192.168.1.10"          # the controller; RTDE 30004, script 30002, dashboard 29999
//! [backend.gripper]
//! transport = "socket"           # the URCap's socket (63352) | "modbus_tcp" | "modbus_serial"
//! [backend.camera]
//! kind = "zenoh"                 # frames on agile/camera/<id>/rgbd | "realsense" (feature)
//! id = "cell-camera"
//! ```

use super::{in_range, Invalid};
use crate::keyexpr::RobotId;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Which hardware the agent drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The agile-sim world, in process.
    #[default]
    Sim,
    /// A UR arm over RTDE, a Robotiq gripper, an RGB-D camera (or the simulated cell served
    /// on those protocols).
    Real,
}

/// `[backend]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackendConfig {
    /// Sim or real.
    pub kind: BackendKind,
    /// Seed of the simulated world (kind = "sim").
    pub sim_seed: u64,
    /// How far the simulated camera's clock runs ahead of the agent's (ms; negative: behind).
    /// A networked camera's clock is its own; soft sync rejects frames whose stamp pairs with
    /// no state within `perception.sync_eps_ms` (kind = "sim").
    pub sim_camera_clock_offset_ms: f64,
    /// The user's part files the simulated cell can put down beside DID-127-sim (kind = "sim"):
    /// paths or globs (`configs/parts/*.toml`), relative to the working directory as the model's
    /// path is. A pattern matching nothing is warned about; a file that does not load, or whose
    /// part's name is taken, stops the cell from starting.
    pub parts: Vec<String>,
    /// The UR controller (kind = "real").
    pub ur: UrConfig,
    /// The gripper (kind = "real").
    pub gripper: GripperConfig,
    /// The camera (kind = "real").
    pub camera: CameraConfig,
}

impl Default for BackendConfig {
    fn default() -> Self {
        Self {
            kind: BackendKind::Sim,
            sim_seed: 1,
            sim_camera_clock_offset_ms: 0.0,
            parts: Vec::new(),
            ur: UrConfig::default(),
            gripper: GripperConfig::default(),
            camera: CameraConfig::default(),
        }
    }
}

/// `[backend.ur]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UrConfig {
    /// The controller's address.
    pub host: String,
    /// RTDE port.
    pub rtde_port: u16,
    /// Script port the control program goes to (30002 secondary, 30003 real-time).
    pub script_port: u16,
    /// Dashboard server port.
    pub dashboard_port: u16,
    /// Control periods without a command before the controller stops the arm (1..=10).
    pub watchdog_periods: f64,
    /// Control periods without a state before the link counts as lost (1..=10).
    pub lost_after_periods: f64,
    /// Time allowed to connect and for each handshake answer (s).
    pub timeout_s: f64,
    /// stopJ's deceleration (rad/s²).
    pub stop_deceleration_rad_s2: f64,
}

impl Default for UrConfig {
    fn default() -> Self {
        Self {
            host: "192.168.1.10".into(),
            rtde_port: 30004,
            script_port: 30002,
            dashboard_port: 29999,
            watchdog_periods: 3.0,
            lost_after_periods: 2.0,
            timeout_s: 2.0,
            stop_deceleration_rad_s2: 4.0,
        }
    }
}

/// How the gripper's registers are reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GripperTransport {
    /// The Robotiq URCap's socket on the controller.
    #[default]
    Socket,
    /// Modbus RTU over TCP (the controller's tool-communication bridge).
    ModbusTcp,
    /// Modbus RTU on a serial device (an RS-485 adapter).
    ModbusSerial,
}

/// `[backend.gripper]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GripperConfig {
    /// Transport.
    pub transport: GripperTransport,
    /// Host for the socket and Modbus TCP (default: the UR controller's).
    pub host: Option<String>,
    /// Port (default: 63352 for the socket, 54321 for Modbus TCP).
    pub port: Option<u16>,
    /// Serial device (modbus_serial).
    pub device: PathBuf,
    /// Baud rate (modbus_serial).
    pub baud: u32,
    /// Status polling period (s).
    pub poll_period_s: f64,
    /// Time allowed for activation (s).
    pub activation_timeout_s: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            transport: GripperTransport::Socket,
            host: None,
            port: None,
            device: PathBuf::from("/dev/ttyUSB0"),
            baud: 115_200,
            poll_period_s: 0.02,
            activation_timeout_s: 5.0,
        }
    }
}

impl GripperConfig {
    /// The port, defaulted by transport.
    pub fn port(&self) -> u16 {
        self.port.unwrap_or(match self.transport {
            GripperTransport::ModbusTcp => 54321,
            _ => crate::robotiq::SOCKET_PORT,
        })
    }
}

/// Which camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CameraKind {
    /// RGB-D frames on `agile/camera/<id>/rgbd` (the simulated cell, a camera node).
    #[default]
    Zenoh,
    /// An Intel RealSense on this host (cargo feature `realsense`).
    Realsense,
}

/// `[backend.camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Kind.
    pub kind: CameraKind,
    /// Camera id (zenoh): the key is `agile/camera/<id>/rgbd`.
    pub id: String,
    /// Zenoh endpoints of the camera node (zenoh), e.g. `tcp/192.168.1.20:7450`; empty: the
    /// `[zenoh]` section's `connect`. The camera's session listens on nothing.
    pub connect: Vec<String>,
    /// Time allowed for the first frame at start (s).
    pub first_frame_timeout_s: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            kind: CameraKind::Zenoh,
            id: "cell-camera".into(),
            connect: Vec::new(),
            first_frame_timeout_s: 10.0,
        }
    }
}

impl BackendConfig {
    /// Checks the settings of the backend `kind` names.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.kind != BackendKind::Real {
            in_range(
                "backend.sim_camera_clock_offset_ms",
                self.sim_camera_clock_offset_ms,
                -1000.0,
                1000.0,
            )?;
            if let Some(i) = self.parts.iter().position(|p| p.trim().is_empty()) {
                return Err(Invalid::new(
                    "backend.parts",
                    format!("entry {i} is empty; give a part file's path or a glob"),
                ));
            }
            return Ok(());
        }
        if !self.parts.is_empty() {
            return Err(Invalid::new(
                "backend.parts",
                "part files are put down by the simulated cell's operator; a real cell \
                 (kind = \"real\") works on the part that lies on its table",
            ));
        }
        if self.ur.host.trim().is_empty() {
            return Err(Invalid::new(
                "backend.ur.host",
                "must be set for kind = \"real\"",
            ));
        }
        in_range(
            "backend.ur.watchdog_periods",
            self.ur.watchdog_periods,
            1.0,
            10.0,
        )?;
        in_range(
            "backend.ur.lost_after_periods",
            self.ur.lost_after_periods,
            1.0,
            10.0,
        )?;
        in_range("backend.ur.timeout_s", self.ur.timeout_s, 0.05, 60.0)?;
        in_range(
            "backend.ur.stop_deceleration_rad_s2",
            self.ur.stop_deceleration_rad_s2,
            0.5,
            40.0,
        )?;
        in_range(
            "backend.gripper.poll_period_s",
            self.gripper.poll_period_s,
            0.002,
            1.0,
        )?;
        in_range(
            "backend.gripper.activation_timeout_s",
            self.gripper.activation_timeout_s,
            0.1,
            60.0,
        )?;
        if self.gripper.transport == GripperTransport::ModbusSerial
            && ![9600, 19200, 38400, 57600, 115_200].contains(&self.gripper.baud)
        {
            return Err(Invalid::new(
                "backend.gripper.baud",
                format!(
                    "{} is not one of 9600, 19200, 38400, 57600, 115200",
                    self.gripper.baud
                ),
            ));
        }
        if let Err(e) = RobotId::new(self.camera.id.clone()) {
            return Err(Invalid::new("backend.camera.id", e.to_string()));
        }
        in_range(
            "backend.camera.first_frame_timeout_s",
            self.camera.first_frame_timeout_s,
            0.1,
            120.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{BackendKind, CameraKind, ConfigError, EdgeConfig, GripperTransport};
    use std::path::Path;

    fn parse(text: &str) -> Result<EdgeConfig, ConfigError> {
        EdgeConfig::parse(text, Path::new("test.toml"))
    }

    #[test]
    fn the_shipped_real_cell_example_parses_with_its_defaults() {
        let text = include_str!("../../../configs/edge-sim-serve.toml");
        let c = parse(text).unwrap();
        assert_eq!(c.backend.kind, BackendKind::Real);
        assert_eq!(c.backend.ur.host, "127.0.0.1");
        assert_eq!(c.backend.ur.rtde_port, 30004);
        assert_eq!(c.backend.gripper.transport, GripperTransport::Socket);
        assert_eq!(c.backend.gripper.port(), 63352);
        assert_eq!(c.backend.camera.kind, CameraKind::Zenoh);
        assert_eq!(
            c.backend.camera.connect,
            vec!["tcp/127.0.0.1:7460".to_string()]
        );
    }

    #[test]
    fn a_real_backend_is_validated_key_by_key() {
        let bad = |body: &str| {
            parse(&format!("[backend]\nkind = \"real\"\n{body}"))
                .unwrap_err()
                .to_string()
        };
        assert!(bad("[backend.ur]\nhost = \" \"").contains("backend.ur.host"));
        assert!(bad("[backend.ur]\nwatchdog_periods = 0.5").contains("backend.ur.watchdog_periods"));
        assert!(bad("[backend.camera]\nid = \"a/b\"").contains("backend.camera.id"));
        assert!(bad("[backend.gripper]\ntransport = \"usb\"").contains("transport"));
        let e = bad("[backend.gripper]\ntransport = \"modbus_serial\"\nbaud = 1234");
        assert!(
            e.contains("backend.gripper.baud") && e.contains("1234"),
            "{e}"
        );
        // Modbus over TCP defaults to the tool bridge's port.
        let c = parse("[backend]\nkind = \"real\"\n[backend.gripper]\ntransport = \"modbus_tcp\"")
            .unwrap();
        assert_eq!(c.backend.gripper.port(), 54321);
        // A sim backend's real-cell sections are not checked.
        assert!(parse("[backend.ur]\nhost = \"\"").is_ok());
    }
}
