//! Pinhole camera model of the fixed overhead RGB-D camera: intrinsics, projection, deprojection
//! with depth, and the camera-to-world extrinsics.

use nalgebra::{Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Why camera parameters are unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A parameter is out of its physical range.
    #[error("camera.{field} must be {expected} (got {got})")]
    Invalid {
        /// The offending field.
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        got: f64,
    },
}

/// Intrinsics of a pinhole camera with an aligned depth stream.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinholeCamera {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length along u (px).
    pub fx: f64,
    /// Focal length along v (px).
    pub fy: f64,
    /// Principal point u (px).
    pub cx: f64,
    /// Principal point v (px).
    pub cy: f64,
    /// Metres per raw depth unit (RealSense default: 1 mm).
    pub depth_unit_m: f64,
}

impl Default for PinholeCamera {
    /// RealSense D435i colour-aligned stream at 640×480 (typical factory calibration).
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
            depth_unit_m: 0.001,
        }
    }
}

impl PinholeCamera {
    /// Checks that the intrinsics describe a real camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        let checks: [(&'static str, f64, bool, &'static str); 7] = [
            ("width", f64::from(self.width), self.width > 0, "> 0"),
            ("height", f64::from(self.height), self.height > 0, "> 0"),
            (
                "fx",
                self.fx,
                self.fx.is_finite() && self.fx > 0.0,
                "finite and > 0",
            ),
            (
                "fy",
                self.fy,
                self.fy.is_finite() && self.fy > 0.0,
                "finite and > 0",
            ),
            ("cx", self.cx, self.cx.is_finite(), "finite"),
            ("cy", self.cy, self.cy.is_finite(), "finite"),
            (
                "depth_unit_m",
                self.depth_unit_m,
                self.depth_unit_m.is_finite() && self.depth_unit_m > 0.0,
                "finite and > 0",
            ),
        ];
        for (field, got, ok, expected) in checks {
            if !ok {
                return Err(CameraError::Invalid {
                    field,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    /// Projects a point in the camera frame (z forward) to a pixel; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        Some(Point2::new(
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
        ))
    }

    /// Deprojects pixel `(u, v)` at depth `z_m` (along the optical axis) to the camera frame.
    pub fn deproject(&self, px: &Point2<f64>, z_m: f64) -> Point3<f64> {
        Point3::new(
            (px.x - self.cx) / self.fx * z_m,
            (px.y - self.cy) / self.fy * z_m,
            z_m,
        )
    }

    /// Direction (camera frame, z = 1) of the ray through a pixel.
    pub fn ray(&self, px: &Point2<f64>) -> Vector3<f64> {
        Vector3::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy, 1.0)
    }

    /// Converts a raw depth sample to metres; 0 means "no depth" on RealSense.
    pub fn depth_m(&self, raw: u16) -> Option<f64> {
        (raw != 0).then(|| f64::from(raw) * self.depth_unit_m)
    }

    /// Whether a pixel lies inside the image.
    pub fn contains(&self, px: &Point2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < f64::from(self.width) && px.y < f64::from(self.height)
    }
}

/// The table's top in the world (the arm's base frame) as the camera's cell knows it:
/// `z = dz_dx · x + dz_dy · y + z0_m`. The default is the base's z = 0 plane, which is the
/// table's top for an arm mounted on it and the simulator's table.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseTable {
    /// Height where the plane crosses the base's z axis (m).
    pub z0_m: f64,
    /// Rise per metre along the base's x.
    pub dz_dx: f64,
    /// Rise per metre along the base's y.
    pub dz_dy: f64,
}

impl BaseTable {
    /// The table's height under world point `(x, y)` (m).
    pub fn z_at(&self, x: f64, y: f64) -> f64 {
        self.dz_dx * x + self.dz_dy * y + self.z0_m
    }

    /// How far `p` stands above the table (m, vertically).
    pub fn height_of(&self, p: &Point3<f64>) -> f64 {
        p.z - self.z_at(p.x, p.y)
    }

    /// The plane's tilt from level (degrees).
    pub fn tilt_deg(&self) -> f64 {
        self.dz_dx.hypot(self.dz_dy).atan().to_degrees()
    }
}

/// A camera with its pose in the world: `world_from_camera` maps camera-frame points to world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountedCamera {
    /// Intrinsics.
    pub intrinsics: PinholeCamera,
    /// Camera-to-world extrinsics.
    pub world_from_camera: Isometry3<f64>,
    /// The table it looks at, in the world: heights of what it sees are measured from it.
    pub table: BaseTable,
}

impl MountedCamera {
    /// A camera at `position_m` looking straight down (camera z = −world z), image u along world
    /// +x and image v along world −y.
    pub fn overhead(intrinsics: PinholeCamera, position_m: Vector3<f64>) -> Self {
        let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        Self {
            intrinsics,
            world_from_camera: Isometry3::from_parts(
                Translation3::from(position_m),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
            table: BaseTable::default(),
        }
    }

    /// World point to pixel; `None` behind the camera.
    pub fn project_world(&self, p_world: &Point3<f64>) -> Option<Point2<f64>> {
        self.intrinsics
            .project(&self.world_from_camera.inverse_transform_point(p_world))
    }

    /// Whether a world point projects inside the image at least `margin_px` from its border.
    pub fn sees(&self, p_world: &Point3<f64>, margin_px: f64) -> bool {
        let i = &self.intrinsics;
        self.project_world(p_world).is_some_and(|px| {
            px.x >= margin_px
                && px.y >= margin_px
                && px.x <= f64::from(i.width) - margin_px
                && px.y <= f64::from(i.height) - margin_px
        })
    }

    /// Pixel and optical-axis depth to a world point.
    pub fn deproject_world(&self, px: &Point2<f64>, z_m: f64) -> Point3<f64> {
        self.world_from_camera
            .transform_point(&self.intrinsics.deproject(px, z_m))
    }

    /// Camera centre and unit ray direction through a pixel, in the world frame.
    pub fn world_ray(&self, px: &Point2<f64>) -> (Point3<f64>, Vector3<f64>) {
        let o = Point3::from(self.world_from_camera.translation.vector);
        let d = self.world_from_camera.rotation * self.intrinsics.ray(px);
        (o, d.normalize())
    }

    /// Depth along the optical axis of a world point (what the depth stream reports).
    pub fn depth_of(&self, p_world: &Point3<f64>) -> f64 {
        self.world_from_camera.inverse_transform_point(p_world).z
    }
}
