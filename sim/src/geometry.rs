//! Planar polygon geometry for part outlines (millimetres, part frame).
//!
//! Rings are closed implicitly (last vertex connects to the first). Outer rings are counter-
//! clockwise after [`normalize_ring`]; holes are clockwise. Inside tests use the even–odd rule over
//! all rings, so a point in a hole is outside the part.

/// A 2-D point or vector (mm).
pub type P2 = [f64; 2];

/// Signed area of a ring (positive when counter-clockwise).
pub fn signed_area(ring: &[P2]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Area-weighted centroid contribution of a ring: `(signed area, Σ first moments)`.
fn ring_moments(ring: &[P2]) -> (f64, P2) {
    let n = ring.len();
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (p, q) = (ring[i], ring[(i + 1) % n]);
        let cross = p[0] * q[1] - q[0] * p[1];
        a += cross;
        cx += (p[0] + q[0]) * cross;
        cy += (p[1] + q[1]) * cross;
    }
    (a / 2.0, [cx / 6.0, cy / 6.0])
}

/// Area and geometric centroid of an outline with holes (holes subtract).
pub fn area_centroid(outer: &[P2], holes: &[Vec<P2>]) -> (f64, P2) {
    let (mut a, mut m) = ring_moments(outer);
    if a < 0.0 {
        a = -a;
        m = [-m[0], -m[1]];
    }
    for h in holes {
        let (mut ha, mut hm) = ring_moments(h);
        if ha < 0.0 {
            ha = -ha;
            hm = [-hm[0], -hm[1]];
        }
        a -= ha;
        m = [m[0] - hm[0], m[1] - hm[1]];
    }
    (a, [m[0] / a, m[1] / a])
}

/// Second moments `[∫x², ∫y², ∫xy]` of a ring's signed area about the origin.
fn ring_second_moments(ring: &[P2]) -> [f64; 3] {
    let n = ring.len();
    let mut m = [0.0; 3];
    for i in 0..n {
        let (p, q) = (ring[i], ring[(i + 1) % n]);
        let cross = p[0] * q[1] - q[0] * p[1];
        m[0] += cross * (p[0] * p[0] + p[0] * q[0] + q[0] * q[0]) / 12.0;
        m[1] += cross * (p[1] * p[1] + p[1] * q[1] + q[1] * q[1]) / 12.0;
        m[2] += cross * (p[0] * q[1] + 2.0 * p[0] * p[1] + 2.0 * q[0] * q[1] + q[0] * p[1]) / 24.0;
    }
    m
}

/// The principal axes of an outline with holes (holes subtract): the major axis' angle (rad,
/// in (−π/2, π/2]) and the spread along it over that along the minor axis (the square root of
/// the central second moments' ratio, ≥ 1).
pub fn principal_axis(outer: &[P2], holes: &[Vec<P2>]) -> (f64, f64) {
    let (a, c) = area_centroid(outer, holes);
    let oriented = |ring: &[P2], sign: f64| {
        let m = ring_second_moments(ring);
        let s = sign * signed_area(ring).signum();
        m.map(|v| v * s)
    };
    let mut m = oriented(outer, 1.0);
    for h in holes {
        let hm = oriented(h, 1.0);
        m = [m[0] - hm[0], m[1] - hm[1], m[2] - hm[2]];
    }
    let (sxx, syy, sxy) = (
        m[0] - a * c[0] * c[0],
        m[1] - a * c[1] * c[1],
        m[2] - a * c[0] * c[1],
    );
    let mean = (sxx + syy) / 2.0;
    let half_gap = ((sxx - syy) / 2.0).hypot(sxy);
    let (major, minor) = (mean + half_gap, mean - half_gap);
    let elongation = if minor > 0.0 {
        (major / minor).sqrt()
    } else {
        f64::INFINITY
    };
    let mut angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    if angle <= -std::f64::consts::FRAC_PI_2 {
        angle += std::f64::consts::PI;
    }
    (angle, elongation)
}

/// Orients a ring counter-clockwise (`ccw = true`) or clockwise.
pub fn normalize_ring(ring: &mut [P2], ccw: bool) {
    if (signed_area(ring) > 0.0) != ccw {
        ring.reverse();
    }
}

/// Even–odd inside test of a point against one ring.
fn crossings(ring: &[P2], p: P2) -> bool {
    let mut inside = false;
    let n = ring.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (ring[i], ring[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0];
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Whether `p` lies in the part (inside the outer ring, outside every hole).
pub fn contains(outer: &[P2], holes: &[Vec<P2>], p: P2) -> bool {
    crossings(outer, p) && !holes.iter().any(|h| crossings(h, p))
}

/// Distance from `p` to segment `ab`.
pub fn dist_to_segment(p: P2, a: P2, b: P2) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    d[0].hypot(d[1])
}

/// Distance from `p` to the nearest edge of any ring.
pub fn dist_to_boundary(outer: &[P2], holes: &[Vec<P2>], p: P2) -> f64 {
    std::iter::once(outer)
        .chain(holes.iter().map(Vec::as_slice))
        .flat_map(|r| (0..r.len()).map(move |i| (r[i], r[(i + 1) % r.len()])))
        .map(|(a, b)| dist_to_segment(p, a, b))
        .fold(f64::INFINITY, f64::min)
}

/// Whether two segments properly intersect (sharing an endpoint does not count).
fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    let orient =
        |p: P2, q: P2, r: P2| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Whether a ring crosses itself.
pub fn self_intersects(ring: &[P2]) -> bool {
    let n = ring.len();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        for j in (i + 2)..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing edge
            }
            let (c, d) = (ring[j], ring[(j + 1) % n]);
            if segments_cross(a, b, c, d) {
                return true;
            }
        }
    }
    false
}

/// Convex hull (Andrew's monotone chain), counter-clockwise.
pub fn convex_hull(points: &[P2]) -> Vec<P2> {
    let mut pts: Vec<P2> = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: P2, a: P2, b: P2| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut lower: Vec<P2> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<P2> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Width of a point set measured along unit direction `(cos a, sin a)`.
pub fn width_along(points: &[P2], angle_rad: f64) -> f64 {
    let (s, c) = angle_rad.sin_cos();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let v = p[0] * c + p[1] * s;
        lo = lo.min(v);
        hi = hi.max(v);
    }
    hi - lo
}

/// Minimum caliper width and the direction (rad) it is measured along: the narrowest opening a
/// parallel gripper needs to close across the part. For a convex hull the minimum occurs
/// perpendicular to one of its edges.
pub fn min_width(points: &[P2]) -> (f64, f64) {
    let hull = convex_hull(points);
    let n = hull.len();
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..n {
        let (a, b) = (hull[i], hull[(i + 1) % n]);
        let edge = (b[1] - a[1]).atan2(b[0] - a[0]);
        let normal = edge + std::f64::consts::FRAC_PI_2;
        let w = width_along(&hull, normal);
        if w < best.0 {
            best = (w, normal);
        }
    }
    best
}

/// Regular polygon approximating a circle (counter-clockwise).
pub fn circle(center: P2, radius: f64, segments: usize) -> Vec<P2> {
    (0..segments)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / segments as f64;
            [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
        })
        .collect()
}

/// Rectangle with rounded corners, centred at the origin (counter-clockwise).
pub fn rounded_rect(w: f64, h: f64, r: f64, corner_segments: usize) -> Vec<P2> {
    let r = r.min(w / 2.0).min(h / 2.0).max(0.0);
    if r <= 1e-9 {
        return vec![
            [-w / 2.0, -h / 2.0],
            [w / 2.0, -h / 2.0],
            [w / 2.0, h / 2.0],
            [-w / 2.0, h / 2.0],
        ];
    }
    let centers = [
        [w / 2.0 - r, -h / 2.0 + r],
        [w / 2.0 - r, h / 2.0 - r],
        [-w / 2.0 + r, h / 2.0 - r],
        [-w / 2.0 + r, -h / 2.0 + r],
    ];
    let mut out = Vec::new();
    for (k, c) in centers.iter().enumerate() {
        let start = -std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::FRAC_PI_2;
        for i in 0..=corner_segments {
            let a = start + std::f64::consts::FRAC_PI_2 * i as f64 / corner_segments as f64;
            out.push([c[0] + r * a.cos(), c[1] + r * a.sin()]);
        }
    }
    out
}

/// Rotates a point about the origin.
pub fn rotate(p: P2, angle_rad: f64) -> P2 {
    let (s, c) = angle_rad.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}
