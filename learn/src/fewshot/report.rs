//! What one adaptation did and where its time went, and the lines an operator reads of it.

use super::face_adapt::FaceAdaptReport;
use super::face_memory::MemoryReport;
use crate::model::train::Metrics;
use serde::Serialize;

/// What adaptation did.
#[derive(Debug, Clone, Serialize)]
pub struct AdaptReport {
    /// Shots trained on.
    pub train_shots: usize,
    /// Shots held back for validation.
    pub val_shots: usize,
    /// Training samples from the shots (shots and their variants).
    pub samples: usize,
    /// Rehearsal samples mixed in.
    pub rehearsal: usize,
    /// Epochs run.
    pub epochs_run: usize,
    /// The epoch kept (best validation loss, or the last).
    pub best_epoch: usize,
    /// Validation metrics of the base model and of the adapted one, when there is a split.
    pub val_before: Option<Metrics>,
    /// See `val_before`.
    pub val_after: Option<Metrics>,
    /// Wall time of the whole adaptation (s).
    pub seconds: f64,
    /// Metrics of the base model and of the adapted one on a held-out set, when one was given
    /// (see [`super::evaluate`]).
    pub held_out: Option<(Metrics, Metrics)>,
    /// What refitting the face head did, for a model with one.
    pub face: Option<FaceAdaptReport>,
    /// What the shots' face memory found, when it was built (`AdaptSettings::face_memory`).
    pub face_memory: Option<MemoryReport>,
    /// Where the time went.
    pub phases: Phases,
}

/// Wall time of each phase of one adaptation (s), in the order they run.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Phases {
    /// Importing the base, making the samples (shots and their augmented variants).
    pub samples: f64,
    /// The frozen backbone's features of every sample, and the validation before.
    pub features: f64,
    /// Training the heatmap head (the trainable layers) on those features.
    pub head: f64,
    /// Adapting the face head (the dense refit or the whole head), on a thread of its own
    /// beside the heatmap head's training: the two overlap.
    pub face: f64,
    /// Validation after, exporting to ONNX, the manifest.
    pub export: f64,
}

impl AdaptReport {
    /// A few lines for an operator: what was trained on, how long it took, and the validation
    /// shots' error before and after when there was a split.
    pub fn summary(&self, base: &str, version: &str) -> String {
        let mut s = format!(
            "adapted {base} → {version} on {} shots ({} trained on, {} held for validation; \
             {} samples, {} rehearsal) in {:.1} s: {} epochs, kept epoch {}",
            self.train_shots + self.val_shots,
            self.train_shots,
            self.val_shots,
            self.samples,
            self.rehearsal,
            self.seconds,
            self.epochs_run,
            self.best_epoch
        );
        let p = &self.phases;
        s.push_str(&format!(
            "\ntime: samples {:.1} s, backbone features {:.1} s, heatmap head {:.1} s, \
             face head {:.1} s, export {:.1} s",
            p.samples, p.features, p.head, p.face, p.export
        ));
        if let (Some(b), Some(v)) = (&self.val_before, &self.val_after) {
            s.push_str(&format!(
                "\nvalidation shots: median {:.2} px → {:.2} px, Front/Back {:.0} % → {:.0} %",
                b.median_px,
                v.median_px,
                b.class_accuracy * 100.0,
                v.class_accuracy * 100.0
            ));
        }
        if let Some(f) = &self.face {
            let how = match f.epochs {
                Some(e) => format!("whole face head, {e} epochs"),
                None => "face head's dense layer".to_string(),
            };
            s.push_str(&format!(
                "\n{how}: training samples Front/Back {:.0} % → {:.0} %",
                f.train_before * 100.0,
                f.train_after * 100.0
            ));
            if let Some((b, a)) = f.val {
                s.push_str(&format!(
                    ", validation shots {:.0} % → {:.0} %",
                    b * 100.0,
                    a * 100.0
                ));
            }
            if !f.kept {
                s.push_str(" (worse on validation: the base's face head kept)");
            }
        }
        if let Some(m) = &self.face_memory {
            s.push('\n');
            s.push_str(&m.summary());
        }
        if let Some((b, v)) = &self.held_out {
            s.push_str(&format!(
                "\nheld-out frames ({}): median {:.2} px → {:.2} px, p95 {:.1} px → {:.1} px, \
                 Front/Back {:.0} % → {:.0} %",
                v.frames,
                b.median_px,
                v.median_px,
                b.p95_px,
                v.p95_px,
                b.class_accuracy * 100.0,
                v.class_accuracy * 100.0
            ));
        }
        s
    }
}
