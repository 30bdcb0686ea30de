//! `[deploy.shadow]`: how a model pushed in shadow is judged against the live one before it
//! may act — the rule that promotes or rolls it back, written where the cell's owner sets it.

use super::{in_range, Invalid};
use serde::{Deserialize, Serialize};

/// `[deploy.shadow]`: a candidate runs beside the live model on the same frames, without acting;
/// it is promoted when, on `frames` frames where the live model is confident (and after `tasks`
/// tasks ended), it read the same face on at least `min_face_agreement` of them and put its
/// anchor within `max_anchor_median_px` of the live one's (median over the frames whose faces
/// agree). Otherwise it is rolled back; it never acts before.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowConfig {
    /// Frames where the live model is confident that the verdict needs (K).
    pub frames: u64,
    /// Tasks that must end during the shadow besides (0: frames alone decide).
    pub tasks: u64,
    /// The live model's confidence from which a frame counts (its detections below it are
    /// not taken as the truth a candidate is held to).
    pub confident: f64,
    /// Fraction of counted frames on which the candidate must read the live model's face.
    pub min_face_agreement: f64,
    /// Largest median anchor distance (px, camera resolution) over the counted frames whose
    /// faces agree.
    pub max_anchor_median_px: f64,
    /// A shadow still undecided after this long is dropped (s).
    pub max_duration_s: f64,
    /// With no station subscribed to the shadow's reports for this long (its evidence would go
    /// unrecorded) the candidate is dropped (s).
    pub station_grace_s: f64,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        Self {
            frames: 50,
            tasks: 0,
            confident: 0.5,
            min_face_agreement: 0.95,
            max_anchor_median_px: 3.0,
            max_duration_s: 900.0,
            station_grace_s: 5.0,
        }
    }
}

impl ShadowConfig {
    /// Checks every value's range (key paths under `deploy.shadow`).
    pub fn validate(&self) -> Result<(), Invalid> {
        in_range("deploy.shadow.frames", self.frames as f64, 1.0, 1e6)?;
        in_range("deploy.shadow.tasks", self.tasks as f64, 0.0, 1e4)?;
        in_range("deploy.shadow.confident", self.confident, 0.0, 1.0)?;
        in_range(
            "deploy.shadow.min_face_agreement",
            self.min_face_agreement,
            0.0,
            1.0,
        )?;
        in_range(
            "deploy.shadow.max_anchor_median_px",
            self.max_anchor_median_px,
            0.0,
            640.0,
        )?;
        in_range(
            "deploy.shadow.max_duration_s",
            self.max_duration_s,
            1.0,
            86_400.0,
        )?;
        in_range(
            "deploy.shadow.station_grace_s",
            self.station_grace_s,
            0.5,
            600.0,
        )
    }
}
