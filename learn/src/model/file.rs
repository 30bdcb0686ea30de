//! A model file with its manifest beside it (`X.onnx` → `X.json`), read together and checked to
//! belong together, as every command that starts from a base model on disk needs it.

use agile_shared::manifest::ModelManifest;
use agile_shared::signing::sha256_hex;
use std::path::{Path, PathBuf};

/// Why a model and its manifest could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// A file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The manifest is not a manifest.
    #[error("parsing the manifest {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// The manifest describes another file.
    #[error("{model} has sha256 {actual} but {manifest} says {declared}: the model and its manifest do not belong together")]
    Mismatch {
        /// The model file.
        model: PathBuf,
        /// Its manifest.
        manifest: PathBuf,
        /// sha256 of the model bytes.
        actual: String,
        /// sha256 the manifest declares.
        declared: String,
    },
}

/// Reads the model `onnx` and its manifest `<stem>.json`; refuses a pair whose sha256 differs.
pub fn read_model_with_manifest(onnx: &Path) -> Result<(Vec<u8>, ModelManifest), ModelFileError> {
    let read = |path: &Path| {
        std::fs::read(path).map_err(|source| ModelFileError::Read {
            path: path.to_owned(),
            source,
        })
    };
    let bytes = read(onnx)?;
    let man_path = onnx.with_extension("json");
    let manifest: ModelManifest =
        serde_json::from_slice(&read(&man_path)?).map_err(|source| ModelFileError::Parse {
            path: man_path.clone(),
            source,
        })?;
    let actual = sha256_hex(&bytes);
    if actual != manifest.sha256 {
        return Err(ModelFileError::Mismatch {
            model: onnx.to_owned(),
            manifest: man_path,
            actual,
            declared: manifest.sha256,
        });
    }
    Ok((bytes, manifest))
}
