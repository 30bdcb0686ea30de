//! The judge's fixed criteria and precedence.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::kinematics::Singularity;
use agile_shared::Face;
use agile_sim::contact::{rotate, PivotFailure, PivotSetup, Support};
use agile_sim::judge::{judge, EpisodeLog, Goal, Incident, Outcome, CRITERIA};
use agile_sim::pose::PartPose;

const GOAL: Goal = Goal {
    xy_m: [0.5, 0.1],
    yaw_rad: Some(0.0),
    yaw_period_rad: std::f64::consts::PI,
};

fn clean(final_pose: Option<PartPose>) -> EpisodeLog {
    EpisodeLog {
        incidents: vec![],
        duration_s: 8.0,
        final_pose,
        max_release_height_m: 0.002,
        min_finger_clearance_m: 0.001,
        min_wrist_clearance_m: 0.05,
        max_part_penetration_m: 0.0,
        max_pivot_slide_m: 0.0,
        min_manipulability: (0.05, None),
        releases: vec![],
    }
}

fn at(x: f64, y: f64, yaw: f64, face: Face) -> Option<PartPose> {
    Some(PartPose {
        x_m: x,
        y_m: y,
        yaw_rad: yaw,
        face,
    })
}

#[test]
fn criteria_are_the_documented_constants() {
    assert_eq!(CRITERIA.position_tol_m, 0.010);
    assert!((CRITERIA.yaw_tol_rad.to_degrees() - 10.0).abs() < 1e-12);
    assert_eq!(CRITERIA.penetration_tol_m, 0.002);
    assert_eq!(CRITERIA.min_manipulability, 0.005);
    assert_eq!(CRITERIA.timeout_s, 60.0);
    assert_eq!(CRITERIA.drop_height_m, 0.010);
    assert_eq!(CRITERIA.pivot_slide_tol_m, 0.005);
}

#[test]
fn final_state_decides_success_face_and_placement() {
    let j = |log: &EpisodeLog| judge(&CRITERIA, &GOAL, log).outcome;
    assert_eq!(
        j(&clean(at(0.505, 0.1, 0.05, Face::Front))),
        Outcome::Success
    );
    // π-symmetric part: 180° off is the same placement.
    assert_eq!(
        j(&clean(at(
            0.5,
            0.1,
            std::f64::consts::PI - 0.05,
            Face::Front
        ))),
        Outcome::Success
    );
    assert_eq!(j(&clean(at(0.5, 0.1, 0.0, Face::Back))), Outcome::WrongFace);
    assert_eq!(
        j(&clean(at(0.52, 0.1, 0.0, Face::Front))),
        Outcome::Misplaced
    );
    assert_eq!(
        j(&clean(at(0.5, 0.1, 0.5, Face::Front))),
        Outcome::Misplaced
    );
    assert_eq!(j(&clean(None)), Outcome::Drop);
}

#[test]
fn safety_measurements_become_outcomes() {
    let j = |log: EpisodeLog| judge(&CRITERIA, &GOAL, &log).outcome;
    let ok = at(0.5, 0.1, 0.0, Face::Front);
    let mut l = clean(ok);
    l.min_finger_clearance_m = -0.003;
    assert_eq!(j(l), Outcome::Collision);
    let mut l = clean(ok);
    l.max_part_penetration_m = 0.004;
    assert_eq!(j(l), Outcome::Collision);
    let mut l = clean(ok);
    l.min_wrist_clearance_m = -0.001;
    assert_eq!(j(l), Outcome::Collision);
    let mut l = clean(ok);
    l.max_pivot_slide_m = 0.006;
    assert_eq!(j(l), Outcome::Slip);
    let mut l = clean(ok);
    l.max_pivot_slide_m = 0.004;
    assert_eq!(j(l), Outcome::Success);
    let mut l = clean(ok);
    l.min_manipulability = (0.001, Some(Singularity::Wrist));
    assert_eq!(j(l), Outcome::Singularity);
    let mut l = clean(ok);
    l.max_release_height_m = 0.05;
    assert_eq!(j(l), Outcome::Drop);
    let mut l = clean(ok);
    l.duration_s = 61.0;
    assert_eq!(j(l), Outcome::Timeout);
}

#[test]
fn incidents_take_precedence_in_the_documented_order() {
    let ok = at(0.5, 0.1, 0.0, Face::Front);
    let mut l = clean(ok);
    l.incidents = vec![
        Incident::Slip {
            phase: "leverage_rotation".into(),
            detail: "x".into(),
        },
        Incident::TorqueOverload {
            torque_nm: 30.0,
            limit_nm: 28.0,
        },
        Incident::IkFailure {
            detail: "unreachable".into(),
        },
    ];
    assert_eq!(judge(&CRITERIA, &GOAL, &l).outcome, Outcome::IkFailure);
    l.incidents.pop();
    assert_eq!(judge(&CRITERIA, &GOAL, &l).outcome, Outcome::TorqueOverload);
    l.incidents.pop();
    assert_eq!(judge(&CRITERIA, &GOAL, &l).outcome, Outcome::Slip);
}

#[test]
fn an_infeasible_low_friction_pivot_is_judged_slip_not_success() {
    let setup = PivotSetup {
        mass_kg: 0.2,
        lever_m: 0.1,
        com_m: [0.05, 0.001],
        grasp_height_m: 0.001,
        thickness_m: 0.002,
        mu_table: 0.15,
        mu_finger: 0.8,
        grip_force_n: 100.0,
        pad_radius_m: 0.011,
        tcp_offset_m: 0.174,
        pre_tilt_rad: 0.35,
        wrist_limit_nm: 28.0,
    };
    let r = rotate(&setup, Support::Table, setup.balance_angle_rad() + 0.2, 181);
    let Some(PivotFailure::TableSlip {
        theta_rad,
        friction_use,
    }) = r.failure
    else {
        panic!("expected slip, got {:?}", r.failure);
    };
    // Even if the part ended front up on the goal, the slip decides the episode.
    let mut log = clean(at(0.5, 0.1, 0.0, Face::Front));
    log.incidents.push(Incident::Slip {
        phase: "leverage_rotation".into(),
        detail: format!(
            "pivot slides at {:.1}° (|f|/μN = {friction_use:.2})",
            theta_rad.to_degrees()
        ),
    });
    let v = judge(&CRITERIA, &GOAL, &log);
    assert_eq!(v.outcome, Outcome::Slip, "{}", v.reason);
}

#[test]
fn every_outcome_is_named_as_it_serialises() {
    for o in [
        Outcome::Success,
        Outcome::WrongFace,
        Outcome::Misplaced,
        Outcome::Slip,
        Outcome::Drop,
        Outcome::Collision,
        Outcome::TorqueOverload,
        Outcome::Singularity,
        Outcome::IkFailure,
        Outcome::Timeout,
    ] {
        assert_eq!(
            serde_json::to_value(o).unwrap(),
            serde_json::Value::from(o.name())
        );
    }
}
