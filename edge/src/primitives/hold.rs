//! Holding a move without a jolt. When the watchdog holds the arm (perception too old to act
//! on), the move's path clock is slowed to a stop instead of frozen, and sped up again the same
//! way when fresh frames return: a speed override on path time, like a teach pendant's speed
//! slider, whose change is bounded so that it adds at most [`HOLD_DECEL_M_S2`] to the TCP's
//! acceleration. Freezing the clock stops a TCP moving at 0.25 m/s within one 20 ms period —
//! 12 m/s², far past what the joints may do — and the spline's limit check ends the task with
//! `joint_limit` (seen under host stalls, docs/real-cell.md).

use super::sequence::Path;

/// The largest TCP deceleration a hold adds to a move, and acceleration a resume adds (m/s²):
/// half the primitives' default path acceleration, so the two together stay within what the
/// time scaling planned the joints for.
pub const HOLD_DECEL_M_S2: f64 = 0.4;

/// A TCP slower than this counts as at rest: the override may change at once (m/s).
const AT_REST_M_S: f64 = 1e-3;

/// The path-time scale a hold sets: 1 running, 0 held, in between while braking or resuming.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Override {
    scale: f64,
}

impl Default for Override {
    fn default() -> Self {
        Self { scale: 1.0 }
    }
}

impl Override {
    /// Moves the scale toward 0 (`hold`) or 1 over `dt_s`, for a path whose TCP moves at
    /// `nominal_m_s` at full scale; returns the path time to advance by (`dt_s` × scale).
    pub(crate) fn advance(&mut self, hold: bool, dt_s: f64, nominal_m_s: f64) -> f64 {
        let target = if hold { 0.0 } else { 1.0 };
        let step = if nominal_m_s > AT_REST_M_S {
            HOLD_DECEL_M_S2 * dt_s / nominal_m_s
        } else {
            1.0
        };
        self.scale += (target - self.scale).clamp(-step, step);
        dt_s * self.scale
    }
}

/// The TCP's speed along `path` at path time `t` (m/s), by a forward difference.
pub(crate) fn speed_at(path: &Path, t: f64) -> f64 {
    const H: f64 = 1e-3;
    (path.at(t + H).translation.vector - path.at(t).translation.vector).norm() / H
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_brakes_a_fast_move_within_its_deceleration_and_a_resting_one_at_once() {
        let mut o = Override::default();
        // At 0.25 m/s: 0.4 m/s² takes 0.625 s, about 31 periods of 20 ms.
        let mut periods = 0;
        while o.advance(true, 0.02, 0.25) > 0.0 {
            periods += 1;
            assert!(periods < 100);
        }
        assert_eq!(periods, 31);
        // Resuming on a path at rest at that point: full speed in one tick.
        assert!((o.advance(false, 0.02, 0.0) - 0.02).abs() < 1e-12);
        assert!((o.advance(true, 0.02, 0.0)).abs() < 1e-12);
    }
}
