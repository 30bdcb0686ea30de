//! Decisions planned off the control thread: the planning thread answers what planning in the
//! cycle would, and a task holds the arm until the answer comes.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::agent::perception_stream::Observation;
use agile_edge::agent::plan::{InlinePlanner, PlanRequest, Planner, ThreadPlanner};
use agile_edge::agent::{Task, TaskEvent};
use agile_edge::primitives::{ArmModel, GripperReading};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use std::time::{Duration, Instant};

#[allow(dead_code)] // this file uses the look fixture, not the look ticks
mod common {
    pub mod look;
}
use common::look::back_up_at;

const PERIOD_S: f64 = 0.02;

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default())
}

fn request(x: f64, cfg: &EdgeConfig, arm: &dyn ArmModel, g: &SafetyGate) -> PlanRequest {
    PlanRequest {
        obs: back_up_at(x),
        goal: cfg.task.goal_xy_m,
        goal_yaw_rad: None,
        tcp: g.tcp(&cfg.task.home_q_rad),
        q: arm.joints(),
        prim: cfg.primitives.clone(),
        view: None,
        after_flip: None,
    }
}

/// Polls `planner` until it answers, for at most 10 s.
fn wait(planner: &mut dyn Planner) -> agile_edge::agent::plan::PlanReply {
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(r) = planner.poll() {
            return r;
        }
        assert!(Instant::now() < end, "no reply in 10 s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn the_planning_thread_answers_as_planning_in_the_cycle_does() {
    let cfg = EdgeConfig::default();
    let g = gate();
    let arm = GatedArm::new(&g, cfg.task.home_q_rad, PERIOD_S);
    let mut threaded = ThreadPlanner::spawn(g.clone(), PERIOD_S).unwrap();
    let mut inline = InlinePlanner::default();
    // In reach; out of reach but saved by a move; too far to save.
    for x in [0.42, 0.62, 0.75] {
        let id = threaded.submit(request(x, &cfg, &arm, &g).into(), &arm);
        let a = wait(&mut threaded);
        assert_eq!(a.id, id);
        inline.submit(request(x, &cfg, &arm, &g).into(), &arm);
        let b = inline.poll().unwrap();
        assert!(inline.poll().is_none(), "one reply per request");
        match (&a.result, &b.result) {
            (Ok(pa), Ok(pb)) => {
                assert_eq!(
                    format!("{:?}", pa.relocating),
                    format!("{:?}", pb.relocating),
                    "x = {x}"
                );
                assert_eq!(format!("{pa:?}"), format!("{pb:?}"), "x = {x}");
            }
            (Err(fa), Err(fb)) => assert_eq!(fa, fb, "x = {x}"),
            _ => panic!("x = {x}: {:?} vs {:?}", a.result.is_ok(), b.result.is_ok()),
        }
        if x == 0.75 {
            assert!(a.result.is_err());
        } else {
            assert!(a.result.is_ok());
        }
    }
}

#[test]
fn a_task_holds_the_arm_until_the_planning_thread_answers() {
    let cfg = EdgeConfig::default();
    let g = gate();
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let arm = GatedArm::new(&g, q0, PERIOD_S);
    let mut planner = ThreadPlanner::spawn(g.clone(), PERIOD_S).unwrap();
    let mut task = Task::new(&cfg.primitives, &cfg.task, 0);
    let open = GripperReading {
        width_mm: 85.0,
        object: false,
    };
    let mut events = Vec::new();
    let mut holding_ticks = 0;
    let end = Instant::now() + Duration::from_secs(10);
    for i in 1..=10_000u64 {
        // Three fresh frames of a part that must be moved before its flip, then none.
        let o = Observation {
            seq: i,
            capture_ns: i * 100_000_000,
            anchor: Some(back_up_at(0.62)),
        };
        let fresh = (i <= 3).then_some(&o);
        let cmd = task.step(
            i * 100_000_000 + 5_000_000,
            PERIOD_S,
            &tcp,
            &tcp,
            open,
            [0.0; 3],
            fresh,
            Some(o.capture_ns),
            u64::MAX,
            &arm,
            &mut planner,
            &mut |e| events.push(e),
        );
        if task.phase().is_some() {
            // Started by the reply taken in this tick; it commands from the next one.
            let next = task.step(
                i * 100_000_000 + 25_000_000,
                PERIOD_S,
                &tcp,
                &tcp,
                open,
                [0.0; 3],
                None,
                Some(o.capture_ns),
                u64::MAX,
                &arm,
                &mut planner,
                &mut |e| events.push(e),
            );
            assert!(cmd.is_none() && next.is_some(), "{cmd:?} then {next:?}");
            break;
        }
        if i >= 3 {
            // Decided, not yet planned: no command, so the arm holds.
            assert!(cmd.is_none());
            holding_ticks += 1;
        }
        assert!(Instant::now() < end, "no plan in 10 s: {events:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(holding_ticks >= 1);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, TaskEvent::Relocating { .. })),
        "{events:?}"
    );
    assert_eq!(task.phase().map(|p| p.0), Some("pick_place"));
}
