//! What the `adapt` commands of the station and the edge share: the tuning flags and an
//! adaptation run with a progress bar (feature `cli`).

use super::adapt::{adapt, rehearsal_set, AdaptError, AdaptSettings, Adapted};
use super::evaluate::{evaluate_shots, record_held_out};
use super::shots::{self, Shot, ShotsError};
use agile_shared::manifest::ModelManifest;
use agile_vision::camera::MountedCamera;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Why an `adapt` command's run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The held-out set could not be read.
    #[error("the held-out set: {0}")]
    HeldOut(#[from] ShotsError),
    /// Adaptation or evaluation failed.
    #[error(transparent)]
    Adapt(#[from] AdaptError),
}

/// The tuning flags of an `adapt` command (the rest of [`AdaptSettings`] keeps its defaults).
#[derive(clap::Args, Debug, Clone)]
pub struct TuneArgs {
    /// Most epochs.
    #[arg(long, default_value_t = AdaptSettings::default().epochs)]
    pub epochs: usize,
    /// Seed of the split, augmentation and shuffling.
    #[arg(long, default_value_t = AdaptSettings::default().seed)]
    pub seed: u64,
    /// Layers that learn, a suffix of the network (`d2,h1,out` learns more from the shots of a
    /// hard part but takes about twice as long; docs/fewshot.md).
    #[arg(long, value_delimiter = ',', default_values_t = AdaptSettings::default().trainable)]
    pub train_layers: Vec<String>,
    /// Frames of the base training distribution mixed in (0: none).
    #[arg(long, default_value_t = AdaptSettings::default().rehearsal)]
    pub rehearsal: usize,
    /// Steps refitting the face head's dense layer to the shots' Front/Back labels (0: leave
    /// the base model's face head as it is).
    #[arg(long, default_value_t = AdaptSettings::default().face_steps)]
    pub face_steps: usize,
    /// Epochs training the whole face head (convolutions too) on the shots instead of that
    /// refit: slower, for a part whose faces the base cannot tell apart (docs/fewshot.md).
    #[arg(long, default_value_t = AdaptSettings::default().face_train_epochs)]
    pub face_train_epochs: usize,
    /// Augmented variants per shot that whole-face-head training sees (with as many rehearsal
    /// frames as samples from the shots).
    #[arg(long, default_value_t = AdaptSettings::default().face_train_variants)]
    pub face_train_variants: usize,
    /// Do not build the shots' face memory (by default it goes into the adapted model when,
    /// on the shots, it reads their faces better than the base model; docs/fewshot.md).
    #[arg(long)]
    pub no_face_memory: bool,
    /// Labeled frames of the part never tuned on (COCO, as `--shots`): the base and the adapted
    /// model are measured on them and the numbers go into the new manifest's metrics.
    #[arg(long)]
    pub held_out: Option<PathBuf>,
}

impl TuneArgs {
    /// The settings these flags give.
    pub fn settings(&self) -> AdaptSettings {
        AdaptSettings {
            epochs: self.epochs,
            seed: self.seed,
            rehearsal: self.rehearsal,
            trainable: self.train_layers.clone(),
            face_steps: self.face_steps,
            face_train_epochs: self.face_train_epochs,
            face_train_variants: self.face_train_variants,
            face_memory: !self.no_face_memory,
            ..AdaptSettings::default()
        }
    }
}

/// Reads the held-out set (before any training, so a bad file fails fast), renders the
/// rehearsal frames, adapts `base` on `shots` into `version` drawing an epoch progress bar on
/// stderr, and measures base and adapted model on the held-out set into the manifest.
pub fn adapt_with_progress(
    base_onnx: &[u8],
    base: &ModelManifest,
    shots: &[Shot],
    version: &str,
    camera: &MountedCamera,
    tune: &TuneArgs,
) -> Result<Adapted, RunError> {
    let settings = &tune.settings();
    let held_out = match &tune.held_out {
        Some(p) => Some(shots::import(p, camera)?),
        None => None,
    };
    eprintln!(
        "rendering {} rehearsal frames of the base training distribution …",
        settings.rehearsal
    );
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, base)?;
    let pb = ProgressBar::new(settings.epochs as u64);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} epoch {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let adapted = adapt(
        base_onnx,
        base,
        shots,
        &rehearsal,
        version,
        camera,
        settings,
        &mut |epoch, _, loss| {
            pb.set_position(epoch as u64);
            pb.set_message(format!("loss {loss:.3}"));
        },
    );
    pb.finish_and_clear();
    let mut adapted = adapted?;
    if let Some(h) = &held_out {
        eprintln!(
            "measuring base and adapted model on {} held-out frames …",
            h.len()
        );
        let before = evaluate_shots(base_onnx, h, camera)?;
        let after = evaluate_shots(&adapted.onnx, h, camera)?;
        record_held_out(&mut adapted.manifest, &before, &after);
        adapted.report.held_out = Some((before, after));
    }
    Ok(adapted)
}
