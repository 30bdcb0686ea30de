//! The table in a depth frame, as a plane. The model's height channel is the height above the
//! table; a camera looking straight down sees the table at one depth (the median valid depth is
//! it), but a tilted one sees it recede across the image, and a single depth would read the near
//! side as a slab and the far side as a pit.
//!
//! Seen through a pinhole camera, a plane's inverse depth is affine in pixel coordinates:
//! `1/z = a·u + b·v + c`. The fit starts from the median (a level plane), keeps the samples
//! within [`INLIER_M`] of the current plane — the table, not the part on it — and fits `a`, `b`
//! to them by least squares, three times over. The level `c` is then the median of what is left
//! (`1/z − a·u − b·v`), so a level table gives back the median's plane up to the fitted slope's
//! noise (a plane within half a depth unit of level is taken as level: the median exactly), and the
//! part, a minority of the samples, moves the plane no more than it moved the median.

use nalgebra::{Matrix3, Vector3};

/// Samples farther than this from the plane (along the ray, m) are not the table.
pub const INLIER_M: f64 = 0.01;
/// Fit rounds.
const ROUNDS: usize = 3;
/// Fewer inliers than this leave the plane level at the median.
const MIN_INLIERS: usize = 100;

/// The table's depth over the image: `1/z = a·u + b·v + c` in raw depth units, pixel coordinates
/// (`u` to the right, `v` down, at pixel centres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlane {
    a: f64,
    b: f64,
    c: f64,
}

/// One depth sample: pixel centre and raw depth.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Column (px).
    pub u: f64,
    /// Row (px).
    pub v: f64,
    /// Depth (raw units).
    pub depth: f64,
}

impl TablePlane {
    /// A level table at `depth` (raw units).
    pub fn level(depth: f64) -> Self {
        Self {
            a: 0.0,
            b: 0.0,
            c: 1.0 / depth,
        }
    }

    /// The plane of the table in `samples` (valid depths only), starting level at `median`
    /// (their median depth, raw units); `unit_m` is metres per raw unit.
    pub fn fit(samples: &[Sample], median: f64, unit_m: f64) -> Self {
        let mut plane = Self::level(median);
        let tol = INLIER_M / unit_m;
        for _ in 0..ROUNDS {
            let inliers = || {
                samples
                    .iter()
                    .filter(move |s| (s.depth - plane.depth_at(s.u, s.v)).abs() <= tol)
            };
            let (mut m, mut r, mut n) = (Matrix3::zeros(), Vector3::zeros(), 0usize);
            for s in inliers() {
                let x = Vector3::new(s.u, s.v, 1.0);
                m += x * x.transpose();
                r += x / s.depth;
                n += 1;
            }
            let Some(abc) = (n >= MIN_INLIERS).then(|| m.lu().solve(&r)).flatten() else {
                return plane;
            };
            let slope = Self {
                a: abc.x,
                b: abc.y,
                c: abc.z,
            };
            if !slope.depth_at(0.0, 0.0).is_finite() {
                return plane;
            }
            // Level at the median of the inliers' residuals (as the median levelled a flat one).
            let mut level: Vec<f64> = inliers()
                .map(|s| 1.0 / s.depth - slope.a * s.u - slope.b * s.v)
                .collect();
            let mid = level.len() / 2;
            let c = *level.select_nth_unstable_by(mid, f64::total_cmp).1;
            plane = Self { c, ..slope };
        }
        plane.or_level(median)
    }

    /// `self`, or the level plane at `median` when `self` departs from it by less than half a
    /// depth unit anywhere in a 640×480 image: a slope below the depth's quantum is noise, and
    /// the median is then the table exactly as before the fit.
    fn or_level(self, median: f64) -> Self {
        let corners = [(0.0, 0.0), (640.0, 0.0), (0.0, 480.0), (640.0, 480.0)];
        let level = corners
            .iter()
            .all(|&(u, v)| (self.depth_at(u, v) - median).abs() < 0.5);
        if level {
            Self::level(median)
        } else {
            self
        }
    }

    /// The table's depth at pixel `(u, v)` (raw units).
    pub fn depth_at(&self, u: f64, v: f64) -> f64 {
        1.0 / (self.a * u + self.b * v + self.c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table seen by a camera pitched about its x axis: inverse depth grows down the image.
    fn tilted(b: f64, c: f64) -> Vec<Sample> {
        let mut out = Vec::new();
        for v in (0..480).step_by(7) {
            for u in (0..640).step_by(7) {
                let (u, v) = (u as f64 + 0.5, v as f64 + 0.5);
                let mut depth = 1.0 / (b * v + c);
                // A 20 mm part in a corner of the view.
                if (400.0..480.0).contains(&u) && (50.0..120.0).contains(&v) {
                    depth -= 20.0;
                }
                out.push(Sample {
                    u,
                    v,
                    depth: depth.round(),
                });
            }
        }
        out
    }

    #[test]
    fn a_receding_table_is_found_across_the_image_and_the_part_left_out() {
        // 600 mm at the top row, 800 mm at the bottom.
        let (c, b) = (1.0 / 600.0, (1.0 / 800.0 - 1.0 / 600.0) / 480.0);
        let samples = tilted(b, c);
        let mut d: Vec<f64> = samples.iter().map(|s| s.depth).collect();
        let mid = d.len() / 2;
        let median = *d.select_nth_unstable_by(mid, f64::total_cmp).1;
        let p = TablePlane::fit(&samples, median, 0.001);
        for (u, v) in [(10.0, 10.0), (320.0, 240.0), (630.0, 470.0), (440.0, 80.0)] {
            let truth = 1.0 / (b * v + c);
            assert!(
                (p.depth_at(u, v) - truth).abs() < 1.0,
                "({u}, {v}): {}",
                p.depth_at(u, v)
            );
        }
    }

    #[test]
    fn a_level_table_keeps_the_median() {
        let samples = tilted(0.0, 1.0 / 700.0);
        let p = TablePlane::fit(&samples, 700.0, 0.001);
        for (u, v) in [(0.5, 0.5), (639.5, 479.5)] {
            assert!(
                (p.depth_at(u, v) - 700.0).abs() < 1e-6,
                "{}",
                p.depth_at(u, v)
            );
        }
        // Too few samples to fit: level at the median.
        assert_eq!(
            TablePlane::fit(&samples[..50], 700.0, 0.001),
            TablePlane::level(700.0)
        );
    }
}
