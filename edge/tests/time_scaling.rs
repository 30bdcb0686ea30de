//! Time scaling slows a Cartesian path just enough for its joints to stay within their limits.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::primitives::motion::{Limits, Line, Rotation};
use agile_edge::primitives::sequence::Path;
use agile_edge::servo::time_scaling::{slowdown, LIMIT_SHARE};
use agile_edge::servo::SafetyGate;
use agile_edge::spline::SplineStream;
use agile_shared::config::SafetyConfig;
use agile_shared::kinematics::{Joints, UR5E};
use nalgebra::{Point3, Translation3, Unit, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Tool pointing down above the table in front of the robot.
const Q0: [f64; 6] = [PI, -1.2, 1.6, -1.97, -FRAC_PI_2, 0.0];
const PERIOD_S: f64 = 0.02;

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, 0.174, SafetyConfig::default())
}

/// A leverage-like rotation of the TCP about a horizontal axis through a point on the table
/// below it, with a rotational acceleration far above what the wrist can give.
fn fast_rotation(g: &SafetyGate) -> Path {
    let start = g.tcp(&Q0);
    let p = start.translation.vector;
    Path::Rotation(
        Rotation::new(
            start,
            Point3::new(p.x, p.y, p.z - 0.08),
            Unit::new_normalize(-Vector3::y()),
            1.0,
            Limits {
                speed: 2.0,
                accel: 25.0,
            },
        )
        .unwrap(),
    )
}

/// Follows `path` with its clock slowed by `k`, one waypoint per period, through IK and the
/// spline's admission check; the first refusal, if any.
fn follow(g: &SafetyGate, path: &Path, k: f64) -> Result<usize, String> {
    let lim = &UR5E.limits;
    let mut spline = SplineStream::new(Q0, PERIOD_S);
    let mut q: Joints = Q0;
    let steps = (path.duration_s() * k / PERIOD_S).ceil() as usize + 3;
    for i in 1..=steps {
        let t = (i as f64 * PERIOD_S / k).min(path.duration_s());
        q = g.ik_nearest(&path.at(t), &q).map_err(|e| e.to_string())?;
        spline
            .check(&q, &lim.max_speed_rad_s, &lim.max_accel_rad_s2)
            .map_err(|e| format!("step {i}: {e}"))?;
        spline.set_next(q);
        spline.advance(PERIOD_S);
    }
    Ok(steps)
}

#[test]
fn a_gentle_line_runs_as_planned() {
    let g = gate();
    let start = g.tcp(&Q0);
    let path = Path::Line(
        Line::new(
            start,
            Translation3::new(0.05, 0.0, 0.0) * start,
            Limits {
                speed: 0.1,
                accel: 0.5,
            },
        )
        .unwrap(),
    );
    let k = slowdown(&g, &Q0, PERIOD_S, path.duration_s(), &|t| path.at(t));
    assert_eq!(k, 1.0);
    follow(&g, &path, k).unwrap();
}

#[test]
fn a_rotation_too_fast_for_the_wrist_is_slowed_until_the_spline_admits_every_waypoint() {
    let g = gate();
    let path = fast_rotation(&g);
    // As planned, the spline refuses it: this is the fault the scaling prevents.
    let refused = follow(&g, &path, 1.0).unwrap_err();
    assert!(refused.contains("acceleration"), "{refused}");
    let k = slowdown(&g, &Q0, PERIOD_S, path.duration_s(), &|t| path.at(t));
    // Acceleration scales with 1/k²: 25 rad/s² at a lever of ~0.1 m needs well over 1.
    assert!(k > 1.3 && k < 4.0, "k = {k}");
    follow(&g, &path, k).unwrap();
}

#[test]
fn the_slowdown_is_no_more_than_the_limits_need() {
    let g = gate();
    let path = fast_rotation(&g);
    let k = slowdown(&g, &Q0, PERIOD_S, path.duration_s(), &|t| path.at(t));
    // Slowed only to the share of the limits, not beyond: at the full limits (share 1) the path
    // is admitted already a little faster than k.
    let k_full = k * LIMIT_SHARE.sqrt();
    follow(&g, &path, k_full * 1.02).unwrap();
    assert!(follow(&g, &path, k_full * 0.8).is_err());
}

#[test]
fn degenerate_timing_inputs_leave_the_path_unscaled() {
    let g = gate();
    let path = fast_rotation(&g);
    for (period, duration) in [
        (0.0, 1.0),
        (f64::NAN, 1.0),
        (0.02, 0.0),
        (0.02, f64::INFINITY),
    ] {
        assert_eq!(slowdown(&g, &Q0, period, duration, &|t| path.at(t)), 1.0);
    }
}
