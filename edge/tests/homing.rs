//! Homing between tasks: from a low pose near the elbow singularity (where a Cartesian lift
//! would ask the elbow for more than it has) the arm rises to the home height, then reaches the
//! home joints exactly, every waypoint within its share of the joint limits.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::homing::{Homing, HomingStep};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{SafetyConfig, TaskConfig};
use agile_shared::kinematics::{Joints, UR5E};

const DT: f64 = 0.02;

fn run(gate: &SafetyGate, from: Joints, home: Joints) -> Vec<Joints> {
    let mut h = Homing::new(gate, &UR5E, from, home).unwrap();
    let mut path = vec![from];
    for _ in 0..5000 {
        match h.step(DT, gate, path.last().unwrap()).unwrap() {
            HomingStep::Waypoint(q) => path.push(q),
            HomingStep::Done => return path,
        }
    }
    panic!("homing did not finish in 100 s");
}

#[test]
fn from_a_low_stretched_pose_the_arm_rises_first_then_reaches_home() {
    let gate = SafetyGate::new(
        UR5E,
        agile_shared::tool::TCP_OFFSET_M,
        SafetyConfig::default(),
    );
    let home = TaskConfig::default().home_q_rad;
    // The elbow as straight as the workspace allows, tool down, the TCP low and far out: where
    // pivot flips end. Found by search over elbow and shoulder, not hand-tuned.
    let low = (0..40)
        .flat_map(|e| (0..300).map(move |k| (0.3 + 0.05 * f64::from(e), -0.01 * f64::from(k))))
        .map(|(q2, q1)| {
            [
                home[0],
                q1,
                q2,
                -std::f64::consts::FRAC_PI_2 - q1 - q2,
                home[4],
                home[5],
            ]
        })
        .find(|q| {
            let p = gate.tcp(q).translation.vector;
            // 5 cm inside the workspace's far edge: a joint-space leg does not move straight.
            (0.05..0.15).contains(&p.z) && p.x < 0.75 && gate.check_joints(q, q, 1.0).is_ok()
        })
        .expect("a low stretched pose inside the workspace");
    let z0 = gate.tcp(&low).translation.z;
    let home_z = gate.tcp(&home).translation.z;
    assert!(z0 < home_z - 0.05, "a low start: {z0} vs home {home_z}");

    let path = run(&gate, low, home);
    assert_eq!(*path.last().unwrap(), home, "ends exactly at home");
    // The first leg only rises: the TCP's height never falls below where it started, and it
    // reaches the home height before the second leg swings the arm.
    let zs: Vec<f64> = path.iter().map(|q| gate.tcp(q).translation.z).collect();
    assert!(zs.iter().all(|z| *z >= z0 - 1e-6), "never below the start");
    let top = zs
        .iter()
        .position(|z| (z - home_z).abs() < 1e-3)
        .expect("reaches the home height");
    let xy = |q: &Joints| {
        let p = gate.tcp(q).translation.vector;
        (p.x, p.y)
    };
    let (x0, y0) = xy(&low);
    let (xt, yt) = xy(&path[top]);
    assert!(
        ((xt - x0).powi(2) + (yt - y0).powi(2)).sqrt() < 0.05,
        "the first leg is mostly upward"
    );
    // Every step within 30 % of each joint's speed limit (plus rounding).
    for w in path.windows(2) {
        for j in 0..6 {
            let v = (w[1][j] - w[0][j]).abs() / DT;
            assert!(
                v <= 0.3 * UR5E.limits.max_speed_rad_s[j] + 1e-6,
                "joint {j}: {v}"
            );
        }
    }
}

#[test]
fn already_home_is_done_at_once() {
    let gate = SafetyGate::new(
        UR5E,
        agile_shared::tool::TCP_OFFSET_M,
        SafetyConfig::default(),
    );
    let home = TaskConfig::default().home_q_rad;
    let path = run(&gate, home, home);
    assert!(path.len() <= 3, "{} steps", path.len());
    assert!(path.iter().all(|q| *q == home));
}
