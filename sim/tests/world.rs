//! The world: grasping centres a part, a released part settles by the stated rules.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::workpiece::Workpiece;
use agile_sim::world::fingers::{pad_contact, PadContact};
use agile_sim::world::settle::{lowest_corner, release};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

fn bracket() -> Workpiece {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/parts/example-bracket.toml"
    );
    Workpiece::load(std::path::Path::new(path)).unwrap()
}

fn flat(face: Face) -> PartPose {
    PartPose {
        x_m: 0.45,
        y_m: 0.0,
        yaw_rad: 0.0,
        face,
    }
}

/// The part tilted by `theta` about the horizontal line through its lowest +x corner.
fn tilted(part: &Workpiece, theta: f64) -> Isometry3<f64> {
    let iso = flat(Face::Front).isometry(part.thickness_m());
    let max_x = part
        .def
        .outline_mm
        .iter()
        .map(|p| p[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let b = Point3::new(0.45 + max_x / 1000.0, 0.0, 0.0);
    // Lifting the −x side: a positive turn about +y through B.
    let r = UnitQuaternion::from_axis_angle(&Unit::new_normalize(Vector3::y()), theta);
    let c = Translation3::from(b.coords);
    c * Isometry3::from_parts(Translation3::identity(), r) * c.inverse() * iso
}

#[test]
fn a_part_let_go_on_its_edge_falls_back_before_the_balance_angle_and_over_after_it() {
    let part = bracket();
    let up = Vector3::z();
    let back = release(&part, &tilted(&part, 30f64.to_radians()), &up);
    assert_eq!(back.pose.face, Face::Front);
    assert!(!back.toppled);
    assert_eq!(back.fall_m, 0.0);
    assert!((back.pose.x_m - 0.45).abs() < 1e-6, "{:?}", back.pose);
    let over = release(&part, &tilted(&part, 100f64.to_radians()), &up);
    assert!(over.toppled);
    assert_eq!(over.pose.face, Face::Back);
    assert!(over.pose.x_m > 0.45, "went over the pivot: {:?}", over.pose);
    // What the release reports: the tilt it was let go at, and the centre of mass short of the
    // edge (falls back) or past it (goes over).
    assert!((back.tilt_rad - 30f64.to_radians()).abs() < 1e-9);
    assert!((over.tilt_rad - 100f64.to_radians()).abs() < 1e-9);
    assert!(back.com_past_edge_m < -0.01, "{}", back.com_past_edge_m);
    assert!(over.com_past_edge_m > 0.0, "{}", over.com_past_edge_m);
}

#[test]
fn a_tilted_part_let_go_just_above_the_table_lands_on_its_edge_and_goes_over() {
    // Held 3 mm up past its balance angle, it falls onto its lowest edge, then over it — not
    // back flat as if it had been dropped level.
    let part = bracket();
    let up = Vector3::z();
    let lifted = Translation3::new(0.0, 0.0, 0.003) * tilted(&part, 100f64.to_radians());
    let s = release(&part, &lifted, &up);
    assert!(s.toppled);
    assert_eq!(s.pose.face, Face::Back);
    let gap = lowest_corner(&part, &lifted).z;
    assert!(gap > 0.001, "{gap}");
    assert!((s.fall_m - gap).abs() < 1e-9, "{} vs {gap}", s.fall_m);
    let short = Translation3::new(0.0, 0.0, 0.003) * tilted(&part, 30f64.to_radians());
    let s = release(&part, &short, &up);
    assert!(!s.toppled && s.pose.face == Face::Front);
}

#[test]
fn a_part_let_go_in_the_air_is_recorded_as_falling_that_far() {
    let part = bracket();
    let iso = Translation3::new(0.0, 0.0, 0.05) * flat(Face::Back).isometry(part.thickness_m());
    let s = release(&part, &iso, &(iso.rotation.inverse() * Vector3::z()));
    assert!((s.fall_m - 0.05).abs() < 1e-9);
    assert_eq!(s.pose.face, Face::Back);
    assert!(lowest_corner(&part, &iso).z > 0.049);
}

#[test]
fn closing_pads_stop_at_the_material_and_open_pads_on_it_are_blocked() {
    let part = bracket();
    let iso = flat(Face::Front).isometry(part.thickness_m());
    // Pads vertical over the centroid, closing along world y, tips inside the part's slab.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tcp = Isometry3::from_parts(
        Translation3::new(0.45, 0.0, part.thickness_m() / 2.0 + 0.018 - 0.001),
        down,
    );
    let PadContact::Material { width_m, .. } = pad_contact(&part, &iso, &tcp, 0.085, true) else {
        panic!("expected material between the pads");
    };
    let ys: Vec<f64> = part.def.outline_mm.iter().map(|p| p[1]).collect();
    let span = ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - ys.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        width_m > 0.0 && width_m <= span / 1000.0 + 1e-9,
        "{width_m} vs {span} mm"
    );
    // Opened narrower than the part and not closing: a finger is on it.
    assert_eq!(
        pad_contact(&part, &iso, &tcp, width_m * 0.5, false),
        PadContact::Blocked
    );
    // High above the part: nothing.
    let above = Translation3::new(0.0, 0.0, 0.1) * tcp;
    assert_eq!(
        pad_contact(&part, &iso, &above, 0.085, true),
        PadContact::Nothing
    );
}

#[test]
fn a_pad_plate_stops_at_the_outermost_material_across_its_width() {
    // The bracket is an L: a 60 × 18 mm arm along x and an 18 × 60 mm arm along y, re-centred
    // on its centroid at (21.6, 21.6) mm of the drawing. Pads closing along y over the centroid
    // are 22 mm wide along x, so their band (x 10.6–32.6 mm) takes in the y arm (x 0–18): the
    // pads stop at y 0 and 60, not at the x arm's 0 and 18 under their centre line.
    let part = bracket();
    let iso = flat(Face::Front).isometry(part.thickness_m());
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let over = |dx_mm: f64| {
        Isometry3::from_parts(
            Translation3::new(
                0.45 + dx_mm / 1000.0,
                0.0,
                part.thickness_m() / 2.0 + 0.018 - 0.001,
            ),
            down,
        )
    };
    let PadContact::Material {
        width_m, offset_mm, ..
    } = pad_contact(&part, &iso, &over(0.0), 0.085, true)
    else {
        panic!("expected material between the pads");
    };
    assert!((width_m - 0.060).abs() < 1e-6, "{width_m}");
    // Centred on y = 30 mm of the drawing, 8.4 mm from the centroid: what closing pushes.
    let c = 30.0 - 21.6;
    assert!((offset_mm[1].abs() - c).abs() < 0.1, "{offset_mm:?}");
    // 18.4 mm along x the band (x 29–51 mm) holds the x arm alone.
    let PadContact::Material { width_m, .. } = pad_contact(&part, &iso, &over(18.4), 0.085, true)
    else {
        panic!("expected material between the pads");
    };
    assert!((width_m - 0.018).abs() < 1e-6, "{width_m}");
}
