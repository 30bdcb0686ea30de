//! Going home between tasks, as an operator would jog the arm: first up to the home pose's
//! height above where the TCP is (so the fingers leave the part and the table upward), then to
//! the home joints. Both legs are joint-space moves on synchronised trapezoids at a fraction of
//! each joint's limits — homing is how the arm leaves a poorly conditioned pose, where a
//! Cartesian line would ask the elbow for more than it has. Every waypoint passes the safety
//! gate's workspace and speed checks.

use crate::primitives::profile::{ProfileError, Trapezoid};
use crate::servo::{Fault, SafetyGate};
use agile_shared::kinematics::{DhParams, Joints};
use nalgebra::{Isometry3, Translation3};

/// The moves use at most this fraction of each joint's speed and acceleration limit.
const JOINT_FRACTION: f64 = 0.3;
/// A joint closer than this to its target (rad) does not shape the profile.
const AT_TARGET_RAD: f64 = 1e-4;

/// Why homing stopped short.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomingError {
    /// The safety gate refused a waypoint.
    #[error(transparent)]
    Gate(#[from] Fault),
    /// A waypoint would exceed a joint's speed or acceleration on the spline.
    #[error(transparent)]
    JointLimit(#[from] crate::spline::LimitExceeded),
    /// A motion profile could not be planned.
    #[error(transparent)]
    Profile(#[from] ProfileError),
}

/// What a homing step commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HomingStep {
    /// Send these joints.
    Waypoint(Joints),
    /// Home reached.
    Done,
}

/// One joint-space leg.
#[derive(Debug, Clone, Copy)]
struct Leg {
    from: Joints,
    to: Joints,
    profile: Trapezoid,
}

impl Leg {
    /// A rest-to-rest move whose speed and acceleration keep every joint within its share of
    /// `v_max` / `a_max`.
    fn new(from: Joints, to: Joints, v_max: &Joints, a_max: &Joints) -> Result<Self, ProfileError> {
        let (mut v_s, mut a_s) = (f64::INFINITY, f64::INFINITY);
        for j in 0..6 {
            let d = (to[j] - from[j]).abs();
            if d > AT_TARGET_RAD {
                v_s = v_s.min(JOINT_FRACTION * v_max[j] / d);
                a_s = a_s.min(JOINT_FRACTION * a_max[j] / d);
            }
        }
        // Already there: a zero-length profile ends at once.
        let profile = if v_s.is_finite() {
            Trapezoid::new(1.0, v_s, a_s)?
        } else {
            Trapezoid::new(0.0, 1.0, 1.0)?
        };
        Ok(Self { from, to, profile })
    }

    fn at(&self, t: f64) -> Joints {
        let (s, _, _) = self.profile.at(t);
        let mut q = self.from;
        for j in 0..6 {
            q[j] = self.from[j] + (self.to[j] - self.from[j]) * s;
        }
        q
    }
}

/// A homing motion in progress.
#[derive(Debug, Clone)]
pub struct Homing {
    legs: [Option<Leg>; 2],
    leg: usize,
    t_s: f64,
}

impl Homing {
    /// Plans homing from the commanded joints `q_now` to `home`. The lift leg is left out when
    /// the TCP is already at the home height or no IK solution reaches the pose above it.
    pub fn new(
        gate: &SafetyGate,
        arm: &DhParams,
        q_now: Joints,
        home: Joints,
    ) -> Result<Self, ProfileError> {
        let (v, a) = (&arm.limits.max_speed_rad_s, &arm.limits.max_accel_rad_s2);
        let tcp = gate.tcp(&q_now);
        let home_z = gate.tcp(&home).translation.z;
        let p = tcp.translation.vector;
        let q_top = if p.z < home_z {
            let top = Isometry3::from_parts(Translation3::new(p.x, p.y, home_z), tcp.rotation);
            // Timing is the leg's business: a long horizon only asks for a reachable pose.
            gate.check_without_margin(&top, &q_now, 3600.0).ok()
        } else {
            None
        };
        let legs = match q_top {
            Some(q_top) => [
                Some(Leg::new(q_now, q_top, v, a)?),
                Some(Leg::new(q_top, home, v, a)?),
            ],
            None => [Some(Leg::new(q_now, home, v, a)?), None],
        };
        Ok(Self {
            legs,
            leg: 0,
            t_s: 0.0,
        })
    }

    /// Advances by `dt_s` from the last commanded joints `q_last`; a waypoint the gate refuses
    /// ends homing with its fault.
    pub fn step(
        &mut self,
        dt_s: f64,
        gate: &SafetyGate,
        q_last: &Joints,
    ) -> Result<HomingStep, HomingError> {
        self.t_s += dt_s;
        let Some(leg) = self.legs.get(self.leg).copied().flatten() else {
            return Ok(HomingStep::Done);
        };
        let q = leg.at(self.t_s);
        if self.t_s >= leg.profile.duration_s() {
            self.leg += 1;
            self.t_s = 0.0;
        }
        gate.check_joints(&q, q_last, dt_s)?;
        Ok(HomingStep::Waypoint(q))
    }
}
