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
    /// Which parts the base training frames were drawn from, where that is more or less than
    /// DID-127-sim's training split (absent: exactly that split). An adapted model keeps its
    /// base's, so that rehearsal frames come from what the base saw and nothing else.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training_parts: Option<TrainingParts>,
    /// Measured metrics (name → value). One that is not a number (a median over no correct
    /// prediction) is left out when written: JSON has no NaN, and a manifest must parse again.
    #[serde(serialize_with = "finite_metrics")]
    pub metrics: BTreeMap<String, f64>,
    /// Where an adapted model came from (absent for base models).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lineage: Option<Lineage>,
}

/// The parts a base model was trained on, as `train-base` chose them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingParts {
    /// Families left out of training entirely (names as part files spell them, `ring`):
    /// every part of them, in every catalog, is unseen by the model.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub excluded_families: Vec<String>,
    /// How many extra procedurally generated catalogs (seeds 128, 129, ...) this training run
    /// drew from (a model continued from another also learnt what its parent's manifest says).
    #[serde(default)]
    pub extra_catalogs: u64,
}

/// One labeled image a model was adapted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShotRecord {
    /// Colour image file name, as in the labels.
    pub file: String,
    /// sha256 of the colour file, lowercase hex.
    pub sha256: String,
    /// sha256 of the depth file, lowercase hex.
    pub depth_sha256: String,
    /// Labeled face.
    pub class: crate::Face,
    /// Labeled anchor (px).
    pub anchor_px: [f64; 2],
}

/// The provenance of an adapted model, signed with the rest of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lineage {
    /// The labeled shots.
    pub shots: Vec<ShotRecord>,
    /// The adaptation settings, as the station wrote them.
    pub settings: serde_json::Value,
}

fn finite_metrics<S: serde::Serializer>(
    m: &BTreeMap<String, f64>,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_map(m.iter().filter(|(_, v)| v.is_finite()))
}
