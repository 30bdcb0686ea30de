//! Configuration of the edge agent and the station, loaded from TOML.
//!
//! Every section has defaults (`serde(default)`), unknown keys are errors (`deny_unknown_fields`),
//! and [`EdgeConfig::validate`] / [`StationConfig::validate`] name the full key path and the value
//! of anything out of range. Errors always name the file.

mod access;
mod backend;
mod edge;
mod overrides;
mod router;
mod shadow;
mod station;
mod task;
mod zenoh;

pub use access::{AccessConfig, Node, TlsConfig, TlsFileError};
pub use backend::{
    BackendConfig, BackendKind, CameraConfig, CameraKind, GripperConfig, GripperTransport, UrConfig,
};
pub use edge::{
    CellCameraConfig, ControlConfig, DeployConfig, EdgeConfig, ExecutionProvider, FrontAnchor,
    PerceptionConfig, PoseConfig, RimAnchor, SafetyConfig, TableConfig, TaskClock, TelemetryConfig,
    WatchdogConfig, DEFAULT_FACE_VIEWS, MAX_FACE_VIEWS,
};
pub use overrides::{apply as apply_overrides, Override, OverrideError};
pub use router::RouterSpec;
pub use shadow::ShadowConfig;
pub use station::{
    RecorderConfig, RegistryConfig, RerunConfig, RerunMode, SessionSplit, StationConfig,
};
pub use task::{FlipSupport, PrimitivesConfig, TaskConfig};
pub use zenoh::{ZenohConfig, ZenohMode};

use std::path::{Path, PathBuf};

/// Why a configuration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML for this config (syntax, unknown key, wrong type).
    #[error("config {file}: {source}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// toml's message, which names the key and line.
        #[source]
        source: toml::de::Error,
    },
    /// A `--set` override could not be applied.
    #[error("config {file}: --set {source}")]
    Override {
        /// The file.
        file: PathBuf,
        /// Why.
        #[source]
        source: OverrideError,
    },
    /// A value is out of range.
    #[error("config {file}: {key} {message}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Full key path, e.g. `control.rate_hz`.
        key: String,
        /// What is wrong, with the value given.
        message: String,
    },
}

/// A value-range problem found by `validate`, before the file name is attached.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    /// Full key path.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl Invalid {
    pub(crate) fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            key: key.to_owned(),
            message: message.into(),
        }
    }
}

/// Checks `lo <= v <= hi` (and finiteness).
pub(crate) fn in_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be in {lo}..={hi} (got {v})"),
        ))
    }
}

/// Reads, parses and validates a TOML config.
pub(crate) fn load_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    validate: impl FnOnce(&T) -> Result<(), Invalid>,
) -> Result<T, ConfigError> {
    load_toml_with(path, &[], validate)
}

/// Reads a TOML config, applies `overrides`, then parses and validates the result as one.
pub(crate) fn load_toml_with<T: serde::de::DeserializeOwned>(
    path: &Path,
    overrides: &[Override],
    validate: impl FnOnce(&T) -> Result<(), Invalid>,
) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        file: path.to_owned(),
        source,
    })?;
    parse_toml_with(&text, path, overrides, validate)
}

/// Parses TOML text, applies `overrides`, and validates the result; `path` names it in errors.
pub(crate) fn parse_toml_with<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
    overrides: &[Override],
    validate: impl FnOnce(&T) -> Result<(), Invalid>,
) -> Result<T, ConfigError> {
    let parse = |source| ConfigError::Parse {
        file: path.to_owned(),
        source,
    };
    // Without overrides, straight from the text: toml's errors then point at the file's line.
    let cfg: T = if overrides.is_empty() {
        toml::from_str(text).map_err(parse)?
    } else {
        let mut table: toml::Table = text.parse().map_err(parse)?;
        overrides::apply(&mut table, overrides).map_err(|source| ConfigError::Override {
            file: path.to_owned(),
            source,
        })?;
        toml::Value::Table(table).try_into().map_err(parse)?
    };
    validate(&cfg).map_err(|e| ConfigError::Invalid {
        file: path.to_owned(),
        key: e.key,
        message: e.message,
    })?;
    Ok(cfg)
}

/// Parses and validates TOML text; `path` only names the source in errors.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
    validate: impl FnOnce(&T) -> Result<(), Invalid>,
) -> Result<T, ConfigError> {
    parse_toml_with(text, path, &[], validate)
}
