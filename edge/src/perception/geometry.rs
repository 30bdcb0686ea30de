//! Geometry from depth around a decoded anchor: segment the part above the table, then the
//! anchor's world point, the part's yaw (principal axis), the edge tangent at a rim anchor and the
//! surface normal. Uses only what a real cell has: the depth frame and the calibrated camera.

pub use agile_shared::config::RimAnchor;
use agile_vision::camera::MountedCamera;
use agile_vision::rim::{self, RimPoint, RIM_SLACK_PX};
use agile_vision::segment::{self, median, Heights};
pub use agile_vision::segment::{height_map, MIN_HEIGHT_M};
use nalgebra::{Matrix3, Point2, Point3, Vector3};

/// Parts whose top stands lower than this (m) have the outline of their rim anchor drawn from
/// colour when a colour frame is given ([`measure`]): there the depth step is a few noise σ
/// and the depth outline ragged; taller parts keep the depth outline, which colour would widen
/// by the side wall seen in perspective. Chosen on training parts and a validation catalog
/// (docs/perception.md, "The outline from colour on thin parts").
pub const COLOUR_OUTLINE_MAX_HEIGHT_M: f64 = 0.003;

/// The part as seen in depth.
#[derive(Debug, Clone)]
pub struct PartGeometry {
    /// Mask pixels (row-major indices).
    pub mask: Vec<usize>,
    /// Anchor deprojected onto the part's surface (world, m).
    pub world_point: Option<Point3<f64>>,
    /// Centroid of the mask's surface points (world, m).
    pub centroid: Point3<f64>,
    /// Yaw of the part's major axis (rad, world), in (−π/2, π/2].
    pub yaw_rad: f64,
    /// The footprint's spread along its major axis over that along its minor axis (≥ 1; the
    /// square root of the second moments' ratio): near 1 the yaw is not defined by the shape.
    pub elongation: f64,
    /// Unit outline tangent near the anchor (world), for rim anchors.
    pub tangent: Option<Vector3<f64>>,
    /// Unit surface normal (world), from a plane fit over the mask.
    pub normal: Vector3<f64>,
    /// World `[x, y]` of the mask's surface points.
    pub footprint_xy: Vec<[f64; 2]>,
    /// The anchor pixel the other fields were measured at: the model's, or for a rim anchor
    /// the rim point the depth outline puts there ([`RimAnchor`]).
    pub anchor_px: [f64; 2],
}

impl PartGeometry {
    /// The midpoint of the footprint's extent along the horizontal unit `dir`, over the band
    /// of half-width `half_width_m` around the line through `from` (what a parallel gripper's
    /// pads, closing along `dir`, centre between them); `None` without footprint in the band.
    pub fn span_mid(
        &self,
        from: &Point3<f64>,
        dir: &Vector3<f64>,
        half_width_m: f64,
    ) -> Option<Point3<f64>> {
        let (lo, hi) = self
            .footprint_xy
            .iter()
            .map(|p| (p[0] - from.x, p[1] - from.y))
            .filter(|(x, y)| (x * dir.y - y * dir.x).abs() <= half_width_m)
            .map(|(x, y)| x * dir.x + y * dir.y)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                (lo.min(t), hi.max(t))
            });
        (lo <= hi).then(|| from + dir * (0.5 * (lo + hi)))
    }

    /// How far the footprint reaches from `from` along the horizontal unit `dir` (m).
    pub fn reach(&self, from: &Point3<f64>, dir: &Vector3<f64>) -> f64 {
        self.footprint_xy
            .iter()
            .map(|p| (p[0] - from.x) * dir.x + (p[1] - from.y) * dir.y)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Segments the part connected to the anchor and measures it; `None` when nothing stands above
/// the table near the anchor. With the colour frame `rgb` (registered to `depth`, 3 bytes a
/// pixel), the rim anchor of a part under [`COLOUR_OUTLINE_MAX_HEIGHT_M`] is taken on an
/// outline drawn from colour where the frame's colours tell the part from the table, else on
/// the depth mask's.
pub fn measure(
    depth: &[u16],
    rgb: Option<&[u8]>,
    cam: &MountedCamera,
    anchor_px: [f64; 2],
    rim: Option<RimAnchor>,
) -> Option<PartGeometry> {
    let intr = &cam.intrinsics;
    let (w, h) = (intr.width as usize, intr.height as usize);
    let segment::Top {
        mut heights,
        mask,
        in_mask,
        part_h,
        level,
    } = segment::top(depth, cam, anchor_px)?;
    // World points of the mask where raw depth exists.
    let world = |i: usize| {
        intr.depth_m(depth[i]).map(|z| {
            cam.deproject_world(&Point2::new((i % w) as f64 + 0.5, (i / w) as f64 + 0.5), z)
        })
    };
    let pts: Vec<Point3<f64>> = mask.iter().filter_map(|&i| world(i)).collect();
    if pts.len() < 10 {
        return None;
    }
    let (yaw_rad, elongation) = principal_axes(pts.iter().map(|p| [p.x, p.y]));
    let centroid =
        Point3::from(pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64);
    let is_edge = |i: usize| {
        let (x, y) = (i % w, i / w);
        x == 0
            || y == 0
            || x + 1 == w
            || y + 1 == h
            || !in_mask[i - 1]
            || !in_mask[i + 1]
            || !in_mask[i - w]
            || !in_mask[i + w]
    };
    let anchor_px = match rim {
        Some(r @ (RimAnchor::Outline | RimAnchor::Snap)) => {
            let top_m = part_h.max(MIN_HEIGHT_M);
            let near = (r == RimAnchor::Snap).then_some(anchor_px);
            // Colour on thin parts where it tells the part from the table; the depth mask's
            // outline elsewhere, or where no colour frame is given.
            let outline = rgb
                .filter(|_| top_m < COLOUR_OUTLINE_MAX_HEIGHT_M)
                .and_then(|rgb| super::colour_edge::outline(rgb, w, h, &mask, &in_mask))
                .unwrap_or_else(|| {
                    let edge: Vec<usize> = mask.iter().copied().filter(|&i| is_edge(i)).collect();
                    subpixel_outline(&edge, &in_mask, &mut heights, level)
                });
            outline_rim(&outline, cam, &centroid, top_m, near).unwrap_or(anchor_px)
        }
        Some(RimAnchor::Centroid) => cam
            .project_world(&centroid)
            .map_or(anchor_px, |p| [p.x, p.y]),
        _ => anchor_px,
    };
    // Depth at the anchor: median over mask pixels within 6 px (the anchor itself may sit on an
    // edge, where depth belongs to the table).
    let near: Vec<f64> = mask
        .iter()
        .filter(|&&i| {
            let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            (x - anchor_px[0]).hypot(y - anchor_px[1]) <= 6.0
        })
        .filter_map(|&i| intr.depth_m(depth[i]))
        .collect();
    let px = Point2::new(anchor_px[0], anchor_px[1]);
    // A centroid in a hole or outside a concave outline (a ring, a bracket's notch) has no
    // surface under it: it lies on the plane of the part's top, where a grasp across it closes.
    let world_point = median(near)
        .map(|z| cam.deproject_world(&px, z))
        .or_else(|| {
            let (o, d) = cam.world_ray(&px);
            let t = (centroid.z - o.z) / d.z;
            (d.z.abs() > 1e-6 && t > 0.0).then(|| o + d * t)
        });
    let tangent = if rim == Some(RimAnchor::Centroid) {
        // No rim at the middle: the flip's axis runs along the part's principal axis.
        Some(Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0))
    } else if rim.is_some() {
        let boundary: Vec<[f64; 2]> = mask
            .iter()
            .filter(|&&i| {
                let (x, y) = (i % w, i / w);
                let d = ((x as f64 + 0.5) - anchor_px[0]).hypot((y as f64 + 0.5) - anchor_px[1]);
                is_edge(i) && d <= 12.0
            })
            .filter_map(|&i| world(i).map(|p| [p.x, p.y]))
            .collect();
        (boundary.len() >= 3).then(|| {
            let a = principal_yaw(boundary.into_iter());
            Vector3::new(a.cos(), a.sin(), 0.0)
        })
    } else {
        None
    };
    Some(PartGeometry {
        mask,
        world_point,
        centroid,
        yaw_rad,
        elongation,
        tangent,
        normal: plane_normal(&pts),
        footprint_xy: pts.iter().map(|p| [p.x, p.y]).collect(),
        anchor_px,
    })
}

/// The mask's outline between pixels: between each `edge` pixel of the mask and each of its
/// 4-neighbours outside it, the point where the smoothed height crosses `level`, the height the
/// mask was cut at (halfway where the neighbour has no depth). An edge pixel's centre lies up
/// to a pixel inside the part, by how much depending on the edge's direction, which made
/// corners of one part compare unequally; the box-filtered step crosses half height midway
/// between the last sample on the part and the first off it along a row, and between rows it
/// follows how much of each window the part covers, so a slanted edge is placed to a fraction
/// of a pixel. Pixel coordinates (pixel `i`'s centre at `i % w + 0.5`).
fn subpixel_outline(
    edge: &[usize],
    in_mask: &[bool],
    heights: &mut Heights<'_>,
    level: f64,
) -> Vec<[f64; 2]> {
    let (w, h) = (heights.width(), heights.height());
    let mut out = Vec::with_capacity(edge.len() * 2);
    for &i in edge {
        let (x, y) = (i % w, i / w);
        let hi = heights.at(i);
        let steps = [
            (x > 0).then(|| (i - 1, [-1.0, 0.0])),
            (x + 1 < w).then(|| (i + 1, [1.0, 0.0])),
            (y > 0).then(|| (i - w, [0.0, -1.0])),
            (y + 1 < h).then(|| (i + w, [0.0, 1.0])),
        ];
        for (j, d) in steps.into_iter().flatten() {
            if in_mask[j] {
                continue;
            }
            let hj = heights.at(j);
            let t = if hj.is_finite() && hi > hj {
                ((hi - level) / (hi - hj)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            out.push([x as f64 + 0.5 + t * d[0], y as f64 + 0.5 + t * d[1]]);
        }
    }
    out
}

/// The rim anchor by the protocol's rule ([`agile_vision::rim`], the rule the simulator labels
/// by), on the sub-pixel `outline` of a mask (pixels, seen on the part's top surface, `top_m`
/// above the table): the tied corners by distance from `centroid`, with one pixel's footprint of
/// slack; the corner nearest the robot base wins, or with `near_px` the corner nearest that
/// pixel. `None` without an outline.
fn outline_rim(
    outline: &[[f64; 2]],
    cam: &MountedCamera,
    centroid: &Point3<f64>,
    top_m: f64,
    near_px: Option<[f64; 2]>,
) -> Option<[f64; 2]> {
    // Each outline point's ray met with the top surface's plane: the outline on the part.
    let pts: Vec<RimPoint<[f64; 2]>> = outline
        .iter()
        .filter_map(|&px| {
            let (o, d) = cam.world_ray(&Point2::new(px[0], px[1]));
            (d.z.abs() > 1e-9).then(|| {
                let s = (cam.table.z_at(centroid.x, centroid.y) + top_m - o.z) / d.z;
                let xy = [o.x + s * d.x, o.y + s * d.y];
                RimPoint {
                    id: px,
                    xy,
                    dist_m: (xy[0] - centroid.x).hypot(xy[1] - centroid.y),
                }
            })
        })
        .collect();
    let corners = rim::tied_corners(&pts, RIM_SLACK_PX * rim::pixel_footprint_m(cam, top_m));
    match near_px {
        Some(n) => corners
            .into_iter()
            .min_by(|a, b| {
                let d = |c: &RimPoint<[f64; 2]>| (c.id[0] - n[0]).hypot(c.id[1] - n[1]);
                d(a).total_cmp(&d(b))
            })
            .map(|c| c.id),
        None => rim::nearest_base(&corners).map(|c| c.id),
    }
}

/// Angle of the major principal axis of 2-D points.
pub fn principal_yaw(points: impl Iterator<Item = [f64; 2]>) -> f64 {
    principal_axes(points).0
}

/// Angle of the major principal axis of 2-D points, and their spread along it over that along
/// the minor axis (the square root of the second moments' ratio; 1 for none).
pub fn principal_axes(points: impl Iterator<Item = [f64; 2]>) -> (f64, f64) {
    let pts: Vec<[f64; 2]> = points.collect();
    let n = pts.len().max(1) as f64;
    let (mx, my) = (
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    );
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in &pts {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let mean = (sxx + syy) / 2.0;
    let half_gap = ((sxx - syy) / 2.0).hypot(sxy);
    let (major, minor) = (mean + half_gap, mean - half_gap);
    let elongation = if minor > 0.0 {
        (major / minor).sqrt()
    } else {
        1.0
    };
    (0.5 * (2.0 * sxy).atan2(sxx - syy), elongation)
}

/// Least-squares plane `z = a·x + b·y + c` through the points; its upward unit normal.
fn plane_normal(pts: &[Point3<f64>]) -> Vector3<f64> {
    let n = pts.len() as f64;
    let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let mut m = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for p in pts {
        let d = p.coords - c;
        let row = Vector3::new(d.x, d.y, 1.0);
        m += row * row.transpose();
        r += row * d.z;
    }
    match m.try_inverse() {
        Some(inv) => {
            let s = inv * r;
            Vector3::new(-s.x, -s.y, 1.0).normalize()
        }
        None => Vector3::z(),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test helpers may panic
    use super::*;
    use agile_vision::camera::PinholeCamera;

    /// A camera 0.7 m above the table looking straight down, and its image size.
    fn overhead_camera() -> (MountedCamera, usize, usize) {
        let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.5, 0.0, 0.7));
        let (w, h) = (
            cam.intrinsics.width as usize,
            cam.intrinsics.height as usize,
        );
        (cam, w, h)
    }

    #[test]
    fn subpixel_outline_lies_on_the_edge_where_edge_pixel_centres_lie_inside() {
        let (cam, w, h) = overhead_camera();
        // A 20 mm block on the table covering pixels x 200..260, y 100..180: its edges lie at
        // x = 200 and 260, y = 100 and 180 (pixel corners), no noise.
        let depth: Vec<u16> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (200..260).contains(&x) && (100..180).contains(&y) {
                    680
                } else {
                    700
                }
            })
            .collect();
        let mut heights = Heights::new(&depth, &cam, w, h);
        let level = 0.01;
        let (mask, in_mask) = segment::flood(&mut heights, 230, 140, level).unwrap();
        let edge: Vec<usize> = mask
            .iter()
            .copied()
            .filter(|&i| !in_mask[i - 1] || !in_mask[i + 1] || !in_mask[i - w] || !in_mask[i + w])
            .collect();
        let outline = subpixel_outline(&edge, &in_mask, &mut heights, level);
        // Away from the corners (which the 5×5 mean rounds), every point is on an edge line.
        let sides: Vec<&[f64; 2]> = outline
            .iter()
            .filter(|p| (105.0..175.0).contains(&p[1]) || (205.0..255.0).contains(&p[0]))
            .collect();
        assert!(sides.len() > 200, "{} side points", sides.len());
        for p in sides {
            let off = [
                (p[0] - 200.0).abs(),
                (p[0] - 260.0).abs(),
                (p[1] - 100.0).abs(),
                (p[1] - 180.0).abs(),
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
            assert!(off < 1e-9, "outline point {p:?} is {off} px off the edge");
        }
        // The edge pixels' own centres are half a pixel inside.
        let centre = |i: usize| [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5];
        assert!(edge.iter().all(|&i| {
            let c = centre(i);
            c[0] > 200.0 && c[0] < 260.0 && c[1] > 100.0 && c[1] < 180.0
        }));
    }
}
