//! Where a part lies on the table.

use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A part at rest on the table: centroid position, yaw about the table normal, which face is up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartPose {
    /// Centroid x in the robot base frame (m).
    pub x_m: f64,
    /// Centroid y in the robot base frame (m).
    pub y_m: f64,
    /// Rotation of the part frame about world z (rad).
    pub yaw_rad: f64,
    /// The face looking up.
    pub face: Face,
}

impl PartPose {
    /// The part frame in the world (origin at mid-thickness above the centroid; for a back-up part
    /// the frame is turned over about its x axis).
    pub fn isometry(&self, thickness_m: f64) -> Isometry3<f64> {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw_rad);
        let rot = match self.face {
            Face::Front => yaw,
            Face::Back => {
                yaw * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            }
        };
        Isometry3::from_parts(
            Translation3::new(self.x_m, self.y_m, thickness_m / 2.0),
            rot,
        )
    }

    /// A point of the visible (top) face, given in part-frame mm, in the world (m).
    pub fn top_point_world(&self, p_mm: [f64; 2], thickness_m: f64) -> Point3<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let (u, v) = (p_mm[0] / 1000.0, p_mm[1] / 1000.0);
        let v = match self.face {
            Face::Front => v,
            Face::Back => -v,
        };
        Point3::new(
            self.x_m + c * u - s * v,
            self.y_m + s * u + c * v,
            thickness_m,
        )
    }

    /// A part-frame direction of the top face (unit, in-plane) in the world.
    pub fn top_dir_world(&self, d: [f64; 2]) -> Vector3<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let v = match self.face {
            Face::Front => d[1],
            Face::Back => -d[1],
        };
        Vector3::new(c * d[0] - s * v, s * d[0] + c * v, 0.0)
    }

    /// World (x, y) in metres to part-frame mm of the top face.
    pub fn world_to_part_mm(&self, x_m: f64, y_m: f64) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (x_m - self.x_m, y_m - self.y_m);
        let u = (c * dx + s * dy) * 1000.0;
        let v = (-s * dx + c * dy) * 1000.0;
        match self.face {
            Face::Front => [u, v],
            Face::Back => [u, -v],
        }
    }
}
