//! A thin sheet seen front up, shared by the tests that run Primitive I's runner on it.

use agile_edge::anchoring::AnchorObservation;
use agile_shared::Face;
use nalgebra::{Point3, Vector3};

/// A 2.6 mm stamped sheet seen front up at (0.45, 0.05 + `dy`), yaw 0.3 rad.
pub fn sheet_at(dy: f64) -> AnchorObservation {
    let c = Point3::new(0.45, 0.05 + dy, 0.0026);
    AnchorObservation {
        class: Face::Front,
        anchor: c,
        centroid: c,
        yaw_rad: 0.3,
        elongation: 2.0,
        tangent: None,
        normal: Vector3::z(),
        pivot: None,
        grip_mid: None,
    }
}
