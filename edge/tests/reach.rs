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
use agile_vision::camera::MountedCamera;
use nalgebra::{Point3, Vector3};

#[allow(dead_code)] // the reach tests look only at back-up parts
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
    decide_with(obs, None)
}

/// [`decide_on`] by a task that knows the camera's calibration when `view` is given.
fn decide_with(obs: AnchorObservation, view: Option<MountedCamera>) -> Vec<TaskEvent> {
    let cfg = EdgeConfig::default();
    let g = gate();
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let arm = GatedArm::new(&g, q0, PERIOD_S);
    let mut task = Task::new(&cfg.primitives, &cfg.task, 0);
    if let Some(cam) = view {
        task = task.with_view(cam);
    }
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
    // Toward the base (the part lies on the x axis), far enough to bring the flip within reach
    // (0.62 is out, 0.42 in), not past the limit.
    assert!(shift[0] < 0.0 && shift[1].abs() < 1e-9, "{shift:?}");
    let d = shift[0].hypot(shift[1]);
    assert!((0.03..=0.15).contains(&d), "{d}");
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

/// A part back up near the camera's +y border (the simulated cell sees the table to y ≈ ±0.27 m)
/// whose rim faces the goal: the flip turns it over its far edge, toward the border.
fn back_up_near_the_border() -> AnchorObservation {
    AnchorObservation {
        class: Face::Back,
        anchor: Point3::new(0.42, 0.12, 0.01),
        centroid: Point3::new(0.42, 0.17, 0.01),
        yaw_rad: std::f64::consts::FRAC_PI_2,
        elongation: 2.0,
        tangent: Some(Vector3::x()),
        normal: Vector3::z(),
        pivot: Some(Point3::new(0.42, 0.22, 0.0)),
        grip_mid: None,
    }
}

#[test]
fn the_flip_lands_the_part_mirrored_across_its_pivot_line() {
    let cfg = EdgeConfig::default();
    let Primitive::PivotFlip(plan) =
        anchor(&back_up_at(0.42), cfg.primitives.pre_tilt_deg.to_radians()).unwrap()
    else {
        panic!("back up must pivot");
    };
    // Centroid 5 cm before the pivot lands 5 cm past it; the rim, 10 cm before, 10 cm past.
    let [c, r] = plan.landing();
    assert!((c - Point3::new(0.52, 0.0, 0.01)).norm() < 1e-12, "{c}");
    assert!((r - Point3::new(0.57, 0.0, 0.01)).norm() < 1e-12, "{r}");
}

#[test]
fn a_flip_that_would_land_the_part_out_of_view_moves_it_into_view_first() {
    let obs = back_up_near_the_border();
    // Blind to the camera, the task flips it where it lies: the arm can reach it.
    let blind = decide_with(obs, None);
    assert!(
        blind.contains(&TaskEvent::Primitive("pivot_flip")),
        "{blind:?}"
    );
    // Knowing the camera, it moves the part first, far enough that the landed rim (now at
    // y = 0.32 m) comes inside the view.
    let cam = agile_sim::scene::cell_camera();
    let events = decide_with(obs, Some(cam));
    let shift = events
        .iter()
        .find_map(|e| match e {
            TaskEvent::Relocating { flip, shift_m } => {
                assert_eq!(flip.why, "out_of_view", "{flip}");
                Some(*shift_m)
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("no relocation: {events:?}"));
    assert!(shift[1] < -0.06, "{shift:?}");
    assert!(
        events.contains(&TaskEvent::Primitive("pick_place")),
        "{events:?}"
    );
    // And the flip from there lands the whole part where the camera sees it.
    let d = Vector3::new(shift[0], shift[1], 0.0);
    let Primitive::PivotFlip(plan) = anchor(&obs, 0.3).unwrap() else {
        panic!("back up must pivot");
    };
    for p in plan.shifted(d).landing() {
        assert!(cam.sees(&p, 12.0), "{p} out of view");
    }
}

#[test]
fn an_approach_retargeted_out_of_reach_is_given_up_before_the_grasp() {
    let held = retarget_out_of_reach(&mut agile_edge::agent::plan::InlinePlanner::default());
    // Planned in the cycle: the answer is there in the tick that asks, and the arm never holds.
    assert_eq!(held, 0);
}

#[test]
fn a_planning_thread_gives_the_rest_check_the_same_verdict() {
    let g = gate();
    let mut planner = agile_edge::agent::plan::ThreadPlanner::spawn(g, PERIOD_S).unwrap();
    // The same verdict as in the cycle, whenever the answer comes.
    retarget_out_of_reach(&mut planner);
}

/// A flip whose approach follows the part out of the arm's reach, its rest checked by
/// `planner`: asserts that it is given up before the grasp; returns the ticks the task commanded
/// nothing between its first command and the replanning (the arm holding for the check).
fn retarget_out_of_reach(planner: &mut dyn agile_edge::agent::plan::Planner) -> usize {
    use agile_edge::agent::perception_stream::Observation;
    use agile_edge::primitives::GripperReading;
    let cfg = EdgeConfig::default();
    let g = gate();
    // The farthest part position (1 mm steps) at which the flip is in reach.
    let mut x = 0.42;
    while flip_at(x + 0.001, &cfg, &g).is_ok() {
        x += 0.001;
        assert!(x < 0.62, "no reach limit found");
    }
    let moved = x + 0.015;
    assert!(flip_at(moved, &cfg, &g).is_err());
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let arm = GatedArm::new(&g, q0, PERIOD_S);
    let mut task = Task::new(&cfg.primitives, &cfg.task, 0);
    let mut events = Vec::new();
    for i in 1..=3u64 {
        look_tick(
            &mut task,
            i,
            back_up_at(x),
            &tcp,
            PERIOD_S,
            &arm,
            &mut |e| events.push(e),
        );
    }
    assert!(
        events.contains(&TaskEvent::Primitive("pivot_flip")),
        "{events:?}"
    );
    // From now on every frame shows the part 15 mm farther out: the approach follows it (within
    // its re-target gate), and once it ends the rest of the flip is out of reach.
    let open = GripperReading {
        width_mm: 85.0,
        object: false,
    };
    let mut at = tcp;
    let start_ns = 400_000_000u64;
    let mut held = 0;
    for k in 0..5_000u64 {
        let now = start_ns + k * 20_000_000;
        let o = Observation {
            seq: 10 + k,
            capture_ns: now,
            anchor: Some(back_up_at(moved)),
        };
        if let Some(c) = task.step(
            now,
            PERIOD_S,
            &at,
            &at,
            open,
            [0.0; 3],
            Some(&o),
            Some(now),
            300_000_000,
            &arm,
            planner,
            &mut |e| events.push(e),
        ) {
            at = c.tcp;
        } else {
            // Holding for the planning thread's answer: give it time (5 s at most in all).
            held += 1;
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        if events
            .iter()
            .any(|e| matches!(e, TaskEvent::Replanning { .. }))
            || task.phase().is_some_and(|(_, p)| p == "pivoting_grasp")
        {
            break;
        }
    }
    let rest = events
        .iter()
        .find_map(|e| match e {
            TaskEvent::Replanning { rest } => Some(*rest),
            _ => None,
        })
        .unwrap_or_else(|| {
            panic!(
                "no replanning: {:?}",
                &events[events.len().saturating_sub(4)..]
            )
        });
    assert_eq!(rest.phase, "leverage_rotation", "{rest}");
    // Looking again, not descending onto the part.
    assert_eq!(task.phase(), None);
    assert!(task.outcome().is_none());
    held
}
