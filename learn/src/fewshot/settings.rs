//! How few-shot adaptation is asked for ([`AdaptSettings`], written into an adapted model's
//! lineage) and why it fails ([`AdaptError`]): what the adaptation's parts share, so none of them
//! reaches back into `adapt` for it.

use super::augment::Augment;
use crate::model::import::ImportError;
use crate::model::train::TrainError;
use serde::{Deserialize, Serialize};

/// How to adapt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptSettings {
    /// Layers that learn (a suffix of the network; the rest is frozen).
    pub trainable: Vec<String>,
    /// Most passes over the training samples.
    pub epochs: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// Batch size.
    pub batch: usize,
    /// Augmented variants per training shot (plus the shot itself).
    pub variants: usize,
    /// Share of the shots held back for validation (with three shots or more).
    pub val_share: f64,
    /// Stop after this many epochs without a lower validation loss.
    pub patience: usize,
    /// Augmentation ranges.
    pub augment: Augment,
    /// Frames of the base training distribution mixed into training (see [`rehearsal_set`]);
    /// recorded here so the lineage says how many were used.
    pub rehearsal: usize,
    /// Seed of the split, the augmentation and the shuffling.
    pub seed: u64,
    /// Full-batch steps refitting the face head's dense layer to the shots' Front/Back labels
    /// (0: the face head is left as it is; models without one ignore it).
    #[serde(default = "default_face_steps")]
    pub face_steps: usize,
    /// Learning rate of those steps.
    #[serde(default = "default_face_lr")]
    pub face_lr: f64,
    /// Epochs training the whole face head (its convolutions too) on samples from the shots
    /// and rehearsal frames, mirrored at random, instead of refitting its dense layer alone (0:
    /// the refit); undone, as the refit is, when the validation shots get worse. Slower (20–35
    /// ms per sample and epoch here, beside the heatmap head's training); for parts whose faces
    /// the base's features do not tell apart (docs/fewshot.md).
    #[serde(default)]
    pub face_train_epochs: usize,
    /// Learning rate of that training.
    #[serde(default = "default_face_train_lr")]
    pub face_train_lr: f64,
    /// Augmented variants per training shot that whole-face-head training sees (the first of
    /// the `variants` the heatmap head trains on; random mirroring shows each in four
    /// arrangements), with as many rehearsal frames as samples from the shots. Its time grows
    /// with the samples it sees (docs/fewshot.md).
    #[serde(default = "default_face_train_variants")]
    pub face_train_variants: usize,
    /// Build the shots' face memory and write it into the adapted model when, on the shots,
    /// it reads the faces better than the base model (`super::face_memory`).
    #[serde(default = "default_face_memory")]
    pub face_memory: bool,
}

fn default_face_memory() -> bool {
    true
}

fn default_face_train_variants() -> usize {
    8
}

fn default_face_train_lr() -> f64 {
    1e-3
}

fn default_face_steps() -> usize {
    150
}

fn default_face_lr() -> f64 {
    1e-2
}

impl Default for AdaptSettings {
    fn default() -> Self {
        Self {
            trainable: vec!["h1".into(), "out".into()],
            epochs: 25,
            lr: 3e-3,
            batch: 32,
            variants: 24,
            val_share: 0.2,
            patience: 5,
            augment: Augment::default(),
            rehearsal: 96,
            seed: 1,
            face_steps: default_face_steps(),
            face_lr: default_face_lr(),
            face_train_epochs: 0,
            face_train_lr: default_face_train_lr(),
            face_train_variants: default_face_train_variants(),
            face_memory: default_face_memory(),
        }
    }
}

/// Why adaptation failed.
#[derive(Debug, thiserror::Error)]
pub enum AdaptError {
    /// No shots.
    #[error("no shots to adapt on")]
    NoShots,
    /// The base model could not be read back.
    #[error("the base model: {0}")]
    Import(#[from] ImportError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// candle failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A trainable layer is not in the network.
    #[error("layer `{0}` is not in the network (its convolutions: e1..e7, d1, d2, h1, out)")]
    UnknownLayer(String),
    /// Every shot's label is off the model's grid.
    #[error("no shot gives a usable sample (labels off the model's grid?)")]
    NoSamples,
    /// Export failed.
    #[error("exporting: {0}")]
    Export(String),
    /// The rehearsal frames could not be rendered.
    #[error("rendering rehearsal frames: {0}")]
    Rehearsal(String),
    /// The thread adapting the face head did not finish.
    #[error("adapting the face head: {0}")]
    FaceThread(String),
}
