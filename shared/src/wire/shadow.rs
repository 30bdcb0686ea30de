//! `agile/robot/<id>/shadow`: a candidate model running in shadow beside the live one, frame by
//! frame — what each read, whether they agree, and the tally the promote rule is judged on.

use super::codec::wire_message;
use super::common::Header;
use super::edge_to_station::AnchorDetection;
use serde::{Deserialize, Serialize};

/// Where a shadow stands: its counts and the figures the rule reads (`[deploy.shadow]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShadowTally {
    /// Frames compared so far (every frame the candidate ran on).
    pub frames: u64,
    /// Of those, the frames where the live model was confident: the ones the rule counts.
    pub counted: u64,
    /// Counted frames the rule needs.
    pub counted_needed: u64,
    /// Fraction of counted frames on which the candidate read the live model's face (0 before
    /// any).
    pub face_agreement: f64,
    /// Median anchor distance (px) over the counted frames whose faces agree, when any.
    pub anchor_median_px: Option<f64>,
    /// Median distance of the anchors' points on the part (mm), where both were deprojected.
    pub anchor_median_mm: Option<f64>,
    /// Tasks ended since the shadow began.
    pub tasks: u64,
    /// Tasks the rule needs.
    pub tasks_needed: u64,
}

/// One frame both models read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShadowMsg {
    /// Header (`stamp_ns` is the frame's capture time).
    #[serde(flatten)]
    pub header: Header,
    /// The live model's version.
    pub live_version: String,
    /// The candidate's version.
    pub candidate_version: String,
    /// What the live model read (what acted).
    pub live: Option<AnchorDetection>,
    /// What the candidate read (what did not act).
    pub candidate: Option<AnchorDetection>,
    /// The live model was confident: the frame counts toward the rule.
    pub counted: bool,
    /// Both read a face and it is the same; `None` when the live model read none.
    pub face_agrees: Option<bool>,
    /// Distance of the two anchors (px), where both read the same face.
    pub anchor_px: Option<f64>,
    /// Distance of the two anchors' points on the part (mm), where both were deprojected.
    pub anchor_mm: Option<f64>,
    /// The candidate's confidence (its model output's, before thresholding).
    pub candidate_confidence: f64,
    /// The candidate's inference time (µs).
    pub candidate_t_inf_us: u64,
    /// The tally after this frame.
    pub tally: ShadowTally,
}
wire_message!(ShadowMsg, "shadow", 1);

/// A shadow's progress, carried by the 1 Hz metrics while one runs (so that a command waiting
/// for its verdict need not subscribe to the reports, whose subscribers are the recorders the
/// shadow requires).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShadowProgress {
    /// The candidate's version.
    pub version: String,
    /// The live model's version.
    pub live_version: String,
    /// The tally so far.
    pub tally: ShadowTally,
}

/// How a shadow ended, or that it began.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShadowStatus {
    /// The candidate runs beside the live model.
    Started,
    /// The rule passed and the candidate was swapped in (the live model kept for rollback).
    Promoted,
    /// The rule failed: the candidate was unloaded without ever acting.
    RolledBack,
    /// Ended undecided (no station recording, out of time, the live model changed, replaced,
    /// the edge stopping): unloaded without acting.
    Dropped,
}

impl ShadowStatus {
    /// Its wire name.
    pub fn name(self) -> &'static str {
        match self {
            ShadowStatus::Started => "started",
            ShadowStatus::Promoted => "promoted",
            ShadowStatus::RolledBack => "rolled_back",
            ShadowStatus::Dropped => "dropped",
        }
    }
}
