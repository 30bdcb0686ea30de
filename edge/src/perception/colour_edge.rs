//! The part's outline from the colour image, near the depth mask's edge.
//!
//! On sheet under ~3 mm the depth mask's edge is ragged: the step is a few noise σ tall, the
//! 5×5 mean that tames the noise rounds corners off, and metal drops depth near its edges. The
//! colour image, registered to depth, has none of that: where the part's top and the table
//! differ in colour, a pixel is one or the other. So pixels in a band either side of the depth
//! mask's edge are told apart by colour, learned per frame from pixels the depth mask is sure
//! of (inside it, and on the table beyond it), and only when that frame's colours prove
//! separable on those same pixels; otherwise the caller keeps the depth outline.

/// Pixels this far (chessboard steps) either side of the depth mask's edge are decided by colour.
const BAND_PX: u32 = 3;
/// Part samples come from this ring inside the mask, table samples from the ring outside.
const SAMPLE_RING: (u32, u32) = (BAND_PX + 1, BAND_PX + 5);
/// At most this many samples per class (every k-th of the ring).
const MAX_SAMPLES: usize = 256;
/// Fewer samples than this of either class: no colour outline.
const MIN_SAMPLES: usize = 24;
/// Nearest samples of each class a pixel's colour is compared with.
const K: usize = 3;
/// The range of brightness a table sample may be scaled by to match a pixel: from the deepest
/// shadow a part casts under the randomised lights (ambient over ambient plus light, about a
/// third) to a little brighter than the samples' own texture.
const SHADOW_SCALE: (f64, f64) = (0.3, 1.05);
/// The samples, each classified by the others, must come out right at least this often for the
/// frame's colours to be trusted.
const MIN_SELF_ACCURACY: f64 = 0.99;

/// The colour-refined mask's outline: for each mask pixel and each 4-neighbour outside it, the
/// point midway between their centres (pixel coordinates, pixel `i`'s centre at `i % w + 0.5`).
/// `None` when the frame's part and table colours cannot be told apart reliably.
pub(crate) fn outline(
    rgb: &[u8],
    w: usize,
    h: usize,
    mask: &[usize],
    in_mask: &[bool],
) -> Option<Vec<[f64; 2]>> {
    if rgb.len() != w * h * 3 || in_mask.len() != w * h || mask.is_empty() {
        return None;
    }
    let reach = SAMPLE_RING.1 as usize + 1;
    let bbox = bounding_box(mask, w, h, reach);
    let dist = edge_distance(in_mask, w, &bbox);
    let colour = |i: usize| [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]].map(f64::from);
    let ring = |inside: bool| {
        let idx: Vec<usize> = bbox
            .pixels(w)
            .filter(|&i| {
                in_mask[i] == inside
                    && (SAMPLE_RING.0..=SAMPLE_RING.1).contains(&dist[bbox.local(i, w)])
            })
            .collect();
        let step = idx.len().div_ceil(MAX_SAMPLES).max(1);
        idx.into_iter()
            .step_by(step)
            .map(colour)
            .collect::<Vec<_>>()
    };
    let (part, table) = (ring(true), ring(false));
    if part.len() < MIN_SAMPLES || table.len() < MIN_SAMPLES {
        return None;
    }
    let samples = Samples { part, table };
    let right = (samples.part.iter().enumerate().map(|(i, &c)| (true, i, c)))
        .chain(
            samples
                .table
                .iter()
                .enumerate()
                .map(|(i, &c)| (false, i, c)),
        )
        .filter(|&(class, i, c)| is_part(&samples, c, Some((class, i))) == class)
        .count();
    let total = samples.part.len() + samples.table.len();
    if (right as f64) < MIN_SELF_ACCURACY * total as f64 {
        return None;
    }
    // The refined mask: the depth mask away from its edge, and the band as colour decides it.
    let mut refined = vec![false; bbox.len()];
    for i in bbox.pixels(w) {
        let l = bbox.local(i, w);
        refined[l] = if dist[l] <= BAND_PX {
            is_part(&samples, colour(i), None)
        } else {
            in_mask[i]
        };
    }
    let refined = connected_to_core(&refined, &dist, in_mask, &bbox, w);
    let mut out = Vec::new();
    for i in bbox.pixels(w) {
        let l = bbox.local(i, w);
        if !refined[l] {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let c = [x as f64 + 0.5, y as f64 + 0.5];
        let neighbours = [
            (x > bbox.x0, l.wrapping_sub(1), [-0.5, 0.0]),
            (x + 1 < bbox.x1, l + 1, [0.5, 0.0]),
            (y > bbox.y0, l.wrapping_sub(bbox.width()), [0.0, -0.5]),
            (y + 1 < bbox.y1, l + bbox.width(), [0.0, 0.5]),
        ];
        for (inside_box, j, d) in neighbours {
            if !inside_box || !refined[j] {
                out.push([c[0] + d[0], c[1] + d[1]]);
            }
        }
    }
    (!out.is_empty()).then_some(out)
}

/// Whether colour `c` is the part's: whether the `K` part samples nearest it lie nearer, on
/// average, than the `K` nearest table samples, each scaled in brightness by the factor that
/// brings it nearest (`skip`: a sample not to count, when a sample itself is being classified).
/// The table in the part's shadow is the table's colour, darker: light is cut, the albedo is
/// the same, so every channel scales alike. Without the scaling, a dark part claims the
/// shadow it casts, and the outline swells on the shadow's side.
fn is_part(samples: &Samples, c: [f64; 3], skip: Option<(bool, usize)>) -> bool {
    let part = k_nearest_mean(samples.part.iter().enumerate(), skip.filter(|s| s.0), |q| {
        dist2(c, *q)
    });
    let table = k_nearest_mean(
        samples.table.iter().enumerate(),
        skip.filter(|s| !s.0),
        |q| {
            let s = (dot(c, *q) / dot(*q, *q).max(1e-9)).clamp(SHADOW_SCALE.0, SHADOW_SCALE.1);
            dist2(c, q.map(|x| s * x))
        },
    );
    part < table
}

/// The mean of the `K` smallest of `dist` over `items` (but the one `skip` names).
fn k_nearest_mean<'a>(
    items: impl Iterator<Item = (usize, &'a [f64; 3])>,
    skip: Option<(bool, usize)>,
    dist: impl Fn(&[f64; 3]) -> f64,
) -> f64 {
    let mut best = [f64::INFINITY; K];
    for (i, q) in items {
        if skip.is_some_and(|s| s.1 == i) {
            continue;
        }
        let d = dist(q);
        if d < best[K - 1] {
            best[K - 1] = d;
            best.sort_unstable_by(f64::total_cmp);
        }
    }
    best.iter().sum::<f64>() / K as f64
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    dot(d, d)
}

/// Colours of pixels the depth mask is sure of: on the part's top, and on the table.
struct Samples {
    part: Vec<[f64; 3]>,
    table: Vec<[f64; 3]>,
}

/// Pixels of the refined mask 4-connected to the depth mask's core (its pixels beyond the band),
/// so that a table pixel coloured like the part, apart from it, adds no outline.
fn connected_to_core(
    refined: &[bool],
    dist: &[u32],
    in_mask: &[bool],
    bbox: &Box2,
    w: usize,
) -> Vec<bool> {
    let bw = bbox.width();
    let mut keep = vec![false; refined.len()];
    let mut stack: Vec<usize> = bbox
        .pixels(w)
        .map(|i| (i, bbox.local(i, w)))
        .filter(|&(i, l)| in_mask[i] && dist[l] > BAND_PX)
        .map(|(_, l)| l)
        .collect();
    for &l in &stack {
        keep[l] = true;
    }
    while let Some(l) = stack.pop() {
        let (x, y) = (l % bw, l / bw);
        let neighbours = [
            (x > 0).then(|| l - 1),
            (x + 1 < bw).then(|| l + 1),
            (y > 0).then(|| l - bw),
            (y + 1 < bbox.height()).then(|| l + bw),
        ];
        for j in neighbours.into_iter().flatten() {
            if refined[j] && !keep[j] {
                keep[j] = true;
                stack.push(j);
            }
        }
    }
    keep
}

/// A pixel rectangle `[x0, x1) × [y0, y1)` of the frame.
struct Box2 {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Box2 {
    fn width(&self) -> usize {
        self.x1 - self.x0
    }
    fn height(&self) -> usize {
        self.y1 - self.y0
    }
    fn len(&self) -> usize {
        self.width() * self.height()
    }
    /// Frame index `i` (inside the box) as an index into the box.
    fn local(&self, i: usize, w: usize) -> usize {
        (i / w - self.y0) * self.width() + (i % w - self.x0)
    }
    /// The box's pixels as frame indices, row by row.
    fn pixels(&self, w: usize) -> impl Iterator<Item = usize> + '_ {
        (self.y0..self.y1).flat_map(move |y| (self.x0..self.x1).map(move |x| y * w + x))
    }
}

/// The mask's bounding box grown by `margin` pixels, clipped to the frame.
fn bounding_box(mask: &[usize], w: usize, h: usize, margin: usize) -> Box2 {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in mask {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    Box2 {
        x0: x0.saturating_sub(margin),
        y0: y0.saturating_sub(margin),
        x1: (x1 + margin + 1).min(w),
        y1: (y1 + margin + 1).min(h),
    }
}

/// Chessboard distance (box indices) from each pixel to the nearest pixel on the other side of
/// the mask's edge: 1 for pixels with a neighbour across it, capped beyond the sample ring.
fn edge_distance(in_mask: &[bool], w: usize, bbox: &Box2) -> Vec<u32> {
    let (bw, bh) = (bbox.width(), bbox.height());
    let cap = SAMPLE_RING.1 + 1;
    let mut dist = vec![cap; bbox.len()];
    let inside = |l: usize| in_mask[(bbox.y0 + l / bw) * w + bbox.x0 + l % bw];
    let neighbours = |l: usize| {
        let (x, y) = ((l % bw) as i64, (l / bw) as i64);
        (-1i64..=1)
            .flat_map(move |dy| (-1i64..=1).map(move |dx| (x + dx, y + dy)))
            .filter(move |&(xx, yy)| {
                (xx, yy) != (x, y) && xx >= 0 && yy >= 0 && xx < bw as i64 && yy < bh as i64
            })
            .map(move |(xx, yy)| yy as usize * bw + xx as usize)
    };
    let mut frontier: Vec<usize> = (0..bbox.len())
        .filter(|&l| neighbours(l).any(|j| inside(j) != inside(l)))
        .collect();
    for &l in &frontier {
        dist[l] = 1;
    }
    let mut d = 1;
    while !frontier.is_empty() && d < cap {
        d += 1;
        let mut next = Vec::new();
        for &l in &frontier {
            for j in neighbours(l) {
                if dist[j] > d {
                    dist[j] = d;
                    next.push(j);
                }
            }
        }
        frontier = next;
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame `w × h` with a square `[a, b)²` of colour `part` on a grey table, the table
    /// darkened to 40 % in a 3-pixel band right of the square (its cast shadow) when `shadow`,
    /// and a depth mask that is the square eroded ragged by `erode` pixels on its right side.
    fn square(
        w: usize,
        h: usize,
        (a, b): (usize, usize),
        part: [u8; 3],
        shadow: bool,
        erode: usize,
    ) -> (Vec<u8>, Vec<usize>, Vec<bool>) {
        let mut rgb = vec![0u8; w * h * 3];
        let mut in_mask = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let on = (a..b).contains(&x) && (a..b).contains(&y);
                let shade = if shadow && (b..b + 3).contains(&x) && (a + 2..b + 2).contains(&y) {
                    0.4
                } else {
                    1.0
                };
                let c = if on {
                    part
                } else {
                    [150, 150, 145].map(|v: u8| (f64::from(v) * shade) as u8)
                };
                // A little deterministic texture on both.
                let t = ((x * 7 + y * 13) % 5) as u8;
                rgb[3 * i..3 * i + 3].copy_from_slice(&c.map(|v: u8| v + t));
                in_mask[i] = on && x + erode * (y % 2) < b;
            }
        }
        let mask = (0..w * h).filter(|&i| in_mask[i]).collect();
        (rgb, mask, in_mask)
    }

    /// Every point on the boundary of the square `[16, 48)²`, and the whole of it.
    fn assert_on_the_square(pts: &[[f64; 2]]) {
        for p in pts {
            let on_x = (p[0] - 16.0).abs() < 1e-9 || (p[0] - 48.0).abs() < 1e-9;
            let on_y = (p[1] - 16.0).abs() < 1e-9 || (p[1] - 48.0).abs() < 1e-9;
            assert!(on_x || on_y, "{p:?} off the square's edge");
            assert!((16.0..=48.0).contains(&p[0]) && (16.0..=48.0).contains(&p[1]));
        }
        assert_eq!(pts.len(), 4 * 32, "32 points a side");
    }

    #[test]
    fn colour_outline_puts_a_ragged_depth_edge_back_on_the_square() {
        let (rgb, mask, in_mask) = square(64, 64, (16, 48), [40, 60, 200], false, 2);
        assert_on_the_square(&outline(&rgb, 64, 64, &mask, &in_mask).unwrap());
    }

    #[test]
    fn a_dark_part_does_not_claim_the_shadow_it_casts() {
        // The shadow (60, 60, 58) is nearer the part's (70, 40, 30) than the lit table's grey;
        // it is the table's colour, darker, and stays table.
        let (rgb, mask, in_mask) = square(64, 64, (16, 48), [70, 40, 30], true, 0);
        assert_on_the_square(&outline(&rgb, 64, 64, &mask, &in_mask).unwrap());
    }

    #[test]
    fn colours_that_cannot_be_told_apart_give_no_outline() {
        let (mut rgb, mask, in_mask) = square(64, 64, (16, 48), [40, 60, 200], false, 0);
        for px in rgb.chunks_mut(3) {
            px.copy_from_slice(&[120, 120, 120]);
        }
        assert!(outline(&rgb, 64, 64, &mask, &in_mask).is_none());
    }
}
