//! The perception stream's stage: a captured frame through the anchor model and the depth
//! geometry, paired with the robot state by soft sync, into the observation the control stream
//! reads through a lock-free swap.

use super::sync::StateHistory;
use crate::anchoring::AnchorObservation;
use crate::drivers::Capture;
use crate::perception::{Perceived, Perception, PerceptionError};

/// What the control stream reads: the newest frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Per-stream sequence number.
    pub seq: u64,
    /// Exposure time of the frame (ns).
    pub capture_ns: u64,
    /// The anchor, or `None` ("no anchor": nothing detected, or the pair was rejected).
    pub anchor: Option<AnchorObservation>,
}

/// One frame's outcome, for telemetry and counters.
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// What goes to the control stream.
    pub observation: Observation,
    /// The perception output.
    pub perceived: Perceived,
    /// Whether soft sync rejected the pair.
    pub sync_rejected: bool,
}

/// The stage.
pub struct PerceptionStage {
    perception: Perception,
    seq: u64,
}

impl PerceptionStage {
    /// Wraps the perception pipeline.
    pub fn new(perception: Perception) -> Self {
        Self { perception, seq: 0 }
    }

    /// The pipeline.
    pub fn perception(&self) -> &Perception {
        &self.perception
    }

    /// The pipeline (for hot swaps).
    pub fn perception_mut(&mut self) -> &mut Perception {
        &mut self.perception
    }

    /// Runs one frame, pairing it with `states`.
    pub fn process(
        &mut self,
        frame: &Capture,
        states: &mut StateHistory,
    ) -> Result<FrameResult, PerceptionError> {
        let perceived = self.perception.perceive(&frame.rgb, &frame.depth)?;
        let paired = states.pair(frame.stamp_ns);
        self.seq += 1;
        let anchor = if paired.is_some() {
            perceived.observation
        } else {
            None
        };
        Ok(FrameResult {
            observation: Observation {
                seq: self.seq,
                capture_ns: frame.stamp_ns,
                anchor,
            },
            perceived,
            sync_rejected: paired.is_none(),
        })
    }
}
