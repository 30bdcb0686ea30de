//! Where the part lies in a shot, so that augmentation can turn it about its own centre: a
//! part lies on the table at any yaw, and five shots show five; the frames it will be seen in
//! show all. The footprint comes from the depth (the model input's height channel), not from
//! the label, which for Back is a point on the rim.

use agile_shared::anchor::{DOWNSAMPLE, HEIGHT_SCALE_M, INPUT_H, INPUT_W};

/// A cell stands on the part when it is this high above the table (m): the shot importer's
/// visibility threshold, low enough for 0.8 mm sheet parts ([`super::shots`]).
const PART_HEIGHT_M: f64 = 0.0005;
/// Components with a cell within this many cells of the label's are the part's candidates
/// (a ring's Front label lies in its hole, a few cells from the material).
const SEARCH_CELLS: i64 = 12;
/// Fewer cells than this is depth noise, not a part.
const MIN_CELLS: usize = 12;
/// Margin around the farthest cell of the part (camera px): a cell's corner, and a little of
/// the table, so that the turned disc takes the whole part and its edge.
const MARGIN_PX: f64 = 6.0;

/// The disc a part lies in (camera px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// The centre of the part's cells.
    pub centre_px: [f64; 2],
    /// The radius about the centre that holds every cell of the part, with a margin.
    pub radius_px: f64,
}

impl Footprint {
    /// The part's footprint near `label_px` from the height channel `height` (`INPUT_H` ×
    /// `INPUT_W`, in [`HEIGHT_SCALE_M`] units): the largest 8-connected set of cells standing
    /// on the part with a cell near the label. `None` when there is none.
    pub fn find(height: &[f32], label_px: [f64; 2]) -> Option<Self> {
        if height.len() != INPUT_H * INPUT_W {
            return None;
        }
        let on = |i: usize| f64::from(height[i]) * HEIGHT_SCALE_M >= PART_HEIGHT_M;
        let scale = DOWNSAMPLE as f64;
        let (lx, ly) = (
            (label_px[0] / scale).floor() as i64,
            (label_px[1] / scale).floor() as i64,
        );
        let mut seen = vec![false; height.len()];
        let mut best: Vec<usize> = Vec::new();
        for y in (ly - SEARCH_CELLS).max(0)..=(ly + SEARCH_CELLS).min(INPUT_H as i64 - 1) {
            for x in (lx - SEARCH_CELLS).max(0)..=(lx + SEARCH_CELLS).min(INPUT_W as i64 - 1) {
                let i = y as usize * INPUT_W + x as usize;
                if seen[i] || !on(i) {
                    continue;
                }
                let component = flood(i, &on, &mut seen);
                if component.len() > best.len() {
                    best = component;
                }
            }
        }
        if best.len() < MIN_CELLS {
            return None;
        }
        // Cell centres in camera pixels.
        let px = |i: usize| {
            [
                ((i % INPUT_W) as f64 + 0.5) * scale,
                ((i / INPUT_W) as f64 + 0.5) * scale,
            ]
        };
        let n = best.len() as f64;
        let (sx, sy) = best.iter().fold((0.0, 0.0), |(sx, sy), &i| {
            let [x, y] = px(i);
            (sx + x, sy + y)
        });
        let centre = [sx / n, sy / n];
        let far = best
            .iter()
            .map(|&i| {
                let [x, y] = px(i);
                (x - centre[0]).hypot(y - centre[1])
            })
            .fold(0.0, f64::max);
        Some(Self {
            centre_px: centre,
            radius_px: far + scale * std::f64::consts::FRAC_1_SQRT_2 + MARGIN_PX,
        })
    }

    /// Where the point `p` goes when the part turns by `angle` (radians, image axes).
    pub fn turn(&self, p: [f64; 2], angle: f64) -> [f64; 2] {
        let [cx, cy] = self.centre_px;
        let (c, s) = (angle.cos(), angle.sin());
        let (u, v) = (p[0] - cx, p[1] - cy);
        [c * u - s * v + cx, s * u + c * v + cy]
    }

    /// Where the pixel shown at `p` comes from when the part has turned by `angle`: inside
    /// the disc, the point turned back; outside, `p` itself.
    pub fn source(&self, p: [f64; 2], angle: f64) -> [f64; 2] {
        let [cx, cy] = self.centre_px;
        if (p[0] - cx).hypot(p[1] - cy) > self.radius_px {
            p
        } else {
            self.turn(p, -angle)
        }
    }
}

/// The 8-connected cells standing on a part from `start`, marking them seen.
fn flood(start: usize, on: &dyn Fn(usize) -> bool, seen: &mut [bool]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut stack = vec![start];
    seen[start] = true;
    while let Some(i) = stack.pop() {
        out.push(i);
        let (x, y) = ((i % INPUT_W) as i64, (i / INPUT_W) as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= INPUT_W as i64 || ny >= INPUT_H as i64 {
                    continue;
                }
                let j = ny as usize * INPUT_W + nx as usize;
                if !seen[j] && on(j) {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code may panic

    use super::*;

    /// A height channel with a disc of `r_cells` cells at `(cx, cy)` (cells) standing 3 mm,
    /// a hole of `hole` cells in it, and single noise cells elsewhere.
    fn ring(cx: f64, cy: f64, r: f64, hole: f64) -> Vec<f32> {
        let mut h = vec![0f32; INPUT_H * INPUT_W];
        for y in 0..INPUT_H {
            for x in 0..INPUT_W {
                let d = (x as f64 + 0.5 - cx).hypot(y as f64 + 0.5 - cy);
                if d <= r && d >= hole {
                    h[y * INPUT_W + x] = (0.003 / HEIGHT_SCALE_M) as f32;
                }
            }
        }
        // Depth noise on bare table away from the part: isolated cells just over the
        // threshold.
        for i in (0..h.len()).step_by(97) {
            let d = ((i % INPUT_W) as f64 + 0.5 - cx).hypot((i / INPUT_W) as f64 + 0.5 - cy);
            if d > r + 2.0 {
                h[i] = (0.0006 / HEIGHT_SCALE_M) as f32;
            }
        }
        h
    }

    #[test]
    fn a_rings_footprint_is_found_from_a_label_in_its_hole_or_on_its_rim() {
        let h = ring(80.0, 60.0, 7.0, 3.0);
        let centre = [320.0, 240.0];
        for label in [centre, [320.0 + 27.0, 240.0]] {
            let f = Footprint::find(&h, label).unwrap();
            assert!((f.centre_px[0] - 320.0).abs() < 1.0, "{f:?}");
            assert!((f.centre_px[1] - 240.0).abs() < 1.0, "{f:?}");
            // The ring's outer edge is 28 px from its centre; the disc holds it, not much more.
            assert!(
                f.radius_px >= 28.0 && f.radius_px <= 28.0 + 4.0 + MARGIN_PX,
                "{f:?}"
            );
        }
    }

    #[test]
    fn bare_table_has_no_footprint() {
        let h = ring(80.0, 60.0, 0.0, 0.0);
        assert_eq!(Footprint::find(&h, [320.0, 240.0]), None);
        assert_eq!(
            Footprint::find(&h[1..], [320.0, 240.0]),
            None,
            "a short channel"
        );
    }

    #[test]
    fn turning_keeps_the_centre_and_source_undoes_turn_inside_the_disc_only() {
        let f = Footprint {
            centre_px: [100.0, 50.0],
            radius_px: 20.0,
        };
        assert_eq!(f.turn([100.0, 50.0], 1.0), [100.0, 50.0]);
        let q = f.turn([110.0, 50.0], std::f64::consts::FRAC_PI_2);
        assert!(
            (q[0] - 100.0).abs() < 1e-9 && (q[1] - 60.0).abs() < 1e-9,
            "{q:?}"
        );
        let back = f.source(q, std::f64::consts::FRAC_PI_2);
        assert!((back[0] - 110.0).abs() < 1e-9 && (back[1] - 50.0).abs() < 1e-9);
        assert_eq!(
            f.source([200.0, 50.0], 1.0),
            [200.0, 50.0],
            "outside the disc"
        );
    }
}
