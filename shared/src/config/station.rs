//! `configs/station.toml`: the workstation.

use super::{in_range, load_toml, parse_toml, ConfigError, Invalid, ZenohConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole station configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct StationConfig {
    /// `[zenoh]`.
    pub zenoh: ZenohConfig,
    /// `[recorder]`.
    pub recorder: RecorderConfig,
    /// `[rerun]`.
    pub rerun: RerunConfig,
    /// `[registry]`.
    pub registry: RegistryConfig,
}

/// `[recorder]`: MCAP session files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderConfig {
    /// Folder for session files.
    pub dir: PathBuf,
    /// Close a chunk after this many bytes.
    pub chunk_bytes: u64,
    /// Close a chunk at least this often, bounding what a crash loses (ms).
    pub flush_ms: u64,
    /// Start a new file past this size (MiB, 0 = never).
    pub rotate_mib: u64,
    /// Start a new file past this age (minutes, 0 = never).
    pub rotate_minutes: u64,
    /// What one file holds: a robot's whole presence, or one task each.
    pub split: SessionSplit,
}

/// Where one session file ends and the next begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SessionSplit {
    /// From the robot's liveliness token appearing to its going.
    #[default]
    Robot,
    /// From a task's start to its outcome, one file each; what comes between tasks goes to a
    /// file of its own, so nothing is dropped.
    Task,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("recordings"),
            chunk_bytes: 1 << 20,
            flush_ms: 1000,
            rotate_mib: 1024,
            rotate_minutes: 60,
            split: SessionSplit::Robot,
        }
    }
}

/// Where the Rerun view goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RerunMode {
    /// No visualisation.
    Off,
    /// Stream live to a viewer.
    Grpc,
    /// Save `.rrd` files.
    #[default]
    Save,
    /// Both.
    Both,
}

/// `[rerun]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RerunConfig {
    /// Mode.
    pub mode: RerunMode,
    /// Viewer address for `grpc`.
    pub grpc_url: String,
    /// Folder for `.rrd` files.
    pub rrd_dir: PathBuf,
    /// High-rate scalars are decimated to this rate for the viewer (Hz); never for MCAP.
    pub scalar_rate_hz: f64,
}

impl Default for RerunConfig {
    fn default() -> Self {
        Self {
            mode: RerunMode::Save,
            grpc_url: "rerun+http://127.0.0.1:9876/proxy".into(),
            rrd_dir: PathBuf::from("recordings"),
            scalar_rate_hz: 25.0,
        }
    }
}

/// `[registry]`: versioned, signed models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegistryConfig {
    /// Registry folder.
    pub dir: PathBuf,
    /// The station's ed25519 signing key (created 0600 on first use, outside the repo).
    pub key_path: PathBuf,
}

impl Default for RegistryConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("registry"),
            key_path: PathBuf::from("~/.config/agile-vla/station.ed25519"),
        }
    }
}

impl StationConfig {
    /// Loads and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        load_toml(path, Self::validate)
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        parse_toml(text, origin, Self::validate)
    }

    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), Invalid> {
        let r = &self.recorder;
        in_range("recorder.chunk_bytes", r.chunk_bytes as f64, 4096.0, 1e9)?;
        in_range("recorder.flush_ms", r.flush_ms as f64, 10.0, 60_000.0)?;
        if r.dir.as_os_str().is_empty() {
            return Err(Invalid::new("recorder.dir", "must not be empty"));
        }
        in_range(
            "rerun.scalar_rate_hz",
            self.rerun.scalar_rate_hz,
            0.1,
            1000.0,
        )?;
        if matches!(self.rerun.mode, RerunMode::Grpc | RerunMode::Both)
            && !self.rerun.grpc_url.starts_with("rerun+http")
        {
            return Err(Invalid::new(
                "rerun.grpc_url",
                format!(
                    "must look like rerun+http://127.0.0.1:9876/proxy (got {:?})",
                    self.rerun.grpc_url
                ),
            ));
        }
        if self.registry.dir.as_os_str().is_empty() {
            return Err(Invalid::new("registry.dir", "must not be empty"));
        }
        self.zenoh.validate("zenoh")
    }
}
