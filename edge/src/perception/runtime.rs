//! The process's one ONNX Runtime environment, loaded from a shared library found without any
//! download: `ORT_DYLIB_PATH` from the environment (a Jetson points it at JetPack's GPU build),
//! else the path cargo recorded at build time (`third_party/onnxruntime/`, put there by
//! `scripts/fetch-onnxruntime.sh`).

use std::path::PathBuf;
use std::sync::OnceLock;

/// Why ONNX Runtime could not be started.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RuntimeError {
    /// The library file does not exist.
    #[error(
        "ONNX Runtime library not found at {path} ({source_of_path}); run `scripts/fetch-onnxruntime.sh` \
         (it extracts onnxruntime/capi/libonnxruntime.so.1.31.1 from the PyPI wheel onnxruntime==1.31.1), \
         or set ORT_DYLIB_PATH to an ONNX Runtime 1.31 library"
    )]
    Missing {
        /// Path tried.
        path: String,
        /// Where the path came from.
        source_of_path: &'static str,
    },
    /// The library exists but could not be loaded or initialised.
    #[error("loading ONNX Runtime from {path}: {message}")]
    Load {
        /// Path.
        path: String,
        /// ort's message.
        message: String,
    },
}

/// The path to load and where it came from.
pub fn dylib_path() -> (PathBuf, &'static str) {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return (PathBuf::from(p), "ORT_DYLIB_PATH");
    }
    match option_env!("ORT_DYLIB_PATH") {
        Some(p) => (PathBuf::from(p), "the path recorded at build time"),
        None => (
            PathBuf::from("third_party/onnxruntime/libonnxruntime.so.1.31.1"),
            "the default relative path",
        ),
    }
}

static ENV: OnceLock<Result<ort::environment::Environment, RuntimeError>> = OnceLock::new();

/// The process-wide environment, created on first use; later calls return the same one (or the
/// same error).
pub fn environment() -> Result<&'static ort::environment::Environment, RuntimeError> {
    ENV.get_or_init(|| {
        let (path, source_of_path) = dylib_path();
        let shown = path.display().to_string();
        if !path.is_file() {
            return Err(RuntimeError::Missing {
                path: shown,
                source_of_path,
            });
        }
        let builder = ort::init_from(&path).map_err(|e| RuntimeError::Load {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        builder
            .with_name("agile-vla")
            .with_telemetry(false)
            .build()
            .map_err(|e| RuntimeError::Load {
                path: shown,
                message: e.to_string(),
            })
    })
    .as_ref()
    .map_err(Clone::clone)
}
