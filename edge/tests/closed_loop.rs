//! Closed-loop episodes in virtual time: the real ONNX model on rendered frames, both streams,
//! the simulated arm, gripper and contact model, judged by the fixed criteria.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::agent::{TaskEvent, TaskFault};
use agile_edge::harness::virtual_time::{run_episode, Episode, EpisodeReport};
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, FlipSupport};
use agile_shared::Face;
use agile_sim::catalog::{did127, DID127_SEED};
use agile_sim::judge::Outcome;
use agile_sim::pose::PartPose;
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer};
use agile_sim::workpiece::Workpiece;
use std::path::Path;
use std::sync::Arc;

fn catalog_part(name: &str) -> Workpiece {
    did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.part.name() == name)
        .unwrap()
        .part
}

fn episode(part_name: &str, pose: PartPose, cfg: &EdgeConfig) -> EpisodeReport {
    run(&catalog_part(part_name), pose, cfg)
}

/// A part of the outside-the-generator catalog, configs/parts/real.
fn real_part(file: &str) -> Workpiece {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/parts/real");
    Workpiece::load(&dir.join(file)).unwrap()
}

fn assert_outcome(r: &EpisodeReport, expected: Outcome) {
    assert_eq!(
        r.verdict.outcome, expected,
        "{} (agent: {:?})",
        r.verdict.reason, r.agent
    );
}

fn phases_of(r: &EpisodeReport) -> Vec<(&'static str, &'static str)> {
    r.events
        .iter()
        .filter_map(|(_, e)| match e {
            TaskEvent::Phase { primitive, phase } => Some((*primitive, *phase)),
            _ => None,
        })
        .collect()
}

/// A front-up easy part Primitive I places.
const FRONT_UP: PartPose = PartPose {
    x_m: 0.363,
    y_m: -0.033,
    yaw_rad: 2.39,
    face: Face::Front,
};

/// A back-up easy part the pivot flip turns over (found with the episodes example, seed 2).
const BACK_UP: PartPose = PartPose {
    x_m: 0.415,
    y_m: -0.022,
    yaw_rad: 0.89,
    face: Face::Back,
};

fn run(part: &Workpiece, pose: PartPose, cfg: &EdgeConfig) -> EpisodeReport {
    run_to_yaw(part, pose, cfg, None)
}

fn run_to_yaw(
    part: &Workpiece,
    pose: PartPose,
    cfg: &EdgeConfig,
    goal_yaw_rad: Option<f64>,
) -> EpisodeReport {
    let model_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx");
    let model = AnchorModel::load(&model_path, SessionSettings::default()).unwrap();
    let mut stage = PerceptionStage::new(Perception::configured(
        model,
        cell_camera(),
        &cfg.perception,
    ));
    run_episode(
        &Episode {
            cfg,
            part,
            pose,
            look: Look::default(),
            seed: 5,
            goal_yaw_rad,
        },
        &mut stage,
        &Arc::new(cell_renderer()),
    )
}

#[test]
fn a_front_up_easy_part_is_picked_and_placed_on_the_goal() {
    let cfg = EdgeConfig::default();
    let r = episode("did-032", FRONT_UP, &cfg);
    assert_outcome(&r, Outcome::Success);
    assert_eq!(r.agent, Some(Ok(())));
    assert_eq!(r.primitives, 1);
    let fp = r.log.final_pose.unwrap();
    assert!((fp.x_m - 0.45).hypot(fp.y_m) < 0.010);
    // Every phase of Primitive I ran, in order.
    let phases: Vec<&str> = phases_of(&r).iter().map(|p| p.1).collect();
    assert_eq!(
        phases,
        ["approach", "descend", "grasp", "lift", "transfer", "lower", "release", "retreat"]
    );
    assert_eq!(r.deadline_misses, 0);
    assert_eq!(r.sync_rejected, 0);
    assert!(
        r.frames > 20,
        "perception ran at 10 Hz: {} frames",
        r.frames
    );
}

/// The camera's clock runs `ms` ahead of the agent's.
fn camera_ahead(ms: f64) -> EdgeConfig {
    let mut cfg = EdgeConfig::default();
    cfg.backend.sim_camera_clock_offset_ms = ms;
    cfg
}

#[test]
fn frames_stamped_past_eps_sync_are_rejected_and_the_task_holds_instead_of_acting() {
    // 50 ms ahead: no state lies within ε_sync (10 ms) of any frame's stamp.
    let r = episode("did-032", FRONT_UP, &camera_ahead(50.0));
    assert!(r.frames >= 20, "{} frames", r.frames);
    assert_eq!(
        r.sync_rejected, r.frames,
        "every frame rejected and counted"
    );
    // Nothing was acted on: no primitive, the arm held at home, the part where it lay.
    assert_eq!(r.primitives, 0);
    assert_eq!(r.agent, Some(Err(TaskFault::PartNotFound)));
    let first = r.states[0].tcp_m;
    let moved = r
        .states
        .iter()
        .map(|s| s.tcp_m)
        .map(|p| {
            (0..3)
                .map(|i| (p[i] - first[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    assert!(moved < 1e-3, "the TCP moved {moved} m");
    let fp = r.log.final_pose.unwrap();
    assert!((fp.x_m - FRONT_UP.x_m).hypot(fp.y_m - FRONT_UP.y_m) < 1e-3);
}

#[test]
fn frames_stamped_within_eps_sync_are_paired_and_acted_on() {
    // 5 ms ahead, plus the camera's 3 ms phase: 8 ms from the state before, inside 10 ms.
    let r = episode("did-032", FRONT_UP, &camera_ahead(5.0));
    assert_eq!(r.sync_rejected, 0);
    assert_outcome(&r, Outcome::Success);
}

#[test]
fn the_synchronous_mode_misses_deadlines_when_inference_is_slower_than_a_period() {
    let mut cfg = EdgeConfig::default();
    cfg.control.synchronous = true;
    cfg.perception.virtual_latency_ms = Some(45.0);
    let r = episode("did-032", FRONT_UP, &cfg);
    // Each 45 ms inference in the loop swallows two 20 ms deadlines.
    assert!(
        r.deadline_misses >= 2 * (r.frames - 1),
        "{} misses, {} frames",
        r.deadline_misses,
        r.frames
    );
}

#[test]
fn a_back_up_easy_part_is_flipped_by_the_pivot_then_placed() {
    let cfg = EdgeConfig::default();
    let r = episode("did-032", BACK_UP, &cfg);
    assert_outcome(&r, Outcome::Success);
    assert_eq!(r.agent, Some(Ok(())));
    // Primitive II's phases in order, then Primitive I's.
    let phases = phases_of(&r);
    let pivot: Vec<&str> = phases
        .iter()
        .take_while(|p| p.0 == "pivot_flip")
        .map(|p| p.1)
        .collect();
    assert_eq!(
        pivot,
        [
            "tangential_approach",
            "tangential_descend",
            "pivoting_grasp",
            "leverage_rotation",
            "release",
            "retract",
            "clear"
        ]
    );
    assert_eq!(phases[pivot.len()], ("pick_place", "approach"));
    assert_eq!(r.primitives, 2);
    // The pivot held its contact: it slid less than the judge's tolerance.
    assert!(
        r.log.max_pivot_slide_m < agile_sim::judge::CRITERIA.pivot_slide_tol_m,
        "{} m",
        r.log.max_pivot_slide_m
    );
}

#[test]
fn a_pivot_on_a_slippery_table_is_judged_slip_not_success() {
    // The same part, pose and frames, with table friction far below what the pivot needs: the
    // camera cannot see friction, so the agent runs the same plan and the judge must catch it.
    let mut def = catalog_part("did-032").def.clone();
    def.friction_table = 0.05;
    let slippery = Workpiece::new(def).unwrap();
    let r = run(&slippery, BACK_UP, &EdgeConfig::default());
    assert_outcome(&r, Outcome::Slip);
}

/// The cell's calibration puts the table 5 mm lower than it is: every descent plans 5 mm into
/// it.
fn table_5mm_higher_than_calibrated(guarded: bool) -> EdgeConfig {
    let mut cfg = EdgeConfig::default();
    cfg.primitives.table_z_m = -0.005;
    cfg.primitives.guard_contact = guarded;
    cfg
}

fn contacts_of(r: &EpisodeReport) -> Vec<(&'static str, &'static str, f64)> {
    r.events
        .iter()
        .filter_map(|(_, e)| match e {
            TaskEvent::Contact { primitive, contact } => {
                Some((*primitive, contact.phase, contact.table_offset_m))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn an_open_loop_descent_presses_into_a_table_higher_than_calibrated() {
    let r = episode(
        "did-032",
        FRONT_UP,
        &table_5mm_higher_than_calibrated(false),
    );
    assert_outcome(&r, Outcome::Collision);
    assert!(contacts_of(&r).is_empty());
}

#[test]
fn a_guarded_pick_and_place_meets_a_table_higher_than_calibrated_and_succeeds() {
    let r = episode("did-032", FRONT_UP, &table_5mm_higher_than_calibrated(true));
    assert_outcome(&r, Outcome::Success);
    assert_eq!(r.agent, Some(Ok(())));
    // The descent met the table about 5 mm above the plan; knowing it, the place did not.
    let contacts = contacts_of(&r);
    assert_eq!(contacts.len(), 1, "{contacts:?}");
    let (primitive, phase, offset_m) = contacts[0];
    assert_eq!((primitive, phase), ("pick_place", "descend"));
    assert!((offset_m - 0.005).abs() < 0.0015, "{offset_m} m");
    // The pads touched the table, never pressed into it past the judge's tolerance.
    assert!(
        r.log.min_finger_clearance_m > -0.001,
        "{} m",
        r.log.min_finger_clearance_m
    );
}

#[test]
fn a_guarded_pivot_flip_meets_a_table_higher_than_calibrated_and_succeeds() {
    let r = episode("did-032", BACK_UP, &table_5mm_higher_than_calibrated(true));
    assert_outcome(&r, Outcome::Success);
    // The flip's descent met the table; the pick-and-place after it planned to that table.
    let contacts = contacts_of(&r);
    assert_eq!(contacts.len(), 1, "{contacts:?}");
    assert_eq!(contacts[0].0, "pivot_flip");
    assert_eq!(contacts[0].1, "tangential_descend");
    assert!((contacts[0].2 - 0.005).abs() < 0.0015, "{contacts:?}");
    assert!(
        r.log.max_part_penetration_m < 0.001,
        "{} m",
        r.log.max_part_penetration_m
    );
}

#[test]
fn guarded_descents_on_a_calibrated_table_meet_nothing() {
    let r = episode("did-032", BACK_UP, &EdgeConfig::default());
    assert_outcome(&r, Outcome::Success);
    assert!(contacts_of(&r).is_empty(), "{:?}", contacts_of(&r));
}

/// The largest wrist torque over the first quarter of the flip's turn (N·m), where the table
/// still carries a pivoting part (past about 30° the pivot's 2 mm margin lifts its edge clear).
fn early_turn_wrist_torque_nm(r: &EpisodeReport) -> f64 {
    let profile = agile_edge::harness::metrics::turn_torque_profile(r, 41);
    assert_eq!(profile.len(), 41, "one flip, sampled through its turn");
    profile
        .iter()
        .filter(|p| p[0] <= 0.25)
        .map(|p| p[1])
        .fold(0.0, f64::max)
}

#[test]
fn a_flip_in_the_air_lifts_turns_and_sets_down_and_loads_the_wrist_more_than_the_pivot() {
    let mut cfg = EdgeConfig::default();
    cfg.primitives.flip_support = FlipSupport::Air;
    let air = episode("did-032", BACK_UP, &cfg);
    let phases = phases_of(&air);
    let direct: Vec<&str> = phases
        .iter()
        .take_while(|p| p.0 == "direct_flip")
        .map(|p| p.1)
        .collect();
    assert_eq!(
        direct,
        [
            "tangential_approach",
            "tangential_descend",
            "pivoting_grasp",
            "lift",
            "aerial_rotation",
            "set_down",
            "release",
            "retract",
            "clear"
        ]
    );
    // A light part held at its rim survives the turn. While the pivot's table still carries
    // the part, the wrist carries over twice as much in the air, on the same part, pose and
    // frames (0.17 against 0.05 N·m when this was written).
    assert_outcome(&air, Outcome::Success);
    let table = episode("did-032", BACK_UP, &EdgeConfig::default());
    let t_air = early_turn_wrist_torque_nm(&air);
    let t_table = early_turn_wrist_torque_nm(&table);
    assert!(
        t_air > 2.0 * t_table,
        "air {t_air} N·m, table {t_table} N·m"
    );
}

/// The world yaw of the part's major axis where it rests (rad, modulo π).
fn final_major_yaw(r: &EpisodeReport, part: &Workpiece) -> f64 {
    r.log.final_pose.unwrap().yaw_rad + part.principal_axis().0
}

#[test]
fn a_goal_yaw_turns_the_part_on_its_way_and_the_judge_checks_it() {
    let part = catalog_part("did-032");
    let (_, elongation) = part.principal_axis();
    assert!(elongation >= agile_sim::judge::CRITERIA.yaw_min_elongation);
    let cfg = EdgeConfig::default();
    use agile_edge::primitives::pick_place::half_turn_wrapped;
    // Without a goal yaw the part keeps the yaw it was picked at; ask for 70° from that.
    let any = run_to_yaw(&part, FRONT_UP, &cfg, None);
    let goal = half_turn_wrapped(final_major_yaw(&any, &part) + 70f64.to_radians());
    for (pose, primitives) in [(FRONT_UP, 1), (BACK_UP, 2)] {
        let r = run_to_yaw(&part, pose, &cfg, Some(goal));
        // Judged with the yaw (the episode's goal carries it), and within 10° of it.
        let judged = agile_edge::harness::virtual_time::goal(&cfg, &part, Some(goal));
        assert!(judged.yaw_rad.is_some());
        assert_outcome(&r, Outcome::Success);
        assert_eq!(r.primitives, primitives);
        let err = half_turn_wrapped(final_major_yaw(&r, &part) - goal);
        assert!(err.abs() < 5f64.to_radians(), "{:.1}°", err.to_degrees());
    }
}

#[test]
fn a_part_the_pivot_slides_on_is_turned_in_the_air_when_the_flip_is_chosen_by_its_friction() {
    // A phone (glass, part–table friction 0.3): the pivot asks more of the table than that.
    let part = real_part("iphone-13.toml");
    let pivot = run(&part, BACK_UP, &EdgeConfig::default());
    assert_outcome(&pivot, Outcome::Slip);
    let mut cfg = EdgeConfig::default();
    cfg.primitives.flip_support = FlipSupport::Choose;
    let chosen = run(&part, BACK_UP, &cfg);
    assert_outcome(&chosen, Outcome::Success);
    let choices: Vec<(&str, f64)> = chosen
        .events
        .iter()
        .filter_map(|(_, e)| match e {
            TaskEvent::FlipChosen { flip, demand, .. } => Some((*flip, *demand)),
            _ => None,
        })
        .collect();
    // Chosen again after a move that brought the flip into reach, the same way.
    assert!(
        !choices.is_empty()
            && choices
                .iter()
                .all(|c| c.0 == "direct_flip" && c.1 > cfg.primitives.table_friction),
        "{choices:?}"
    );
    let flips: Vec<&str> = chosen
        .events
        .iter()
        .filter_map(|(_, e)| match e {
            TaskEvent::Primitive(p) if p.ends_with("_flip") => Some(*p),
            _ => None,
        })
        .collect();
    assert_eq!(flips, ["direct_flip"]);
}
