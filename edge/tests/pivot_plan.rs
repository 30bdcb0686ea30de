//! Primitive II's geometry: where the tilted pads pinch, and how far the leverage rotation turns.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::anchoring::{anchor, AnchorObservation, Primitive};
use agile_edge::primitives::pivot_flip::{MAX_RELEASE_TILT_DEG, NARROW_WINDOW_BALANCE_DEG};
use agile_edge::primitives::PivotFlip;
use agile_shared::config::PrimitivesConfig;
use agile_shared::tool::{PAD_HALF_LENGTH_M, PAD_HALF_WIDTH_M};
use agile_shared::Face;
use nalgebra::{Point3, Vector3};

/// A 12 mm thick part seen back up: rim at x = 0.40, centroid at 0.45, far side at 0.50.
fn flip() -> (PivotFlip, PrimitivesConfig) {
    flip_of_height(0.012)
}

/// The same part `h` (m) thick.
fn flip_of_height(h: f64) -> (PivotFlip, PrimitivesConfig) {
    let obs = AnchorObservation {
        class: Face::Back,
        anchor: Point3::new(0.40, 0.02, h),
        centroid: Point3::new(0.45, 0.02, h),
        yaw_rad: 0.0,
        elongation: 2.0,
        tangent: Some(Vector3::y()),
        normal: Vector3::z(),
        pivot: Some(Point3::new(0.50, 0.02, 0.0)),
        grip_mid: None,
    };
    let cfg = PrimitivesConfig::default();
    let Primitive::PivotFlip(plan) = anchor(&obs, cfg.pre_tilt_deg.to_radians()).unwrap() else {
        panic!("back up must pivot");
    };
    let reference = plan.grasp.rotation;
    (PivotFlip::new(plan, &cfg, reference), cfg)
}

#[test]
fn the_tilted_pads_cross_the_parts_mid_plane_pivot_inset_inside_the_rim() {
    let (f, cfg) = flip();
    let g = f.grasp_tcp();
    let x = g.rotation * Vector3::x();
    let tip = g * Point3::new(0.0, 0.0, PAD_HALF_LENGTH_M);
    // The tip edge runs tip ± x·W; its lowest corner is at the configured clearance.
    let lowest = (tip - x * PAD_HALF_WIDTH_M)
        .z
        .min((tip + x * PAD_HALF_WIDTH_M).z);
    assert!((lowest - cfg.tip_clearance_m).abs() < 1e-9, "{lowest}");
    // Where it crosses the mid-plane (6 mm up), it is pivot_inset inside the rim at x = 0.40.
    let s = (0.006 - tip.z) / x.z;
    assert!(s.abs() <= PAD_HALF_WIDTH_M + 1e-12);
    let crossing = tip + x * s;
    assert!((crossing.z - 0.006).abs() < 1e-12);
    assert!(
        (crossing.x - (0.40 + cfg.pivot_inset_m)).abs() < 1e-9,
        "{}",
        crossing.x
    );
}

#[test]
fn the_rotation_is_the_balance_angle_plus_the_overshoot() {
    let (f, cfg) = flip();
    // The centre of mass (the visible centroid) 50 mm from the pivot, half the height 6 mm up.
    let balance = 0.050f64.atan2(0.006);
    let want = balance + cfg.pivot_overshoot_deg.to_radians();
    assert!((f.rotation_rad() - want).abs() < 1e-9);
    assert!(f.rotation_rad().to_degrees() < 89.0);
}

#[test]
fn a_thin_part_is_let_go_short_of_vertical() {
    // 2 mm thick, centroid 50 mm from the pivot: balance at 88.9°, plus the overshoot would
    // pass vertical, where the part would rest on its end face instead of going over.
    let (f, _) = flip_of_height(0.002);
    let balance = 0.050f64.atan2(0.001).to_degrees();
    assert!(balance > 87.0 && balance < 89.0, "{balance}");
    assert!((f.rotation_rad().to_degrees() - MAX_RELEASE_TILT_DEG).abs() < 1e-9);
}

#[test]
fn a_retry_on_a_thin_part_goes_past_vertical_and_a_thick_part_keeps_its_window() {
    let (thin, cfg) = flip_of_height(0.002);
    let balance = 0.050f64.atan2(0.001);
    let want = std::f64::consts::PI - balance + cfg.pivot_overshoot_deg.to_radians();
    assert!((thin.past_vertical().rotation_rad() - want).abs() < 1e-9);
    // 12 mm thick: balance 83.2°, below the narrow-window threshold.
    let (thick, _) = flip();
    let before = thick.rotation_rad();
    assert!((thick.past_vertical().rotation_rad() - before).abs() < 1e-12);
    assert!(before.to_degrees() < NARROW_WINDOW_BALANCE_DEG + 5.0);
}
