//! The Universal Robots driver: an RTDE v2 client streaming servoJ through a control program on
//! the controller, with the controller's safety state read every cycle.
//!
//! - [`rtde_client`]: the protocol (handshake, recipes, stream) on one TCP connection.
//! - [`program`]: the URScript command loop sent to the script port, with its watchdog.
//! - `session`: one RTDE connection with the driver's recipes, the program upload, the end.
//! - [`UrArm`]: the [`Arm`](super::Arm) the agent drives. Sockets are served by its own I/O
//!   thread; the control thread only exchanges fixed-size samples and commands with it
//!   through lock-free queues.
//! - [`dashboard`]: the dashboard server client for an operator's recovery commands.

mod arm;
pub mod dashboard;
mod error;
pub mod program;
pub mod rtde_client;
mod session;

pub use arm::{Sample, UrArm};
pub use error::UrError;

use serde::Deserialize;

/// How to reach and drive a UR controller.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UrSettings {
    /// The controller's address.
    pub host: String,
    /// RTDE port (30004).
    #[serde(default = "default_rtde_port")]
    pub rtde_port: u16,
    /// Script port the control program is sent to (30002 secondary, 30003 real-time).
    #[serde(default = "default_script_port")]
    pub script_port: u16,
    /// Dashboard server port (29999).
    #[serde(default = "default_dashboard_port")]
    pub dashboard_port: u16,
    /// The agent's control period (s): servoJ's `t`, and the watchdog's unit.
    pub control_period_s: f64,
    /// Control periods without a command after which the controller stops the arm.
    #[serde(default = "default_watchdog_periods")]
    pub watchdog_periods: f64,
    /// Control periods without a state after which the link counts as lost.
    #[serde(default = "default_lost_periods")]
    pub lost_after_periods: f64,
    /// Time allowed for connecting and for each handshake answer (s).
    #[serde(default = "default_timeout_s")]
    pub timeout_s: f64,
    /// stopJ's deceleration (rad/s²).
    #[serde(default = "default_stop_decel")]
    pub stop_deceleration_rad_s2: f64,
}

fn default_rtde_port() -> u16 {
    agile_shared::rtde::PORT
}
fn default_script_port() -> u16 {
    30002
}
fn default_dashboard_port() -> u16 {
    29999
}
fn default_watchdog_periods() -> f64 {
    3.0
}
fn default_lost_periods() -> f64 {
    2.0
}
fn default_timeout_s() -> f64 {
    2.0
}
fn default_stop_decel() -> f64 {
    4.0
}

impl UrSettings {
    /// UR's ports on `host`, for a control loop of `control_period_s`.
    pub fn new(host: impl Into<String>, control_period_s: f64) -> Self {
        Self {
            host: host.into(),
            rtde_port: default_rtde_port(),
            script_port: default_script_port(),
            dashboard_port: default_dashboard_port(),
            control_period_s,
            watchdog_periods: default_watchdog_periods(),
            lost_after_periods: default_lost_periods(),
            timeout_s: default_timeout_s(),
            stop_deceleration_rad_s2: default_stop_decel(),
        }
    }
}
