//! Time scaling of Cartesian paths: how much slower than planned a TCP path must run so that the
//! joints following it — through the gate's IK, nearest solution first — stay within their speed
//! and acceleration limits.
//!
//! The primitives time their paths in Cartesian space (a trapezoid on path length or angle); the
//! joint motion that results depends on where the arm is. Near a poorly conditioned pose (elbow
//! stretched, wrist far out during a leverage rotation) a modest TCP acceleration asks the elbow
//! for more than it has, and the spline's admission check would stop the primitive. Running the
//! same path with its clock slowed by `k` divides every joint speed by `k` and every acceleration
//! by `k²` (the path's geometry is unchanged), so the path is sampled once, at the control period,
//! before it starts, and `k` is chosen to keep the worst sample under a fraction of the limits.

use super::SafetyGate;
use agile_shared::kinematics::Joints;
use nalgebra::Isometry3;

/// Share of each joint's limits a scaled path may use: the samples are taken before the path
/// runs (a re-targeted approach may bend it a little) and the spline sees second differences of
/// its waypoints, which differ slightly from the sampled ones at the trapezoid's corners.
pub const LIMIT_SHARE: f64 = 0.85;
/// The slowest a path is ever run: a larger factor means the IK jumps between branches along
/// the path, which no slowing fixes; the gate then refuses the jump with a named fault.
pub const MAX_SLOWDOWN: f64 = 8.0;

/// Scaling passes before giving up on convergence: each pass measures the path at the clock it
/// would run at, so a feature narrower than one period at full speed (near a singularity) is
/// resolved once the clock slows; two or three passes settle in practice.
const PASSES: usize = 4;

/// The factor ≥ 1 by which the clock of the path `pose_at` (TCP pose at path time `t`, for
/// `t` in `[0, duration_s]`) must be slowed so that, followed from joints `from` at one waypoint
/// per `period_s`, no joint exceeds [`LIMIT_SHARE`] of its speed or acceleration limit.
///
/// Samples where IK has no solution end the scan there (the gate will refuse that pose with the
/// reason when the path reaches it); the result is capped at [`MAX_SLOWDOWN`]. Allocates
/// nothing: it runs in the control cycle that starts the path.
pub fn slowdown(
    gate: &SafetyGate,
    from: &Joints,
    period_s: f64,
    duration_s: f64,
    pose_at: &dyn Fn(f64) -> Isometry3<f64>,
) -> f64 {
    if period_s <= 0.0 || duration_s <= 0.0 || !period_s.is_finite() || !duration_s.is_finite() {
        return 1.0;
    }
    let mut k: f64 = 1.0;
    for _ in 0..PASSES {
        let r = worst_ratio(gate, from, period_s, period_s / k, duration_s, pose_at);
        if r <= 1.0 {
            break;
        }
        // Speeds scale with 1/k and accelerations with 1/k²; the ratio already takes the root
        // of the latter, so multiplying by it meets the worst sample.
        k = (k * r * 1.01).min(MAX_SLOWDOWN);
        if k >= MAX_SLOWDOWN {
            break;
        }
    }
    k
}

/// The worst joint speed or root acceleration ratio to [`LIMIT_SHARE`] of the limits when the
/// path advances `step_s` of its time per control period `period_s`.
fn worst_ratio(
    gate: &SafetyGate,
    from: &Joints,
    period_s: f64,
    step_s: f64,
    duration_s: f64,
    pose_at: &dyn Fn(f64) -> Isometry3<f64>,
) -> f64 {
    let lim = &gate.arm().limits;
    let (v_max, a_max) = (&lim.max_speed_rad_s, &lim.max_accel_rad_s2);
    let (mut prev, mut cur) = (*from, *from);
    let mut worst: f64 = 0.0;
    // The path plus one period of rest: stopping at its end is part of its acceleration.
    let samples = (duration_s / step_s).ceil() as usize + 1;
    for i in 1..=samples {
        let t = (i as f64 * step_s).min(duration_s);
        let Ok(q) = gate.ik_nearest(&pose_at(t), &cur) else {
            break;
        };
        for j in 0..6 {
            let v = (q[j] - cur[j]).abs() / period_s;
            let a = (q[j] - 2.0 * cur[j] + prev[j]).abs() / (period_s * period_s);
            worst = worst
                .max(v / (LIMIT_SHARE * v_max[j]))
                .max((a / (LIMIT_SHARE * a_max[j])).sqrt());
        }
        (prev, cur) = (cur, q);
    }
    worst
}
