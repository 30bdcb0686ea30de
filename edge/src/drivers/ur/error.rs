//! Why the UR driver failed, in terms a person at the cell can act on.

use agile_shared::rtde::RtdeError;

/// A UR driver failure.
#[derive(Debug, thiserror::Error)]
pub enum UrError {
    /// The controller could not be reached.
    #[error(
        "connecting to {endpoint}: {source} (is the controller on, the IP right, and \
             the port open on its network settings?)"
    )]
    Connect {
        /// `host:port`.
        endpoint: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The connection broke.
    #[error("{endpoint}: {source}")]
    Io {
        /// `host:port`.
        endpoint: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The controller closed the connection (mid-package when `partial` bytes were waiting).
    #[error("{endpoint}: the controller closed the connection{}", if *.partial > 0 { format!(" mid-package ({} bytes of it received)", .partial) } else { String::new() })]
    Closed {
        /// `host:port`.
        endpoint: String,
        /// Bytes of an unfinished package.
        partial: usize,
    },
    /// The controller sent bytes that are not RTDE.
    #[error("{endpoint}: {source}")]
    Protocol {
        /// `host:port`.
        endpoint: String,
        /// What was wrong.
        #[source]
        source: RtdeError,
    },
    /// The controller does not speak RTDE v2.
    #[error(
        "{endpoint}: the controller refused RTDE protocol version {version} (PolyScope \
             3.2 / 5.0 or newer speak it)"
    )]
    VersionRefused {
        /// `host:port`.
        endpoint: String,
        /// The version asked for.
        version: u16,
    },
    /// A reply of another type than the request's.
    #[error("{endpoint}: expected a {expected} reply, got package type {got:?}")]
    Unexpected {
        /// `host:port`.
        endpoint: String,
        /// What was awaited.
        expected: &'static str,
        /// The type that came.
        got: char,
    },
    /// A controller generation this driver does not know the rate of.
    #[error(
        "controller software {major}.{minor} is neither a CB3 (3.x, 125 Hz) nor an \
             e-Series (5.x, 500 Hz)"
    )]
    UnknownController {
        /// Major version.
        major: u32,
        /// Minor version.
        minor: u32,
    },
    /// No answer in time.
    #[error("{endpoint}: no {what} within {waited_ms} ms")]
    Timeout {
        /// `host:port`.
        endpoint: String,
        /// What was awaited.
        what: &'static str,
        /// How long (ms).
        waited_ms: u64,
    },
    /// The controller refused to start (or pause) the stream.
    #[error("{endpoint}: the controller refused to {what} the RTDE stream")]
    Refused {
        /// `host:port`.
        endpoint: String,
        /// `start` or `pause`.
        what: &'static str,
    },
    /// The arm is not powered with its brakes released.
    #[error(
        "robot mode is {mode}, not RUNNING: power on and release the brakes (dashboard \
             `power on`, `brake release`)"
    )]
    NotRunning {
        /// The mode's UR name.
        mode: &'static str,
    },
    /// A safety stop: protective stop, safeguard stop, emergency stop, violation, fault.
    #[error(
        "safety mode {mode}: the arm stopped; inspect the cell, then clear it (dashboard \
             `unlock protective stop` / release the e-stop) and reset"
    )]
    Safety {
        /// The mode's UR name.
        mode: &'static str,
    },
    /// The control program is not running (stopped by the watchdog, the pendant, an
    /// exception, or never started).
    #[error("the control program is {state}{}", .last_message.as_ref().map(|m| format!(": the controller said \"{m}\"")).unwrap_or_default())]
    ProgramStopped {
        /// `runtime_state`'s UR name.
        state: &'static str,
        /// The controller's last text message.
        last_message: Option<String>,
    },
    /// The state stream went quiet.
    #[error(
        "no RTDE state for {waited_ms} ms (link lost; the controller's watchdog stops \
             the arm); reconnecting"
    )]
    LinkLost {
        /// How long since the last state (ms).
        waited_ms: u64,
    },
}
