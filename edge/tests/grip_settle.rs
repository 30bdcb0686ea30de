//! The fingers close only on a settled arm: a grasp that starts while the arm is still sinking
//! the last millimetre would pass the pads over a thin sheet (did-009 in the closed loop).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::anchoring::{anchor, Primitive};
use agile_edge::primitives::{GripperCmd, GripperReading, PickPlace, Runner, Status, Tick};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use nalgebra::{Isometry3, Translation3};

mod common {
    pub mod sheet;
}
use common::sheet::sheet_at;

const PERIOD_S: f64 = 0.02;

/// Runs a pick of the sheet with a perfectly tracking arm until its grasp phase starts; then
/// ticks with the measured TCP `lag(k)` above the commanded one at grasp tick `k`. Returns the
/// grasp tick at which the close was sent.
fn ticks_until_close(lag: impl Fn(usize) -> f64) -> usize {
    let cfg = EdgeConfig::default();
    let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
    let q0 = cfg.task.home_q_rad;
    let home = gate.tcp(&q0);
    let arm = GatedArm::new(&gate, q0, PERIOD_S);
    let Primitive::PickPlace(plan) = anchor(&sheet_at(0.0), 0.0).unwrap() else {
        panic!("front up must pick");
    };
    let pick = PickPlace::new(plan, &cfg.primitives, cfg.task.goal_xy_m, home.rotation);
    let mut runner = Runner::new(pick, home);
    let open = GripperReading {
        width_mm: 85.0,
        object: false,
    };
    let mut at: Isometry3<f64> = home;
    for _ in 0..20_000 {
        if runner.phase() == "grasp" {
            break;
        }
        let (cmd, status) = runner.step(&Tick {
            dt_s: PERIOD_S,
            hold: false,
            tcp: at,
            gripper: open,
            force_n: [0.0; 3],
            observation: None,
            arm: &arm,
        });
        assert_eq!(status, Status::Running, "before the grasp");
        assert!(cmd.gripper.is_none(), "no gripper command before the grasp");
        at = cmd.tcp;
    }
    assert_eq!(runner.phase(), "grasp");
    for k in 0..500 {
        let measured = Translation3::new(0.0, 0.0, lag(k)) * at;
        let (cmd, _) = runner.step(&Tick {
            dt_s: PERIOD_S,
            hold: false,
            tcp: measured,
            gripper: open,
            force_n: [0.0; 3],
            observation: None,
            arm: &arm,
        });
        if let Some(g) = cmd.gripper {
            assert!(matches!(g, GripperCmd::Close { .. }), "{g:?}");
            return k;
        }
    }
    panic!("the fingers never closed");
}

#[test]
fn the_fingers_close_once_the_arm_has_settled_not_while_it_sinks() {
    // 1.5 mm high for the first 10 ticks (200 ms), then where commanded.
    let k = ticks_until_close(|k| if k < 10 { 0.0015 } else { 0.0 });
    assert_eq!(k, 10);
}

#[test]
fn an_arm_that_never_settles_gets_its_grasp_after_a_second() {
    let k = ticks_until_close(|_| 0.0015);
    // Once 1 s of 20 ms ticks has passed (the first grasp tick counts its own 20 ms).
    assert!((48..=51).contains(&k), "closed at tick {k}");
}

#[test]
fn a_settled_arm_closes_in_the_first_grasp_tick() {
    assert_eq!(ticks_until_close(|_| 0.0), 0);
}
