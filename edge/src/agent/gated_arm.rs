//! The arm as the primitives may ask about it ([`ArmModel`]): the safety gate's IK, joint limits
//! and singularity margins, and the time scaling that keeps a path's joints within their limits.

use crate::primitives::sequence::Path;
use crate::primitives::ArmModel;
use crate::servo::safety::ToolState;
use crate::servo::time_scaling::{self, LIMIT_SHARE};
use crate::servo::SafetyGate;
use agile_shared::kinematics::Joints;

/// Planned paths are checked at samples this far apart in their time (s): their poses change
/// smoothly, the singularity margins are margins, and a plan is checked in one control cycle.
const PLAN_STEP_S: f64 = 0.05;

/// The arm as the primitives see it: paths start from the spline's newest waypoint (the joints
/// of the TCP last commanded), are slowed until IK along them stays within the joint limits, and
/// are checked against the safety gate before a primitive commits to them.
pub struct GatedArm<'a> {
    gate: &'a SafetyGate,
    from: Joints,
    before: Joints,
    period_s: f64,
}

impl<'a> GatedArm<'a> {
    /// The arm behind `gate`, last commanded to joints `from`, streamed one waypoint per
    /// `period_s`, and taken to be at rest there (see [`Self::after`]).
    pub fn new(gate: &'a SafetyGate, from: Joints, period_s: f64) -> Self {
        Self {
            gate,
            from,
            before: from,
            period_s,
        }
    }

    /// The same arm, whose waypoint before `from` was `before` (the spline's previous one):
    /// their difference is the commanded joint speed that [`ArmModel::at_rest`] judges.
    pub fn after(self, before: Joints) -> Self {
        Self { before, ..self }
    }
}

impl ArmModel for GatedArm<'_> {
    fn slowdown(&self, path: &Path) -> f64 {
        time_scaling::slowdown(
            self.gate,
            &self.from,
            self.period_s,
            path.duration_s(),
            &|t| path.at(t),
        )
    }

    fn follow(
        &self,
        path: &Path,
        seed: Option<&Joints>,
        tool: &ToolState,
    ) -> Result<Joints, &'static str> {
        self.gate
            .check_path(
                seed.unwrap_or(&self.from),
                tool,
                PLAN_STEP_S,
                path.duration_s(),
                &|t| path.at(t),
            )
            .map_err(|f| f.code())
    }

    fn joints(&self) -> Joints {
        self.from
    }

    /// A path timed from rest starts with its joints' acceleration within [`LIMIT_SHARE`] of
    /// the limits; a joint still turning at `v` adds `v / period` to that first step. At rest
    /// means that addition fits in the share the scaling left free, on every joint.
    fn at_rest(&self) -> bool {
        let a_max = &self.gate.arm().limits.max_accel_rad_s2;
        let t = self.period_s;
        (0..6).all(|j| {
            (self.from[j] - self.before[j]).abs() / t <= (1.0 - LIMIT_SHARE) * a_max[j] * t
        })
    }
}
