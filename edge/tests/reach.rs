//! A primitive is checked against the arm before it starts: a pivot flip whose leverage rotation
//! would swing the wrist out of reach is refused, and the task moves the part toward the base
//! first; a look after Primitive I does not overturn the face it set down on a minority of reads.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::agent::task::vote;
use agile_edge::agent::{Task, TaskEvent};
use agile_edge::anchoring::{anchor, AnchorObservation, Primitive};
use agile_edge::primitives::{check_reach, PivotFlip};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use agile_shared::Face;

mod common {
    pub mod look;
}
use common::look::{back_up_at, look_tick};

const PERIOD_S: f64 = 0.02;

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default())
}

fn flip_at(x: f64, cfg: &EdgeConfig, g: &SafetyGate) -> Result<(), String> {
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let Primitive::PivotFlip(plan) =
        anchor(&back_up_at(x), cfg.primitives.pre_tilt_deg.to_radians()).unwrap()
    else {
        panic!("back up must pivot");
    };
    let flip = PivotFlip::new(plan, &cfg.primitives, tcp.rotation);
    check_reach(&flip, &tcp, &GatedArm::new(g, q0, PERIOD_S))
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn a_flip_near_the_goal_is_reachable_and_one_far_out_is_refused_at_the_leverage_rotation() {
    let cfg = EdgeConfig::default();
    let g = gate();
    flip_at(0.42, &cfg, &g).unwrap();
    let refused = flip_at(0.62, &cfg, &g).unwrap_err();
    assert!(refused.contains("leverage_rotation"), "{refused}");
}

/// Runs a task's looking phase on `obs` (three fresh frames) from the home pose; the events of
/// the decision.
fn decide_on(obs: AnchorObservation) -> Vec<TaskEvent> {
    let cfg = EdgeConfig::default();
    let g = gate();
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let arm = GatedArm::new(&g, q0, PERIOD_S);
    let mut task = Task::new(&cfg.primitives, &cfg.task, 0);
    let mut events = Vec::new();
    for i in 1..=3u64 {
        look_tick(&mut task, i, obs, &tcp, PERIOD_S, &arm, &mut |e| {
            events.push(e)
        });
    }
    events
}

#[test]
fn a_task_moves_a_far_back_up_part_toward_the_base_before_flipping_it() {
    let events = decide_on(back_up_at(0.62));
    let shift = events
        .iter()
        .find_map(|e| match e {
            TaskEvent::Relocating { flip, shift_m } => {
                assert_eq!(flip.phase, "leverage_rotation");
                Some(*shift_m)
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("no relocation: {events:?}"));
    // Far enough to bring the flip within reach (0.62 is out, 0.42 in), not past the limit.
    assert!((0.03..=0.15).contains(&shift), "{shift}");
    assert!(
        events.contains(&TaskEvent::Primitive("pick_place")),
        "{events:?}"
    );
}

#[test]
fn a_task_flips_a_back_up_part_in_reach_where_it_lies() {
    let events = decide_on(back_up_at(0.42));
    assert!(
        events.contains(&TaskEvent::Primitive("pivot_flip")),
        "{events:?}"
    );
    assert!(!events
        .iter()
        .any(|e| matches!(e, TaskEvent::Relocating { .. })));
}

#[test]
fn after_a_place_only_a_unanimous_look_overturns_the_face_set_down() {
    let front = AnchorObservation {
        class: Face::Front,
        ..back_up_at(0.45)
    };
    let back = back_up_at(0.45);
    // No expectation: the majority.
    assert_eq!(vote(&[back, back, front], None), Face::Back);
    assert_eq!(vote(&[front, front, back], None), Face::Front);
    // Placed front up: one front read keeps it front up; three back reads overturn it.
    assert_eq!(vote(&[back, back, front], Some(Face::Front)), Face::Front);
    assert_eq!(vote(&[back, back, back], Some(Face::Front)), Face::Back);
    // Moved back up (a relocation before a flip): the same the other way.
    assert_eq!(vote(&[front, front, back], Some(Face::Back)), Face::Back);
    assert_eq!(vote(&[front, front, front], Some(Face::Back)), Face::Front);
}
#[test]
fn a_part_too_far_to_flip_even_when_moved_ends_the_task_before_anything_moves() {
    let events = decide_on(back_up_at(0.75));
    assert!(
        matches!(
            events.last(),
            Some(TaskEvent::Failed(agile_edge::agent::TaskFault::Unreachable(u))) if u.phase == "leverage_rotation"
        ),
        "{events:?}"
    );
    assert!(!events.iter().any(|e| matches!(e, TaskEvent::Primitive(_))));
}
