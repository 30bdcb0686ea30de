//! The base model the benchmark examples adapt or measure, shared by them.

use std::path::{Path, PathBuf};

/// The base model: `$BASE`, or the shipped `models/anchor-base.onnx` (its manifest `<stem>.json`
/// beside it).
pub fn base_path() -> PathBuf {
    std::env::var_os("BASE").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx"),
        PathBuf::from,
    )
}
