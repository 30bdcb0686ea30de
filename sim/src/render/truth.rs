//! Per-frame ground truth: mask, face, centroid and rim anchors, pose.

use crate::pose::PartPose;
use crate::workpiece::Workpiece;
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use agile_vision::rim::{self, RimPoint};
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
    /// (within 2 % or a pixel's footprint, grouped into corners: [`agile_vision::rim`]), the
    /// one nearest the robot base, so symmetric parts have one answer.
    pub rim_world: Point3<f64>,
    /// The outline vertices of every tied corner ([`agile_vision::rim::tied_corners`]),
    /// farthest first: any of them is the paper's rim point, the tie-break only a convention.
    pub rim_ties: Vec<usize>,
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
        // The protocol's rule on the exact vertices, with the slack the edge gives its measured
        // outline (one pixel's footprint on the top face): a label no camera can resolve
        // would only count ties broken by noise as errors (agile_vision::rim).
        let vertices: Vec<RimPoint<usize>> = part
            .def
            .outline_mm
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let w = pose.top_point_world(*v, t);
                RimPoint {
                    id: i,
                    xy: [w.x, w.y],
                    dist_m: 1e-3 * v[0].hypot(v[1]),
                }
            })
            .collect();
        let slack_m = rim::RIM_SLACK_PX * rim::pixel_footprint_m(cam, t);
        let corners = rim::tied_corners(&vertices, slack_m);
        let rim_i = rim::nearest_base(&corners).map_or(0, |c| c.id);
        let rim_ties: Vec<usize> = corners.iter().map(|c| c.id).collect();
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
            rim_ties,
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
