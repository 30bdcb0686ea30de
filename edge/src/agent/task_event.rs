//! What a task tells while it runs — its events, for the wire and the recorder — and the faults
//! that end it without success.

use crate::primitives::{Contact, PrimitiveFault, Unreachable};
use crate::servo::Fault;

/// Waiting longer than this for a part to be seen ends the task with
/// [`TaskFault::PartNotFound`] (s).
pub const LOOK_PATIENCE_S: f64 = 3.0;

/// Why a task ended without success.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskFault {
    /// A primitive stopped.
    #[error("{0}")]
    Primitive(#[from] PrimitiveFault),
    /// The safety gate refused a command.
    #[error("{0}")]
    Safety(#[from] Fault),
    /// A commanded waypoint would exceed a joint's speed or acceleration.
    #[error("joint_limit: {0}")]
    JointLimit(crate::spline::LimitExceeded),
    /// No primitive that would get the part front up can be run from here.
    #[error("unreachable: {0}")]
    Unreachable(Unreachable),
    /// The hardware refused or failed.
    #[error("backend: {0}")]
    Backend(String),
    /// No part was seen.
    #[error("part_not_found: no anchor in {LOOK_PATIENCE_S} s")]
    PartNotFound,
    /// Too many primitives without reaching the goal.
    #[error("gave_up: {0} primitives without the part front up on the goal")]
    GaveUp(u32),
    /// The operator stopped it.
    #[error("stopped by {0}")]
    Stopped(&'static str),
}

impl TaskFault {
    /// Short code for events.
    pub fn code(&self) -> &'static str {
        match self {
            TaskFault::Primitive(PrimitiveFault::GraspMissed { .. }) => "grasp_missed",
            TaskFault::Primitive(PrimitiveFault::Timeout { .. }) => "timeout",
            TaskFault::Primitive(PrimitiveFault::Obstacle { .. }) => "obstacle",
            TaskFault::Primitive(_) => "primitive",
            TaskFault::Safety(f) => f.code(),
            TaskFault::JointLimit(_) => "joint_limit",
            TaskFault::Unreachable(_) => "unreachable",
            TaskFault::Backend(_) => "backend",
            TaskFault::PartNotFound => "part_not_found",
            TaskFault::GaveUp(_) => "gave_up",
            TaskFault::Stopped(_) => "stopped",
        }
    }
}

/// Something a person (or the recorder) wants to know about.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskEvent {
    /// A primitive started.
    Primitive(&'static str),
    /// The running primitive entered a phase.
    Phase {
        /// Primitive.
        primitive: &'static str,
        /// Phase.
        phase: &'static str,
    },
    /// The watchdog holds the arm: perception is stale.
    WatchdogHold {
        /// Age of the newest frame (ms).
        age_ms: f64,
    },
    /// Fresh perception again.
    WatchdogResume,
    /// A guarded move met the table before its goal: the arm held where it was and the
    /// primitive goes on planned to the table where it was met.
    Contact {
        /// Primitive.
        primitive: &'static str,
        /// Where and how hard.
        contact: Contact,
    },
    /// The pivot flip cannot be run where the part lies (out of the arm's reach, or it would
    /// land the part out of the camera's view): Primitive I first moves the part (still back
    /// up, not turned) to where it can — along the line to the base, or toward the goal.
    Relocating {
        /// Why the flip cannot run where the part is.
        flip: Unreachable,
        /// How the part is moved on the table (m, base frame x and y).
        shift_m: [f64; 2],
    },
    /// A flip's support was chosen (`flip_support = "choose"`): on the table where the pivot's
    /// estimated friction demand ([`crate::primitives::feasibility`]) is within the friction
    /// the cell assumes, in the air where it is not or where a pivot of this task has already
    /// let the part fall back.
    FlipChosen {
        /// The flip chosen: `pivot_flip` or `direct_flip`.
        flip: &'static str,
        /// The friction the pivot would ask of the table (∞: the pivot would lift off).
        demand: f64,
        /// The friction the cell assumes (`primitives.table_friction`).
        assumed: f64,
        /// A pivot of this task let the part fall back: the next flip is made in the air.
        after_pivot: bool,
    },
    /// The approach re-targeted the primitive to where what is left of it cannot be run; it is
    /// given up before the grasp, with nothing in the fingers, and the part is looked at again.
    Replanning {
        /// Why what is left cannot run.
        rest: Unreachable,
    },
    /// Every vote of a look reads the part back up right after a pick-and-place that carried it
    /// front up, which does not turn a part over: one of the two places misread it. Before a
    /// flip is started on that, the part is carried to a third place, away from both, and
    /// looked at there (`super::recheck`; a misread can depend on where the part lies in the
    /// image, and at either place it would repeat). Told again for the next place when one
    /// cannot be reached.
    Rechecking {
        /// Where it is carried (m, base frame x and y).
        to_m: [f64; 2],
    },
    /// The look at the third place decided, without the pick-and-place's face counting for
    /// either side.
    Rechecked {
        /// Front up: the looks that contradicted it are misreads. Back up: it is flipped.
        front_up: bool,
    },
    /// A look reads the part back up after it was seen front up at the third place and carried
    /// by a pick-and-place since: the look is overruled, the part taken as front up.
    MisreadOverruled,
    /// Front up on the goal.
    Succeeded,
    /// Ended without success.
    Failed(TaskFault),
    /// Homing between tasks stopped short (the arm rests where it was).
    HomingFailed(String),
    /// A deployment or rollback swapped the perception model (not a task's event; it shares
    /// the queue so the recorder sees it in order).
    ModelSwapped {
        /// Version now running.
        version: String,
        /// Version replaced.
        previous: String,
    },
    /// A model pushed in shadow began beside the live one, or its shadow ended (not a task's
    /// event either).
    Shadow {
        /// The candidate's version.
        version: String,
        /// The live model's version.
        live_version: String,
        /// Began, promoted, rolled back, dropped.
        status: agile_shared::wire::ShadowStatus,
        /// Why, with the figures.
        detail: String,
    },
}
