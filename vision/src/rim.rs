//! The rim anchor's rule, one definition for the simulator's labels and the edge's outline.
//!
//! The paper's Back anchor is the rim point farthest from the part's centroid. On a real outline
//! several corners are nearly as far, so the rule groups near-ties into corners and breaks the tie
//! toward the robot base. Two parties apply it: the renderer to exact outline vertices (the
//! label) and the edge to an outline measured in pixels (the answer). If the label discriminated
//! finer than a camera resolves — a vertex at 0.975 of the farthest distance out, one at 0.985 in —
//! the answer would disagree with it on geometry no measurement can tell apart, and by a whole
//! corner's distance (tens of pixels). So the tie is the wider of [`RIM_TIE`] and one pixel's
//! footprint on the part's top face, for the label as for the answer.

use crate::camera::MountedCamera;

/// Rim points within this fraction of the farthest one's distance from the centroid tie.
pub const RIM_TIE: f64 = 0.98;
/// Points within this many pixels' footprint of the farthest one tie with it too: a corner's
/// distance is known to about a pixel's footprint on the part. Chosen for the edge's outline on
/// training parts only (`perception_eval --split train --seed 7`, against the 2 %-only label of
/// the time): right-class frames beyond 8 px were 54 with no slack, 47 with half a pixel, 32 with
/// one, 36 with 1.5 and 44 with 2. Since the label takes the same slack (docs/perception.md, "On
/// five seeds") it has not been re-chosen.
pub const RIM_SLACK_PX: f64 = 1.0;
/// Tied rim points closer together than this are one corner (m).
pub const RIM_CORNER_M: f64 = 0.010;

/// A point of a part's rim on its top face: what it is (`id`: a vertex index, a pixel), where it
/// is in the world (x, y in m) and its distance from the part's centroid (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimPoint<T> {
    /// The caller's handle on the point.
    pub id: T,
    /// World x, y (m).
    pub xy: [f64; 2],
    /// Distance from the centroid (m).
    pub dist_m: f64,
}

/// The world length one pixel spans on a horizontal plane `top_m` above the table (m), for a
/// camera looking down: the footprint the rim tie allows for.
pub fn pixel_footprint_m(cam: &MountedCamera, top_m: f64) -> f64 {
    (cam.world_from_camera.translation.vector.z - top_m).abs() / cam.intrinsics.fx
}

/// The tied corners of `points`: those within [`RIM_TIE`] of the farthest one's distance, or
/// within `slack_m` of it, grouped greedily (farthest first) into corners [`RIM_CORNER_M`]
/// apart, each represented by its farthest point. Farthest first; empty for no points.
pub fn tied_corners<T: Copy>(points: &[RimPoint<T>], slack_m: f64) -> Vec<RimPoint<T>> {
    let far = points
        .iter()
        .map(|p| p.dist_m)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut tied: Vec<RimPoint<T>> = points
        .iter()
        .copied()
        .filter(|p| p.dist_m >= (RIM_TIE * far).min(far - slack_m))
        .collect();
    tied.sort_by(|a, b| b.dist_m.total_cmp(&a.dist_m));
    let mut corners: Vec<RimPoint<T>> = Vec::new();
    for p in tied {
        if corners
            .iter()
            .all(|c| (c.xy[0] - p.xy[0]).hypot(c.xy[1] - p.xy[1]) > RIM_CORNER_M)
        {
            corners.push(p);
        }
    }
    corners
}

/// The rim anchor among tied corners: the one nearest the robot base (the world origin), so a
/// symmetric part has one answer. `None` for no corners.
pub fn nearest_base<T: Copy>(corners: &[RimPoint<T>]) -> Option<RimPoint<T>> {
    corners
        .iter()
        .copied()
        .min_by(|a, b| a.xy[0].hypot(a.xy[1]).total_cmp(&b.xy[0].hypot(b.xy[1])))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(id: usize, x: f64, y: f64, d: f64) -> RimPoint<usize> {
        RimPoint {
            id,
            xy: [x, y],
            dist_m: d,
        }
    }

    #[test]
    fn a_point_within_the_pixel_slack_ties_though_it_is_outside_two_percent() {
        // 0.975 of the farthest: outside RIM_TIE, inside a 1.5 mm slack at 60 mm.
        let pts = [p(0, 0.5, 0.0, 0.060), p(1, 0.4, 0.0, 0.0585)];
        assert_eq!(tied_corners(&pts, 0.0).len(), 1);
        let both = tied_corners(&pts, 0.0015);
        assert_eq!(both.iter().map(|c| c.id).collect::<Vec<_>>(), [0, 1]);
        assert_eq!(nearest_base(&both).map(|c| c.id), Some(1));
    }

    #[test]
    fn tied_points_closer_than_a_corner_are_one_represented_by_the_farthest() {
        let pts = [
            p(0, 0.500, 0.0, 0.0599),
            p(1, 0.505, 0.0, 0.0600),
            p(2, 0.300, 0.0, 0.0599),
        ];
        let c = tied_corners(&pts, 0.0);
        assert_eq!(c.iter().map(|c| c.id).collect::<Vec<_>>(), [1, 2]);
        assert_eq!(nearest_base(&c).map(|c| c.id), Some(2));
        assert!(nearest_base::<usize>(&[]).is_none());
        assert!(tied_corners::<usize>(&[], 0.001).is_empty());
    }
}
