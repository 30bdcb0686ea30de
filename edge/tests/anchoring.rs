//! Φ: Front → pick-and-place at the centroid, Back → pivot flip at the rim.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::anchoring::{anchor, AnchorError, AnchorObservation, Primitive};
use agile_shared::Face;
use nalgebra::{Point3, Vector3};

fn obs(class: Face) -> AnchorObservation {
    AnchorObservation {
        class,
        anchor: Point3::new(0.40, 0.02, 0.005),
        centroid: Point3::new(0.45, 0.02, 0.005),
        yaw_rad: 0.3,
        elongation: 2.0,
        tangent: Some(Vector3::new(0.0, 1.0, 0.0)),
        normal: Vector3::z(),
        pivot: Some(Point3::new(0.50, 0.02, 0.0)),
        grip_mid: None,
    }
}

#[test]
fn front_maps_to_a_top_down_pick_across_the_minor_axis() {
    let Primitive::PickPlace(p) = anchor(&obs(Face::Front), 0.3).unwrap() else {
        panic!("front must pick");
    };
    assert!((p.approach - (-Vector3::z())).norm() < 1e-12);
    let r = p.grasp.rotation;
    let x = r * Vector3::x();
    assert!(
        (x.y.atan2(x.x) - 0.3).abs() < 1e-12,
        "x along the major axis"
    );
    assert!((r * Vector3::z() - (-Vector3::z())).norm() < 1e-12);
    assert_eq!(
        p.grasp.translation.vector,
        Point3::new(0.40, 0.02, 0.005).coords
    );
}

#[test]
fn a_front_grasp_goes_where_the_pads_centre_the_part_and_its_centroid_is_set_down() {
    let mut o = obs(Face::Front);
    o.grip_mid = Some(Point3::new(0.41, 0.035, 0.004));
    let Primitive::PickPlace(p) = anchor(&o, 0.3).unwrap() else {
        panic!("front must pick");
    };
    // At the pads' centre in the plane, at the anchor's height (its depth is the part's top).
    assert_eq!(
        p.grasp.translation.vector,
        Point3::new(0.41, 0.035, 0.005).coords
    );
    assert_eq!(p.centroid, o.centroid);
}

#[test]
fn back_maps_to_a_tilted_pinch_whose_inward_direction_points_at_the_centroid() {
    let Primitive::PivotFlip(p) = anchor(&obs(Face::Back), 20f64.to_radians()).unwrap() else {
        panic!("back must pivot");
    };
    assert!((p.inward - Vector3::x()).norm() < 1e-12, "{:?}", p.inward);
    let z = p.grasp.rotation * Vector3::z();
    // 20° from straight down, leaning toward the part's interior.
    assert!((z.dot(&-Vector3::z()) - 20f64.to_radians().cos()).abs() < 1e-12);
    assert!(z.x > 0.0);
    assert!(
        (p.grasp.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12,
        "fingers close along the tangent"
    );
}

#[test]
fn an_anchor_at_the_centroid_pivots_toward_the_far_side_perception_found() {
    // The × Center ablation: no rim, so the inward direction is the one toward the pivot.
    let mut o = obs(Face::Back);
    o.centroid = o.anchor;
    let Primitive::PivotFlip(p) = anchor(&o, 0.3).unwrap() else {
        panic!("back must pivot");
    };
    assert!((p.inward - Vector3::x()).norm() < 1e-12, "{:?}", p.inward);
    assert_eq!(p.pivot, Point3::new(0.50, 0.02, 0.0));
}

#[test]
fn unusable_observations_are_named_errors() {
    let mut o = obs(Face::Back);
    o.tangent = None;
    assert_eq!(anchor(&o, 0.3), Err(AnchorError::NoTangent));
    let mut o = obs(Face::Back);
    o.centroid = o.anchor;
    o.pivot = None;
    assert_eq!(anchor(&o, 0.3), Err(AnchorError::NoLever));
    let mut o = obs(Face::Front);
    o.normal = -Vector3::z();
    assert!(matches!(anchor(&o, 0.3), Err(AnchorError::BadNormal(_))));
}
