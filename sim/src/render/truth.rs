//! Per-frame ground truth: mask, face, centroid and rim anchors, pose.

use crate::pose::PartPose;
use crate::workpiece::Workpiece;
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use nalgebra::{Point3, Vector3};

/// What is really in a frame.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// Which face is up.
    pub face: Face,
    /// The part's pose.
    pub pose: PartPose,
    /// Geometric centroid of the top face, in the world (m).
    pub centroid_world: Point3<f64>,
    /// Its pixel.
    pub centroid_px: [f64; 2],
    /// Rim anchor: the top-face boundary point farthest from the centroid; among near-ties
    /// (within 2 %), the one nearest the robot base, so symmetric parts have one answer.
    pub rim_world: Point3<f64>,
    /// Its pixel.
    pub rim_px: [f64; 2],
    /// Unit outline tangent at the rim anchor, in the world.
    pub rim_tangent_world: Vector3<f64>,
    /// The anchor the model must output: centroid for Front, rim for Back (the paper's protocol).
    pub anchor_px: [f64; 2],
    /// Per-pixel part mask (1 = part), row-major.
    pub mask: Vec<u8>,
    /// Number of part pixels.
    pub mask_pixels: usize,
    /// Whether the whole part outline projects inside the image.
    pub fully_visible: bool,
}

impl GroundTruth {
    pub(crate) fn new(
        part: &Workpiece,
        pose: &PartPose,
        cam: &MountedCamera,
        mask: Vec<u8>,
    ) -> Self {
        let t = part.thickness_m();
        let centroid_world = pose.top_point_world([0.0, 0.0], t);
        let rim_i = part
            .rim_candidates()
            .into_iter()
            .min_by(|&a, &b| {
                let pa = pose.top_point_world(part.def.outline_mm[a], t);
                let pb = pose.top_point_world(part.def.outline_mm[b], t);
                pa.x.hypot(pa.y).total_cmp(&pb.x.hypot(pb.y))
            })
            .unwrap_or(0);
        let rim_world = pose.top_point_world(part.def.outline_mm[rim_i], t);
        let rim_tangent_world = pose.top_dir_world(part.tangent_at(rim_i));
        let px = |p: &Point3<f64>| {
            cam.project_world(p)
                .map(|q| [q.x, q.y])
                .unwrap_or([f64::NAN, f64::NAN])
        };
        let centroid_px = px(&centroid_world);
        let rim_px = px(&rim_world);
        let fully_visible = part.def.outline_mm.iter().all(|p| {
            cam.project_world(&pose.top_point_world(*p, t))
                .is_some_and(|q| cam.intrinsics.contains(&q))
        });
        let mask_pixels = mask.iter().filter(|&&m| m != 0).count();
        Self {
            face: pose.face,
            pose: *pose,
            centroid_world,
            centroid_px,
            rim_world,
            rim_px,
            rim_tangent_world,
            anchor_px: match pose.face {
                Face::Front => centroid_px,
                Face::Back => rim_px,
            },
            mask,
            mask_pixels,
            fully_visible,
        }
    }
}
