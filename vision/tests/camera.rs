//! Pinhole projection, deprojection and extrinsics.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_vision::camera::{MountedCamera, PinholeCamera};
use nalgebra::{Point2, Point3, Vector3};

#[test]
fn defaults_are_d435i_like_at_640x480() {
    let c = PinholeCamera::default();
    assert_eq!((c.width, c.height), (640, 480));
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (615.0, 615.0, 320.0, 240.0));
    assert_eq!(c.depth_m(1000), Some(1.0));
    assert_eq!(c.depth_m(0), None);
    c.validate().unwrap();
}

#[test]
fn project_deproject_round_trip() {
    let c = PinholeCamera::default();
    let p = Point3::new(0.1, -0.05, 0.8);
    let px = c.project(&p).unwrap();
    // u = 615·0.1/0.8 + 320 = 396.875; v = 615·(−0.05)/0.8 + 240 = 201.5625
    assert!((px.x - 396.875).abs() < 1e-12 && (px.y - 201.5625).abs() < 1e-12);
    let back = c.deproject(&px, 0.8);
    assert!((back - p).norm() < 1e-12);
    assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
}

#[test]
fn overhead_camera_sees_the_point_below_it_at_the_principal_point() {
    let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.85));
    let px = cam.project_world(&Point3::new(0.45, 0.0, 0.0)).unwrap();
    assert!((px - Point2::new(320.0, 240.0)).norm() < 1e-9);
    assert!((cam.depth_of(&Point3::new(0.45, 0.0, 0.0)) - 0.85).abs() < 1e-12);
    // +x in the world is +u in the image, +y in the world is −v.
    let right = cam.project_world(&Point3::new(0.55, 0.0, 0.0)).unwrap();
    let up = cam.project_world(&Point3::new(0.45, 0.1, 0.0)).unwrap();
    assert!(right.x > 320.0 && (right.y - 240.0).abs() < 1e-9);
    assert!(up.y < 240.0 && (up.x - 320.0).abs() < 1e-9);
    let w = cam.deproject_world(&right, 0.85);
    assert!((w - Point3::new(0.55, 0.0, 0.0)).norm() < 1e-12);
    let (o, d) = cam.world_ray(&right);
    let t = o.z / -d.z;
    assert!(((o + d * t) - Point3::new(0.55, 0.0, 0.0)).norm() < 1e-12);
}

#[test]
fn invalid_intrinsics_name_the_field() {
    let c = PinholeCamera {
        fx: 0.0,
        ..PinholeCamera::default()
    };
    assert_eq!(
        c.validate().unwrap_err().to_string(),
        "camera.fx must be finite and > 0 (got 0)"
    );
}

#[test]
fn a_camera_sees_a_table_point_only_inside_its_image_less_the_margin() {
    // 0.85 m above the table: the image's half-width, 320 px, spans 320·0.85/615 = 0.4423 m.
    let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.85));
    let edge_x = 0.45 + 320.0 * 0.85 / 615.0;
    assert!(cam.sees(&Point3::new(0.45, 0.0, 0.0), 12.0));
    assert!(cam.sees(&Point3::new(edge_x - 0.001, 0.0, 0.0), 0.0));
    assert!(!cam.sees(&Point3::new(edge_x + 0.001, 0.0, 0.0), 0.0));
    // 12 px of margin is 12·0.85/615 = 16.6 mm on the table.
    assert!(!cam.sees(&Point3::new(edge_x - 0.015, 0.0, 0.0), 12.0));
    assert!(cam.sees(&Point3::new(edge_x - 0.018, 0.0, 0.0), 12.0));
    // Behind the camera is never seen.
    assert!(!cam.sees(&Point3::new(0.45, 0.0, 1.0), 0.0));
}
