//! Segmenting a part from depth: heights above the table plane, smoothed where asked, and the
//! part connected to a pixel. The edge's perception measures a part on this mask, and few-shot
//! adaptation takes a shot's part from it, so both see the same pixels of a part.

use crate::camera::MountedCamera;
use nalgebra::Point2;

/// Heights above the table (m) at or above this count as part, after a 5×5 mean (which brings
/// the D435's ~1.3 mm noise at 0.7 m down to ~0.3 mm).
pub const MIN_HEIGHT_M: f64 = 0.0008;
/// Radius (px) around the anchor searched for the part.
const SEED_RADIUS_PX: i64 = 16;

/// Heights above the camera's table ([`MountedCamera::table`]) of every pixel (NaN where depth is
/// missing).
pub fn height_map(depth: &[u16], cam: &MountedCamera) -> Vec<f64> {
    (0..depth.len())
        .map(|i| pixel_height(depth, cam, i))
        .collect()
}

/// Height above the table plane of pixel `i` (row-major; NaN where depth is missing).
fn pixel_height(depth: &[u16], cam: &MountedCamera, i: usize) -> f64 {
    let intr = &cam.intrinsics;
    let w = intr.width as usize;
    match intr.depth_m(depth[i]) {
        Some(z) => {
            let px = Point2::new((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            cam.table.height_of(&cam.deproject_world(&px, z))
        }
        None => f64::NAN,
    }
}

/// Not computed yet (a height is finite or NaN, never infinite).
const UNSET: f64 = f64::INFINITY;

/// The 5×5 mean of heights over valid samples (NaN where a window has none), computed where
/// the segmentation asks and kept: the part and its border are a few thousand of the frame's
/// 307,200 pixels, and a whole-frame map was most of the perception stage's time
/// (docs/perception.md). Each value is the one a whole-frame pass gives, bit for bit (the same
/// samples summed in the same order).
pub struct Heights<'a> {
    depth: &'a [u16],
    cam: &'a MountedCamera,
    w: usize,
    h: usize,
    raw: Vec<f64>,
    smooth: Vec<f64>,
}

impl<'a> Heights<'a> {
    /// Image width (px).
    pub fn width(&self) -> usize {
        self.w
    }

    /// Image height (px).
    pub fn height(&self) -> usize {
        self.h
    }

    /// Heights of `depth` (`w`×`h`) seen by `cam`, none computed yet.
    pub fn new(depth: &'a [u16], cam: &'a MountedCamera, w: usize, h: usize) -> Self {
        Self {
            depth,
            cam,
            w,
            h,
            raw: vec![UNSET; w * h],
            smooth: vec![UNSET; w * h],
        }
    }

    fn raw(&mut self, i: usize) -> f64 {
        if self.raw[i] == UNSET {
            self.raw[i] = pixel_height(self.depth, self.cam, i);
        }
        self.raw[i]
    }

    /// The smoothed height at pixel `i`.
    pub fn at(&mut self, i: usize) -> f64 {
        if self.smooth[i] == UNSET {
            let (w, h) = (self.w, self.h);
            let (x, y) = (i % w, i / w);
            let (mut s, mut n) = (0.0, 0u32);
            for yy in y.saturating_sub(2)..(y + 3).min(h) {
                for xx in x.saturating_sub(2)..(x + 3).min(w) {
                    let v = self.raw(yy * w + xx);
                    if v.is_finite() {
                        s += v;
                        n += 1;
                    }
                }
            }
            self.smooth[i] = if n > 0 { s / f64::from(n) } else { f64::NAN };
        }
        self.smooth[i]
    }

    /// Whether pixel `i` stands at least `min_h` above the table.
    pub fn above(&mut self, i: usize, min_h: f64) -> bool {
        let v = self.at(i);
        v.is_finite() && v >= min_h
    }
}

/// The part standing above the table near a pixel, as the edge segments it.
pub struct Top<'a> {
    /// The heights, as far as segmenting computed them (more can be asked).
    pub heights: Heights<'a>,
    /// Mask pixels (row-major indices).
    pub mask: Vec<usize>,
    /// Per-pixel membership of [`Top::mask`].
    pub in_mask: Vec<bool>,
    /// Median height of the part's first, noise-floor mask (m).
    pub part_h: f64,
    /// The height the mask was cut at (m): half the part's, at least [`MIN_HEIGHT_M`].
    pub level: f64,
}

/// The part connected to the pixel nearest `px` that stands above the table; `None` when
/// nothing does within the seed radius, or `depth` is not the camera's size. First a pass at the
/// noise floor, then again at half the part's height: a box-filtered step crosses half its
/// height exactly at the edge, so the mask neither grows nor shrinks.
pub fn top<'a>(depth: &'a [u16], cam: &'a MountedCamera, px: [f64; 2]) -> Option<Top<'a>> {
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    if depth.len() != w * h {
        return None;
    }
    let mut heights = Heights::new(depth, cam, w, h);
    let (au, av) = (px[0].floor() as i64, px[1].floor() as i64);
    let (first, _) = flood(&mut heights, au, av, MIN_HEIGHT_M)?;
    let part_h = median(first.iter().map(|&i| heights.at(i)).collect()).unwrap_or(MIN_HEIGHT_M);
    let level = (0.5 * part_h).max(MIN_HEIGHT_M);
    let (mask, in_mask) = flood(&mut heights, au, av, level)?;
    Some(Top {
        heights,
        mask,
        in_mask,
        part_h,
        level,
    })
}

/// A connected patch above the height threshold smaller than this (px) is depth noise, not a
/// part: the 5×5 mean leaves such specks barely over the noise floor (a ring's hole showed one
/// of 2 px, 0.9 mm high), while a part covers over a hundred (the catalog's smallest top,
/// 16 × 11 mm, about 130 px from the cell's camera; a 5 mm square still about 20).
pub const MIN_PART_PX: usize = 16;

/// Pixels connected to the one nearest `(au, av)` whose height is at least `min_h`, skipping
/// specks of fewer than [`MIN_PART_PX`] pixels (the next nearest pixel above `min_h` is tried);
/// `None` when no patch of that size lies within the seed radius.
pub fn flood(
    heights: &mut Heights<'_>,
    au: i64,
    av: i64,
    min_h: f64,
) -> Option<(Vec<usize>, Vec<bool>)> {
    let (w, h) = (heights.w, heights.h);
    // Candidate seeds nearest first; among equally near ones, in scan order (a stable sort).
    let mut seeds: Vec<(i64, usize)> = Vec::new();
    for dy in -SEED_RADIUS_PX..=SEED_RADIUS_PX {
        for dx in -SEED_RADIUS_PX..=SEED_RADIUS_PX {
            let (x, y) = (au + dx, av + dy);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            let i = y as usize * w + x as usize;
            if heights.above(i, min_h) {
                seeds.push((dx * dx + dy * dy, i));
            }
        }
    }
    seeds.sort_by_key(|&(d2, _)| d2);
    let mut in_mask = vec![false; w * h];
    let mut specks: Vec<usize> = Vec::new();
    for (_, start) in seeds {
        if in_mask[start] {
            continue;
        }
        let mask = grow(heights, &mut in_mask, start, min_h);
        if mask.len() >= MIN_PART_PX {
            // Specks are not connected to the part: clearing them leaves its mask exact.
            for i in specks {
                in_mask[i] = false;
            }
            return Some((mask, in_mask));
        }
        specks.extend(mask);
    }
    None
}

/// The pixels connected to `start` at or above `min_h`, marked in `in_mask`.
fn grow(heights: &mut Heights<'_>, in_mask: &mut [bool], start: usize, min_h: f64) -> Vec<usize> {
    let (w, h) = (heights.w, heights.h);
    let mut stack = vec![start];
    let mut mask = Vec::new();
    in_mask[start] = true;
    while let Some(i) = stack.pop() {
        mask.push(i);
        let (x, y) = (i % w, i / w);
        let neighbours = [
            (x > 0).then(|| i - 1),
            (x + 1 < w).then(|| i + 1),
            (y > 0).then(|| i - w),
            (y + 1 < h).then(|| i + w),
        ];
        for j in neighbours.into_iter().flatten() {
            if !in_mask[j] && heights.above(j, min_h) {
                in_mask[j] = true;
                stack.push(j);
            }
        }
    }
    mask
}

/// The median of `v` (the upper one of an even count); `None` when empty.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeCamera;
    use nalgebra::Vector3;

    /// The whole-frame pass the lazy heights replace: every pixel's height, then the 5×5 mean.
    fn whole_frame(depth: &[u16], cam: &MountedCamera, w: usize, h: usize) -> Vec<f64> {
        let raw = height_map(depth, cam);
        let mut out = vec![f64::NAN; raw.len()];
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut n) = (0.0, 0u32);
                for yy in y.saturating_sub(2)..(y + 3).min(h) {
                    for xx in x.saturating_sub(2)..(x + 3).min(w) {
                        let v = raw[yy * w + xx];
                        if v.is_finite() {
                            s += v;
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    out[y * w + x] = s / f64::from(n);
                }
            }
        }
        out
    }

    /// A frame of `w`×`h` depths: `inside(x, y)` on the block x 200..260, y 100..180,
    /// `outside(x, y)` elsewhere.
    fn block(
        w: usize,
        h: usize,
        inside: impl Fn(usize, usize) -> u16,
        outside: impl Fn(usize, usize) -> u16,
    ) -> Vec<u16> {
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (200..260).contains(&x) && (100..180).contains(&y) {
                    inside(x, y)
                } else {
                    outside(x, y)
                }
            })
            .collect()
    }

    fn overhead_camera() -> (MountedCamera, usize, usize) {
        let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.5, 0.0, 0.7));
        let (w, h) = (
            cam.intrinsics.width as usize,
            cam.intrinsics.height as usize,
        );
        (cam, w, h)
    }

    #[test]
    fn heights_asked_pixel_by_pixel_equal_a_whole_frame_pass_bit_for_bit() {
        let (cam, w, h) = overhead_camera();
        // A table at 0.7 m with a raised block, holes where depth is missing, and some texture.
        let missing = |x: usize, y: usize| (x * 7 + y * 13).is_multiple_of(29) || (x < 3 && y < 3);
        let depth = block(
            w,
            h,
            |x, y| {
                if missing(x, y) {
                    0
                } else {
                    680 + ((x + y) % 3) as u16
                }
            },
            |x, y| {
                if missing(x, y) {
                    0
                } else {
                    700 + ((x * y) % 2) as u16
                }
            },
        );
        let want = whole_frame(&depth, &cam, w, h);
        let mut lazy = Heights::new(&depth, &cam, w, h);
        // Corners, borders, the block's edge and its inside, in no particular order.
        for i in [
            0,
            w - 1,
            w * h - 1,
            (h - 1) * w,
            1,
            w + 1,
            140 * w + 199,
            140 * w + 200,
        ]
        .into_iter()
        .chain((0..w * h).step_by(997))
        {
            assert_eq!(lazy.at(i).to_bits(), want[i].to_bits(), "pixel {i}");
        }
    }

    #[test]
    fn top_cuts_a_block_at_half_its_height_along_its_edges() {
        let (cam, w, h) = overhead_camera();
        let depth = block(w, h, |_, _| 680, |_, _| 700);
        let t = top(&depth, &cam, [230.0, 140.0]).expect("the block is there");
        // 20 mm tall: cut at 10 mm, which the 5×5 mean crosses at the block's own edges.
        assert!((t.part_h - 0.020).abs() < 5e-4, "part height {}", t.part_h);
        assert!((t.level - 0.5 * t.part_h).abs() < 1e-12);
        // The block's 60×80 pixels, but for a few at its corners, which the 5×5 mean rounds.
        assert!(
            (60 * 80 - 16..=60 * 80).contains(&t.mask.len()),
            "{}",
            t.mask.len()
        );
        assert!(t.mask.iter().all(|&i| t.in_mask[i]
            && (200..260).contains(&(i % w))
            && (100..180).contains(&(i / w))));
        // Nothing stands above the table far from the block, nor in a frame of the wrong size.
        assert!(top(&depth, &cam, [30.0, 30.0]).is_none());
        assert!(top(&depth[1..], &cam, [230.0, 140.0]).is_none());
    }

    #[test]
    fn a_speck_of_depth_noise_in_a_rings_hole_is_passed_over_for_the_ring() {
        let (cam, w, h) = overhead_camera();
        // A 20 mm ring (the block with a hole) and, at the hole's centre, a 4×3 patch 2 mm
        // up: after the 5×5 mean, six pixels just under 1 mm, over the noise floor.
        let hole = |x: usize, y: usize| (218..243).contains(&x) && (115..165).contains(&y);
        let speck = |x: usize, y: usize| (229..233).contains(&x) && (139..142).contains(&y);
        let depth = block(
            w,
            h,
            |x, y| match (hole(x, y), speck(x, y)) {
                (true, true) => 698,
                (true, false) => 700,
                _ => 680,
            },
            |_, _| 700,
        );
        let mut heights = Heights::new(&depth, &cam, w, h);
        let (speck_mask, _) = {
            let mut in_mask = vec![false; w * h];
            let start = 140 * w + 230;
            assert!(
                heights.above(start, MIN_HEIGHT_M),
                "the speck stands over the floor"
            );
            (
                grow(&mut heights, &mut in_mask, start, MIN_HEIGHT_M),
                in_mask,
            )
        };
        assert!(
            (1..MIN_PART_PX).contains(&speck_mask.len()),
            "speck of {} px",
            speck_mask.len()
        );
        let t = top(&depth, &cam, [230.5, 140.5]).expect("the ring is there");
        assert!((t.part_h - 0.020).abs() < 5e-4, "part height {}", t.part_h);
        assert!(t.mask.len() > 60 * 80 - 25 * 50 - 200, "{}", t.mask.len());
        assert!(t
            .mask
            .iter()
            .all(|&i| !hole(i % w, i / w) || !speck(i % w, i / w)));
        assert!(speck_mask.iter().all(|&i| !t.in_mask[i]));
        // The speck alone, with no part near: nothing.
        let alone: Vec<u16> = (0..w * h)
            .map(|i| if speck(i % w, i / w) { 698 } else { 700 })
            .collect();
        assert!(top(&alone, &cam, [230.5, 140.5]).is_none());
    }
}
