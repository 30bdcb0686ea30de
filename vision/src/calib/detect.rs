//! The board's inner corners in a colour image, in the board's order (row by row from its
//! origin corner), at sub-pixel precision.
//!
//! Corners are saddle points of the smoothed brightness: where `I_xy² − I_xx·I_yy` peaks (an
//! X-junction of two dark and two light squares; edges score zero, blobs negative). Each peak
//! is refined where the window's gradients are orthogonal to the lines from it (the method of
//! OpenCV's `cornerSubPix`). The grid is grown from a seed corner by predicting each
//! neighbour one local step away, so perspective and scattered false corners do not matter;
//! it must come out exactly `cols × rows`. The face seen from the front fixes the handedness
//! and the outer squares' colours the half turn ([`Board::is_black`]). Pixel coordinates are
//! those of [`crate::camera::PinholeCamera::project`]: pixel `u` spans `u..u+1`.

use super::pnp::{apply, homography};
use super::Board;
use crate::image::RgbImage;
use nalgebra::{Matrix2, Point2, Vector2};
use std::collections::{BTreeMap, VecDeque};

/// Gaussian smoothing before the saddle response (px).
const SIGMA_PX: f64 = 1.2;
/// A peak must reach this fraction of the image's strongest response. An ideal X-junction
/// scores four times what the corner of one dark square on light (an L) does, so the outer
/// squares' corners against the border stay out.
const RESPONSE_FRACTION: f32 = 0.45;
/// Peaks closer than this are one (px).
const NMS_RADIUS: i64 = 4;
/// Half-size of the sub-pixel window (px); squares must be larger than twice this.
const REFINE_RADIUS: i64 = 4;
/// More candidates than this is not a board scene.
const MAX_CANDIDATES: usize = 3000;
/// A neighbour is accepted within this fraction of the local step from its prediction.
const MATCH_FRACTION: f64 = 0.3;
/// Seeds tried before giving up.
const SEEDS: usize = 12;

/// Why the board was not found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// The image buffer does not match its size.
    #[error("image of {width}×{height} with {len} bytes (need {need})")]
    Image {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes given.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
    /// No grid of the board's size among the corners found.
    #[error("no {cols} × {rows} corner grid among {candidates} corner candidates{detail}")]
    NotFound {
        /// Board corners along x.
        cols: usize,
        /// Board corners along y.
        rows: usize,
        /// Saddle points found.
        candidates: usize,
        /// The largest grid grown, if any.
        detail: String,
    },
    /// The outer squares do not tell the board's origin (lighting, or not this board).
    #[error("the board's outer squares look alike ({origin:.2} vs {far:.2} brightness): cannot tell its origin corner")]
    Ambiguous {
        /// Brightness outside the origin corner.
        origin: f64,
        /// Brightness outside the last corner.
        far: f64,
    },
}

/// The board's inner corners in `img`, index `j · cols + i` as [`Board::corners`].
pub fn detect(img: &RgbImage, board: &Board) -> Result<Vec<Point2<f64>>, DetectError> {
    let (w, h) = (img.width as usize, img.height as usize);
    let need = w * h * 3;
    if img.data.len() != need || w < 16 || h < 16 {
        return Err(DetectError::Image {
            width: img.width,
            height: img.height,
            len: img.data.len(),
            need,
        });
    }
    let gray: Vec<f32> = img
        .data
        .chunks_exact(3)
        .map(|p| {
            (0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2])) / 255.0
        })
        .collect();
    let s = Plane::new(w, h, blur(&gray, w, h, SIGMA_PX));
    let candidates = saddles(&s);
    let not_found = |detail: String| DetectError::NotFound {
        cols: board.cols,
        rows: board.rows,
        candidates: candidates.len(),
        detail,
    };
    if candidates.len() > MAX_CANDIDATES {
        return Err(not_found(": too many to be a board scene".into()));
    }
    let mut pts: Vec<(Point2<f64>, f32)> = Vec::new();
    for (p, r) in &candidates {
        let Some(q) = refine(&s, *p) else { continue };
        if pts.iter().all(|(o, _)| (o - q).norm() > 2.0) {
            pts.push((q, *r));
        }
    }
    // Strongest first: the seeds.
    pts.sort_by(|a, b| b.1.total_cmp(&a.1));
    let pts: Vec<Point2<f64>> = pts.into_iter().map(|(p, _)| p).collect();
    let mut largest = 0;
    for seed in 0..pts.len().min(SEEDS) {
        match grow(&pts, seed, board) {
            Ok(grid) => return orient(&s, &pts, grid, board),
            Err(n) => largest = largest.max(n),
        }
    }
    Err(not_found(if largest > 0 {
        format!("; the largest grid grown had {largest} corners")
    } else {
        String::new()
    }))
}

/// A grey image plane.
struct Plane {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Plane {
    fn new(w: usize, h: usize, v: Vec<f32>) -> Self {
        Self { w, h, v }
    }

    fn at(&self, x: i64, y: i64) -> f32 {
        let x = x.clamp(0, self.w as i64 - 1) as usize;
        let y = y.clamp(0, self.h as i64 - 1) as usize;
        self.v[y * self.w + x]
    }

    /// Bilinear sample at continuous coordinates (pixel `u` spans `u..u+1`).
    fn sample(&self, p: &Point2<f64>) -> f64 {
        let (x, y) = (p.x - 0.5, p.y - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let v = |dx, dy| f64::from(self.at(x0 + dx, y0 + dy));
        (1.0 - fy) * ((1.0 - fx) * v(0, 0) + fx * v(1, 0))
            + fy * ((1.0 - fx) * v(0, 1) + fx * v(1, 1))
    }
}

/// Separable Gaussian blur, edges clamped.
fn blur(src: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|x| x / sum).collect();
    let rows = pass(src, w, h, &k, (1, 0));
    pass(&rows, w, h, &k, (0, 1))
}

/// One 1-D convolution with kernel `k` along `(dx, dy)`, edges clamped.
fn pass(src: &[f32], w: usize, h: usize, k: &[f32], (dx, dy): (i64, i64)) -> Vec<f32> {
    let r = (k.len() / 2) as i64;
    let mut out = vec![0.0f32; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let mut acc = 0.0;
            for (t, kv) in k.iter().enumerate() {
                let o = t as i64 - r;
                let xx = (x + o * dx).clamp(0, w as i64 - 1) as usize;
                let yy = (y + o * dy).clamp(0, h as i64 - 1) as usize;
                acc += kv * src[yy * w + xx];
            }
            out[y as usize * w + x as usize] = acc;
        }
    }
    out
}

/// Local maxima of the saddle response above the threshold, as pixel-centre points.
fn saddles(s: &Plane) -> Vec<(Point2<f64>, f32)> {
    let (w, h) = (s.w as i64, s.h as i64);
    let mut r = vec![0.0f32; s.w * s.h];
    let mut max = 0.0f32;
    for y in 2..h - 2 {
        for x in 2..w - 2 {
            let c = s.at(x, y);
            let ixx = s.at(x + 1, y) - 2.0 * c + s.at(x - 1, y);
            let iyy = s.at(x, y + 1) - 2.0 * c + s.at(x, y - 1);
            let ixy = (s.at(x + 1, y + 1) - s.at(x + 1, y - 1) - s.at(x - 1, y + 1)
                + s.at(x - 1, y - 1))
                / 4.0;
            let v = ixy * ixy - ixx * iyy;
            r[(y * w + x) as usize] = v;
            max = max.max(v);
        }
    }
    if max <= 0.0 {
        return Vec::new();
    }
    let thr = RESPONSE_FRACTION * max;
    let mut out = Vec::new();
    let n = NMS_RADIUS;
    for y in n..h - n {
        for x in n..w - n {
            let v = r[(y * w + x) as usize];
            if v < thr {
                continue;
            }
            let mut peak = true;
            'win: for dy in -n..=n {
                for dx in -n..=n {
                    let o = r[((y + dy) * w + x + dx) as usize];
                    // Ties go to the first in scan order.
                    if o > v || (o == v && (dy < 0 || (dy == 0 && dx < 0))) {
                        peak = false;
                        break 'win;
                    }
                }
            }
            if peak {
                out.push((Point2::new(x as f64 + 0.5, y as f64 + 0.5), v));
            }
        }
    }
    out
}

/// Sub-pixel corner: the point every gradient in the window is orthogonal to the line from,
/// in the least-squares sense, iterated; `None` when it wanders off (not a corner).
fn refine(s: &Plane, start: Point2<f64>) -> Option<Point2<f64>> {
    let mut q = start;
    for _ in 0..20 {
        let (cx, cy) = ((q.x - 0.5).round() as i64, (q.y - 0.5).round() as i64);
        let mut a = Matrix2::<f64>::zeros();
        let mut b = Vector2::<f64>::zeros();
        let r = REFINE_RADIUS;
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                let gx = f64::from(s.at(x + 1, y) - s.at(x - 1, y)) / 2.0;
                let gy = f64::from(s.at(x, y + 1) - s.at(x, y - 1)) / 2.0;
                let p = Vector2::new(x as f64 + 0.5, y as f64 + 0.5);
                let wgt = (-((p.x - q.x).powi(2) + (p.y - q.y).powi(2))
                    / (2.0 * (r as f64 / 1.5).powi(2)))
                .exp();
                let g = Vector2::new(gx, gy);
                let ggt = g * g.transpose() * wgt;
                a += ggt;
                b += ggt * p;
            }
        }
        let next = a.try_inverse().map(|inv| inv * b)?;
        let moved = (next - q.coords).norm();
        q = Point2::from(next);
        if (q - start).norm() > 3.0 || !q.x.is_finite() || !q.y.is_finite() {
            return None;
        }
        if moved < 1e-3 {
            break;
        }
    }
    Some(q)
}

/// Grows the corner grid from `pts[seed]`; the grid (grid coordinates → point index) when it
/// is the board's size, else how many corners it reached.
fn grow(
    pts: &[Point2<f64>],
    seed: usize,
    board: &Board,
) -> Result<BTreeMap<(i64, i64), usize>, usize> {
    let p0 = pts[seed];
    let mut near: Vec<(f64, usize)> = pts
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != seed)
        .map(|(k, p)| ((p - p0).norm(), k))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some(&(_, k1)) = near.first() else {
        return Err(0);
    };
    let d1 = pts[k1] - p0;
    let Some(d2) = near
        .iter()
        .skip(1)
        .take(6)
        .map(|(_, k)| pts[*k] - p0)
        .find(|v| {
            let cos = v.dot(&d1) / (v.norm() * d1.norm());
            let ratio = v.norm() / d1.norm();
            cos.abs() < 0.5 && (0.5..2.0).contains(&ratio)
        })
    else {
        return Err(1);
    };
    let mut grid: BTreeMap<(i64, i64), usize> = BTreeMap::new();
    let mut owner: Vec<Option<(i64, i64)>> = vec![None; pts.len()];
    grid.insert((0, 0), seed);
    owner[seed] = Some((0, 0));
    let mut queue = VecDeque::from([((0i64, 0i64), d1, d2)]);
    let limit = 4 * board.len();
    while let Some(((i, j), d1, d2)) = queue.pop_front() {
        let p = pts[grid[&(i, j)]];
        let tol = MATCH_FRACTION * d1.norm().min(d2.norm());
        for (di, dj, step) in [(1, 0, d1), (-1, 0, -d1), (0, 1, d2), (0, -1, -d2)] {
            let at = (i + di, j + dj);
            if grid.contains_key(&at) {
                continue;
            }
            let pred = p + step;
            let found = pts
                .iter()
                .enumerate()
                .map(|(k, q)| ((q - pred).norm(), k))
                .filter(|(d, _)| *d < tol)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let Some((_, k)) = found else { continue };
            if owner[k].is_some() {
                // One corner at two grid places: the steps went wrong.
                return Err(grid.len());
            }
            owner[k] = Some(at);
            grid.insert(at, k);
            if grid.len() > limit {
                return Err(grid.len());
            }
            let actual = pts[k] - p;
            let (n1, n2) = if di != 0 {
                (actual * di as f64, d2)
            } else {
                (d1, actual * dj as f64)
            };
            queue.push_back((at, n1, n2));
        }
    }
    let (i0, i1) = bounds(grid.keys().map(|k| k.0));
    let (j0, j1) = bounds(grid.keys().map(|k| k.1));
    let (gw, gh) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
    let full = grid.len() == gw * gh;
    let sized = (gw, gh) == (board.cols, board.rows) || (gw, gh) == (board.rows, board.cols);
    if !(full && sized) {
        return Err(grid.len());
    }
    Ok(grid
        .into_iter()
        .map(|((i, j), k)| ((i - i0, j - j0), k))
        .collect())
}

fn bounds(v: impl Iterator<Item = i64>) -> (i64, i64) {
    v.fold((i64::MAX, i64::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)))
}

/// Puts a grown grid in the board's order: axes assigned by size, handedness by the face seen
/// from the front, the half turn by the outer squares' colours.
fn orient(
    s: &Plane,
    pts: &[Point2<f64>],
    grid: BTreeMap<(i64, i64), usize>,
    board: &Board,
) -> Result<Vec<Point2<f64>>, DetectError> {
    let (c, r) = (board.cols as i64, board.rows as i64);
    let gw = grid.keys().map(|k| k.0).max().unwrap_or(0) + 1;
    // Board (i, j) → grown-grid coordinates, then corrected step by step.
    let mut map: Box<dyn Fn(i64, i64) -> (i64, i64)> = if gw == c {
        Box::new(|i, j| (i, j))
    } else {
        Box::new(|i, j| (j, i))
    };
    let at = |m: &dyn Fn(i64, i64) -> (i64, i64), i, j| pts[grid[&m(i, j)]];
    let (o, di, dj) = (at(&*map, 0, 0), at(&*map, 1, 0), at(&*map, 0, 1));
    let (a, b) = (di - o, dj - o);
    // Seen from its front, the board's x turns to its y clockwise in the image (v down).
    if a.x * b.y - a.y * b.x > 0.0 {
        let prev = map;
        map = Box::new(move |i, j| prev(i, r - 1 - j));
    }
    let ordered = |m: &dyn Fn(i64, i64) -> (i64, i64)| -> Vec<Point2<f64>> {
        (0..r)
            .flat_map(|j| (0..c).map(move |i| (i, j)))
            .map(|(i, j)| at(m, i, j))
            .collect()
    };
    let corners = ordered(&*map);
    let ij: Vec<Point2<f64>> = (0..r)
        .flat_map(|j| (0..c).map(move |i| Point2::new(i as f64, j as f64)))
        .collect();
    let brightness = |h: &nalgebra::Matrix3<f64>, p: Point2<f64>| {
        let mut acc = 0.0;
        for (dx, dy) in [
            (0.0, 0.0),
            (0.15, 0.0),
            (-0.15, 0.0),
            (0.0, 0.15),
            (0.0, -0.15),
        ] {
            acc += apply(h, &Point2::new(p.x + dx, p.y + dy)).map_or(f64::NAN, |q| s.sample(&q));
        }
        acc / 5.0
    };
    let Some(h) = homography(&ij, &corners) else {
        return Err(DetectError::Ambiguous {
            origin: f64::NAN,
            far: f64::NAN,
        });
    };
    let origin = brightness(&h, Point2::new(-0.5, -0.5));
    let far = brightness(&h, Point2::new(c as f64 - 0.5, r as f64 - 0.5));
    let contrast = (origin - far).abs();
    if contrast.is_nan() || contrast <= 0.1 {
        return Err(DetectError::Ambiguous { origin, far });
    }
    if origin < far {
        return Ok(corners);
    }
    let prev = map;
    let turned: Box<dyn Fn(i64, i64) -> (i64, i64)> =
        Box::new(move |i, j| prev(c - 1 - i, r - 1 - j));
    Ok(ordered(&*turned))
}
