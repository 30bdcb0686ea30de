//! Quasi-static pivot model against closed-form cases, and pivot vs aerial flips.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::Face;
use agile_sim::contact::{rotate, sample, topple_over_pivot, PivotFailure, PivotSetup, Support};
use agile_sim::pose::PartPose;
use agile_sim::workpiece::Workpiece;
use agile_sim::G_M_S2;

/// A thin uniform plate gripped at one end: COM halfway to the pivot.
fn thin_plate(mu_table: f64, mass_kg: f64) -> PivotSetup {
    PivotSetup {
        mass_kg,
        lever_m: 0.10,
        com_m: [0.05, 1e-5],
        grasp_height_m: 1e-5,
        thickness_m: 2e-5,
        mu_table,
        mu_finger: 0.8,
        grip_force_n: 100.0,
        pad_radius_m: 0.011,
        tcp_offset_m: 0.174,
        pre_tilt_rad: 20f64.to_radians(),
        wrist_limit_nm: 28.0,
    }
}

#[test]
fn thin_plate_needs_friction_of_one_over_two_root_two() {
    // Grasp force ≈ m·g·cosθ/2 ⊥ the plate, so |f|/N = sinθ cosθ / (2 − cos²θ), whose maximum is
    // 1/(2√2) = 0.3536 at tanθ = 1/√2. The pads' torsion takes a share M_max²/D² ≈ 0.5 % of the
    // moment, so the force share is k = (F_max·L)²/D² and |f|/N = k·s·c / (2 − k·c²).
    let s = thin_plate(1.0, 0.2);
    let (fl, m) = (
        s.grasp_force_limit_n() * s.lever_m,
        s.grasp_moment_limit_nm(),
    );
    let k = fl * fl / (fl * fl + m * m);
    let th = (1.0f64 / 2f64.sqrt()).atan();
    let expect = k * th.sin() * th.cos() / (2.0 - k * th.cos().powi(2));
    let r = rotate(&s, Support::Table, 80f64.to_radians(), 801);
    assert!(
        (r.max_friction_use - expect).abs() < 2e-4,
        "{} vs {expect}",
        r.max_friction_use
    );
    assert!((r.max_friction_use - 0.353_553).abs() < 0.005);
    let at = r
        .samples
        .iter()
        .max_by(|a, b| a.friction_use.total_cmp(&b.friction_use))
        .unwrap()
        .theta_rad;
    assert!((at - (1.0f64 / 2f64.sqrt()).atan()).abs() < 0.01, "{at}");
    let flat = sample(&s, Support::Table, 0.0);
    let half = 0.2 * G_M_S2 / 2.0;
    assert!(
        (flat.grasp_force_n - k * half).abs() < 1e-6,
        "grasp lifts (k times) half the weight"
    );
    assert!(
        (flat.normal_n - (2.0 - k) * half).abs() < 1e-6,
        "the table carries the rest"
    );
}

#[test]
fn pivot_slips_when_friction_below_its_requirement() {
    let slips = rotate(
        &thin_plate(0.34, 0.2),
        Support::Table,
        80f64.to_radians(),
        401,
    );
    assert!(
        matches!(slips.failure, Some(PivotFailure::TableSlip { .. })),
        "{:?}",
        slips.failure
    );
    let holds = rotate(
        &thin_plate(0.37, 0.2),
        Support::Table,
        80f64.to_radians(),
        401,
    );
    assert!(holds.feasible(), "{:?}", holds.failure);
}

#[test]
fn heavy_part_flips_on_the_table_but_turns_in_the_fingers_in_the_air() {
    // 3 kg: aerial needs m·g·(L − x_c) = 1.47 N·m of torsion, the pads hold 1.17 N·m.
    let s = thin_plate(0.6, 3.0);
    let end = s.balance_angle_rad() + 10f64.to_radians();
    let pivot = rotate(&s, Support::Table, end, 201);
    let aerial = rotate(&s, Support::Aerial, end, 201);
    assert!(pivot.feasible(), "{:?}", pivot.failure);
    assert!(
        matches!(aerial.failure, Some(PivotFailure::GraspSlip { .. })),
        "{:?}",
        aerial.failure
    );
    assert!(pivot.max_grasp_load < 0.2 * aerial.max_grasp_load);
    let m_air = sample(&s, Support::Aerial, 0.0).grasp_moment_nm.abs();
    assert!((m_air - 3.0 * G_M_S2 * 0.05).abs() < 1e-6);
}

#[test]
fn wrist_overload_is_reported() {
    let mut s = thin_plate(0.6, 2.0);
    s.wrist_limit_nm = 1.0;
    let r = rotate(&s, Support::Aerial, 1.0, 51);
    assert!(
        matches!(r.failure, Some(PivotFailure::TorqueOverload { .. })),
        "{:?}",
        r.failure
    );
}

#[test]
fn balance_angle_of_a_thin_part_is_near_vertical() {
    let s = thin_plate(0.6, 0.2);
    assert!((s.balance_angle_rad().to_degrees() - 90.0).abs() < 0.1);
    // Past balance, gravity helps: the grasp holds back instead of lifting.
    let past = sample(&s, Support::Table, 100f64.to_radians());
    let before = sample(&s, Support::Table, 60f64.to_radians());
    assert!(past.grasp_moment_nm.signum() != before.grasp_moment_nm.signum());
}

fn plate_part() -> Workpiece {
    Workpiece::from_toml(
        r#"
name = "p"
family = "battery"
outline_mm = [[-25, -15], [25, -15], [25, 15], [-25, 15]]
thickness_mm = 5.0
mass_kg = 0.05
com_offset_mm = [10.0, 0.0]
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [1, 2, 3]
back_rgb = [1, 2, 3]
side_rgb = [1, 2, 3]
"#,
        "p",
    )
    .unwrap()
}

#[test]
fn setup_from_a_part_measures_lever_and_com_along_the_flip_line() {
    let part = plate_part();
    // Vertex 0 is (−25, −15): the pivot line runs toward (25, 15), e = (25, 15)/29.155.
    let s = PivotSetup::for_part(&part, 0, 100.0, 0.3);
    let l = 25f64.hypot(15.0);
    assert!((s.lever_m - 2.0 * l / 1000.0).abs() < 1e-12);
    // COM offset (10, 0) sits 10·25/29.155 mm closer to B.
    let expect = (l - 10.0 * 25.0 / l) / 1000.0;
    assert!(
        (s.com_m[0] - expect).abs() < 1e-12,
        "{} vs {expect}",
        s.com_m[0]
    );
    assert!((s.com_m[1] - 0.0025).abs() < 1e-12);
}

#[test]
fn toppling_turns_the_part_over_beyond_its_pivot() {
    let part = plate_part();
    let pose = PartPose {
        x_m: 0.45,
        y_m: 0.0,
        yaw_rad: 0.4,
        face: Face::Back,
    };
    let rim = 0;
    let after = topple_over_pivot(&pose, &part, rim);
    assert_eq!(after.face, Face::Front);
    let moved = (after.x_m - pose.x_m).hypot(after.y_m - pose.y_m);
    // Centroid-to-pivot 29.155 mm, twice, plus the 5 mm thickness.
    assert!(
        (moved - (2.0 * 25f64.hypot(15.0) + 5.0) / 1000.0).abs() < 1e-9,
        "{moved}"
    );
    let a = pose.top_point_world(part.def.outline_mm[rim], part.thickness_m());
    let away =
        (after.x_m - pose.x_m) * (pose.x_m - a.x) + (after.y_m - pose.y_m) * (pose.y_m - a.y);
    assert!(away > 0.0, "moves away from the grasped rim");
    // Toppled twice about the same physical edge comes back to the original face.
    assert_eq!(topple_over_pivot(&after, &part, rim).face, Face::Back);
}
