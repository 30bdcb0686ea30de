//! A move ends only on joints at rest: the next path is timed from rest, so a joint still
//! turning when it starts is an acceleration nobody planned (did-105 in the closed loop: a
//! re-targeted approach near the wrist singularity ended "arrived" with joint 5 at 0.16 rad/s,
//! and the descend's first waypoint asked 8.42 rad/s² of an 8.0 limit). And once an approach's
//! time is up, new observations no longer move its goal, so the arm can come to rest.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::anchoring::{anchor, AnchorObservation, Primitive};
use agile_edge::primitives::{ArmModel, GripperReading, PickPlace, Runner, Status, Tick};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::tool::TCP_OFFSET_M;
use nalgebra::Isometry3;

mod common {
    pub mod sheet;
}
use common::sheet::sheet_at;

const PERIOD_S: f64 = 0.02;

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default())
}

/// `q` one period after joint 5 turned at `rad_s`: the waypoint before it.
fn before(q: &Joints, rad_s: f64) -> Joints {
    let mut b = *q;
    b[5] -= rad_s * PERIOD_S;
    b
}

fn pick(home: &Isometry3<f64>) -> Runner<PickPlace> {
    let cfg = EdgeConfig::default();
    let Primitive::PickPlace(plan) = anchor(&sheet_at(0.0), 0.0).unwrap() else {
        panic!("front up must pick");
    };
    let pick = PickPlace::new(plan, &cfg.primitives, cfg.task.goal_xy_m, home.rotation);
    Runner::new(pick, *home)
}

/// The tick at which the approach ends for an arm at rest at home, and that runner.
fn approach_at_rest(g: &SafetyGate, home: &Isometry3<f64>) -> (usize, Runner<PickPlace>) {
    let q = EdgeConfig::default().task.home_q_rad;
    let resting = GatedArm::new(g, q, PERIOD_S);
    let mut r = pick(home);
    let n = (1..2000)
        .find(|_| {
            step(&mut r, &resting, None);
            r.phase() != "approach"
        })
        .expect("the approach ends");
    (n, r)
}

const OPEN: GripperReading = GripperReading {
    width_mm: 85.0,
    object: false,
};

/// One tick with a perfectly tracking arm (the measured TCP is the one commanded last).
fn step(r: &mut Runner<PickPlace>, arm: &dyn ArmModel, obs: Option<&AnchorObservation>) -> Status {
    let tcp = r.commanded();
    r.step(&Tick {
        dt_s: PERIOD_S,
        hold: false,
        tcp,
        gripper: OPEN,
        force_n: [0.0; 3],
        observation: obs,
        arm,
    })
    .1
}

#[test]
fn joints_are_at_rest_only_within_the_acceleration_headroom_the_time_scaling_leaves() {
    let g = gate();
    let q = EdgeConfig::default().task.home_q_rad;
    // Joint 5's limit is 8 rad/s²; the scaling plans to 85 % of it, leaving 1.2 rad/s², which a
    // residual speed v adds as v / 20 ms: at rest up to 0.024 rad/s.
    assert_eq!(g.arm().limits.max_accel_rad_s2[5], 8.0);
    let at = |v| {
        GatedArm::new(&g, q, PERIOD_S)
            .after(before(&q, v))
            .at_rest()
    };
    assert!(
        GatedArm::new(&g, q, PERIOD_S).at_rest(),
        "no previous waypoint: at rest"
    );
    assert!(at(0.0));
    assert!(at(0.023));
    assert!(at(-0.023));
    assert!(!at(0.025));
    assert!(!at(0.164), "did-105's residual wrist speed");
}

#[test]
fn an_approach_on_its_goal_waits_for_a_turning_wrist_then_ends_once_it_rests() {
    let g = gate();
    let q = EdgeConfig::default().task.home_q_rad;
    let home = g.tcp(&q);
    let resting = GatedArm::new(&g, q, PERIOD_S);
    let turning = GatedArm::new(&g, q, PERIOD_S).after(before(&q, 0.164));
    let (n, reference) = approach_at_rest(&g, &home);
    let mut r = pick(&home);
    for k in 0..n + 25 {
        assert_eq!(step(&mut r, &turning, None), Status::Running, "tick {k}");
        assert_eq!(
            r.phase(),
            "approach",
            "tick {k}: ended with the wrist turning"
        );
    }
    assert_eq!(
        r.commanded(),
        reference.commanded(),
        "on the approach's goal"
    );
    step(&mut r, &resting, None);
    assert_eq!(r.phase(), "descend", "at rest, the approach ends at once");
}

#[test]
fn an_approach_whose_joints_never_rest_times_out_instead_of_ending() {
    let g = gate();
    let q = EdgeConfig::default().task.home_q_rad;
    let turning = GatedArm::new(&g, q, PERIOD_S).after(before(&q, 0.164));
    let mut r = pick(&g.tcp(&q));
    let failed = (0..5000)
        .map(|_| step(&mut r, &turning, None))
        .find(|s| *s != Status::Running);
    assert!(
        matches!(failed, Some(Status::Failed(f)) if f.to_string().contains("approach")),
        "{failed:?}"
    );
}

#[test]
fn observations_re_target_an_approach_while_it_runs_and_not_once_its_time_is_up() {
    let g = gate();
    let q = EdgeConfig::default().task.home_q_rad;
    let home = g.tcp(&q);
    // Held at the end of the approach by a wrist that never rests.
    let turning = GatedArm::new(&g, q, PERIOD_S).after(before(&q, 0.164));
    let (n, _) = approach_at_rest(&g, &home);
    let mut r = pick(&home);
    let moved = sheet_at(0.002);
    step(&mut r, &turning, Some(&moved));
    assert_eq!(r.retargets(), 1, "a running approach follows a new anchor");
    for _ in 0..n + 100 {
        step(&mut r, &turning, None);
    }
    let settled = r.commanded().translation.vector;
    for _ in 0..10 {
        step(&mut r, &turning, Some(&sheet_at(-0.002)));
    }
    assert_eq!(r.retargets(), 1, "no re-target after the approach's time");
    // Followed, 4 mm back over 10 ticks would have moved it about 0.6 mm.
    let drift = (r.commanded().translation.vector - settled).norm();
    assert!(
        drift < 5e-5,
        "the goal moved {drift} m after the approach's time"
    );
}

/// A hold from tick 15 to tick 75 of an approach from home; the commanded TCP per tick.
fn approach_held(g: &SafetyGate) -> Vec<nalgebra::Vector3<f64>> {
    let q = EdgeConfig::default().task.home_q_rad;
    let resting = GatedArm::new(g, q, PERIOD_S);
    let mut r = pick(&g.tcp(&q));
    let mut path = vec![r.commanded().translation.vector];
    for k in 0..2000 {
        if r.phase() != "approach" {
            return path;
        }
        let tcp = r.commanded();
        r.step(&Tick {
            dt_s: PERIOD_S,
            hold: (15..75).contains(&k),
            tcp,
            gripper: OPEN,
            force_n: [0.0; 3],
            observation: None,
            arm: &resting,
        });
        path.push(r.commanded().translation.vector);
    }
    panic!("the approach never ended");
}

#[test]
fn a_hold_brakes_the_approach_along_its_path_and_a_resume_speeds_it_up_without_a_jolt() {
    let path = approach_held(&gate());
    let speed = |k: usize| (path[k + 1] - path[k]).norm() / PERIOD_S;
    let accel = |k: usize| (path[k + 1] - 2.0 * path[k] + path[k - 1]).norm() / PERIOD_S.powi(2);
    assert!(
        speed(14) > 0.1,
        "moving fast when the hold came: {} m/s",
        speed(14)
    );
    // Stopped before the hold ends, still held at its end; going again after it.
    assert_eq!(speed(73), 0.0);
    assert!(speed(90) > 0.05, "{} m/s", speed(90));
    // Never more than the path's own 0.8 m/s² and the hold's 0.4 (freezing the path clock
    // instead asks speed(14) / 20 ms, over 5 m/s², in one tick).
    let worst = (1..path.len() - 1).map(accel).fold(0.0, f64::max);
    assert!(worst < 1.25, "{worst} m/s²");
}
