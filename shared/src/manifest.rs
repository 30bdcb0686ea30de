//! The model manifest: what a model file is, where it came from and how to feed it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Element type of a tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DType {
    /// 32-bit float.
    F32,
}

/// Name, shape and type of one model input or output (`-1` for a dynamic dimension).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TensorSpec {
    /// Tensor name in the graph.
    pub name: String,
    /// Shape; `-1` marks a dynamic dimension.
    pub shape: Vec<i64>,
    /// Element type.
    pub dtype: DType,
}

/// Per-channel input normalisation: `x' = (x / scale − mean) / std`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Channel order, e.g. `["r", "g", "b", "depth"]`.
    pub channels: Vec<String>,
    /// Divisor applied to the raw value first (255 for colour, metres per unit for depth).
    pub scale: Vec<f64>,
    /// Mean subtracted after scaling.
    pub mean: Vec<f64>,
    /// Standard deviation divided after the mean.
    pub std: Vec<f64>,
}

/// Everything the edge needs to trust and run a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelManifest {
    /// Version string, unique in the registry.
    pub version: String,
    /// Version this one was adapted from.
    pub parent_version: Option<String>,
    /// sha256 of the .onnx bytes, lowercase hex.
    pub sha256: String,
    /// Inputs.
    pub inputs: Vec<TensorSpec>,
    /// Outputs.
    pub outputs: Vec<TensorSpec>,
    /// How to normalise the input.
    pub normalization: Normalization,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix_s: u64,
    /// Seed of the training data.
    pub training_seed: Option<u64>,
    /// Measured metrics (name → value).
    pub metrics: BTreeMap<String, f64>,
}
