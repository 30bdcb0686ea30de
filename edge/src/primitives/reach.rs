//! Whether a primitive can run from where the arm is, checked before it starts: every phase's
//! path followed through the arm's IK, singularity margins and the table plane, with the tool
//! as the phases' grips leave it.

use super::sequence::{Action, ArmModel, GripperCmd, Phases};
use crate::servo::safety::{ToolState, HELD_POINTS};
use agile_shared::kinematics::Joints;
use nalgebra::{Isometry3, Point3};

/// Why a primitive cannot be run from where the arm is.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{primitive} would fail {why} in phase {phase}")]
pub struct Unreachable {
    /// The primitive.
    pub primitive: &'static str,
    /// The first phase whose path fails.
    pub phase: &'static str,
    /// The safety gate's code for why (`singularity`, `ik_failure`, `workspace`,
    /// `table_plane`).
    pub why: &'static str,
}

/// Checks every path of `phases`, entered in order from the TCP `from` as the runner would
/// enter them (each from where the previous one ends), against the arm: a primitive that would
/// stop half way — with a part in the fingers — is refused before it starts. The tool is
/// followed through the phases' grips: open at the start, closed to
/// [`Phases::grip_opening_m`] and carrying [`Phases::underside`] after a close. Returns the
/// TCP where the primitive ends.
pub fn check_reach<P: Phases + Clone>(
    phases: &P,
    from: &Isometry3<f64>,
    arm: &dyn ArmModel,
) -> Result<Isometry3<f64>, Unreachable> {
    check_reach_from(phases, 0, from, arm)
}

/// [`check_reach`] of the phases from `first` on, entered from `from`: what is left of a
/// primitive whose earlier phases have run (and whose plan they may have re-targeted). Those
/// earlier phases are its approach, with the gripper open and nothing in it.
pub fn check_reach_from<P: Phases + Clone>(
    phases: &P,
    first: usize,
    from: &Isometry3<f64>,
    arm: &dyn ArmModel,
) -> Result<Isometry3<f64>, Unreachable> {
    let mut p = phases.clone();
    let mut at = *from;
    let mut q: Option<Joints> = None;
    let mut tool = ToolState::open();
    for (i, phase) in phases.phase_names().iter().enumerate().skip(first) {
        let refused = |why| Unreachable {
            primitive: phases.name(),
            phase,
            why,
        };
        match p.enter(i, &at) {
            Ok(Action::Move(path)) => {
                q = Some(arm.follow(&path, q.as_ref(), &tool).map_err(refused)?);
                at = path.at(path.duration_s());
            }
            Ok(Action::Grip(GripperCmd::Close { .. })) => {
                tool = ToolState {
                    opening_m: p.grip_opening_m(),
                    held: Some(held_in_tcp(&p.underside(), &at)),
                };
            }
            Ok(Action::Grip(GripperCmd::Open)) => tool = ToolState::open(),
            Err(_) => return Err(refused("profile")),
        }
    }
    Ok(at)
}

/// A held part's underside (world points while it lay on the table) in the frame of the TCP
/// that closed on it: the part moves with the pads from then on.
pub(super) fn held_in_tcp(
    underside: &[Point3<f64>; HELD_POINTS],
    tcp: &Isometry3<f64>,
) -> [Point3<f64>; HELD_POINTS] {
    underside.map(|p| tcp.inverse_transform_point(&p))
}
