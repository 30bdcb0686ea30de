//! A look that contradicts the face a pick-and-place carried the part with, settled at a third
//! place.
//!
//! Primitive I does not turn a part over, so a part carried front up and read back up where it
//! was set down was misread at one of the two places: where it was picked (read front up) or
//! where it lies now (read back up). A misread can depend on where the part lies in the image
//! (docs/fewshot.md: an adapted model read did-041 back up on the goal on every look, and right
//! elsewhere), so looking again at either place repeats it. The tie-break is a look at a third
//! place, away from both, on its votes alone.

use super::plan::VIEW_MARGIN_PX;
use crate::anchoring::AnchorObservation;
use agile_vision::camera::MountedCamera;
use nalgebra::Vector3;

/// How far from where the part lies the third places are (m): well beyond a misread's reach,
/// within the camera's view and the arm's around the goal.
pub const SHIFT_M: f64 = 0.08;
/// A third place at least this far from where the part was read front up (m).
pub const MIN_APART_M: f64 = 0.04;
/// Directions around the part tried for a third place.
const DIRECTIONS: usize = 8;

/// Third places to carry the part to, best first (farthest from where it was read front up),
/// each with the whole part in view. Fixed size: the task decides in the control cycle, which
/// does not allocate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Places {
    at: [[f64; 2]; DIRECTIONS],
    len: usize,
}

impl Places {
    /// The places [`SHIFT_M`] around the part `now` shows, at least [`MIN_APART_M`] from
    /// `front_seen_at`, where `view` (when known) sees the part's centroid, anchor and pivot
    /// with the planner's margin.
    pub fn around(
        now: &AnchorObservation,
        front_seen_at: [f64; 2],
        view: Option<&MountedCamera>,
    ) -> Self {
        let mut places = Self {
            at: [[0.0; 2]; DIRECTIONS],
            len: 0,
        };
        let mut apart = [0.0; DIRECTIONS];
        for k in 0..DIRECTIONS {
            let a = std::f64::consts::TAU * k as f64 / DIRECTIONS as f64;
            let d = Vector3::new(a.cos(), a.sin(), 0.0) * SHIFT_M;
            let to = [now.centroid.x + d.x, now.centroid.y + d.y];
            let from_front = (to[0] - front_seen_at[0]).hypot(to[1] - front_seen_at[1]);
            let seen = view.is_none_or(|cam| {
                [Some(now.centroid), Some(now.anchor), now.pivot]
                    .iter()
                    .flatten()
                    .all(|p| cam.sees(&(p + d), VIEW_MARGIN_PX))
            });
            if from_front >= MIN_APART_M && seen {
                places.at[places.len] = to;
                apart[places.len] = from_front;
                places.len += 1;
            }
        }
        // Insertion sort, farthest first: eight entries.
        for i in 1..places.len {
            let mut j = i;
            while j > 0 && apart[j - 1] < apart[j] {
                apart.swap(j - 1, j);
                places.at.swap(j - 1, j);
                j -= 1;
            }
        }
        places
    }

    /// The `i`-th place, best first.
    pub fn get(&self, i: usize) -> Option<[f64; 2]> {
        self.at[..self.len].get(i).copied()
    }
}

/// Where a task stands with a look that contradicted a pick-and-place.
// One per task, held in place: boxing the places would allocate in the control cycle.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Recheck {
    /// No look has contradicted one.
    Idle,
    /// The part, seen as `obs`, is being carried to `places`' `next`-th place; the look there
    /// decides on its votes alone.
    Moving {
        /// The part where the contradicting look saw it.
        obs: AnchorObservation,
        /// The third places.
        places: Places,
        /// The one being tried.
        next: usize,
    },
    /// Seen front up at the third place: contradicting looks are overruled from now on.
    Confirmed,
    /// Seen back up there too, or no third place could be reached: believed, not rechecked
    /// again.
    Spent,
}
