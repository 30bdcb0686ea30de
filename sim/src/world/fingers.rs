//! The 2F-85's fingers as the world sees them: pad geometry, where the pads meet a part when they
//! close, and the points that must stay out of the table and the part.
//!
//! Each pad is a plate across the approach axis (the TCP frame's z) and the finger's width (its
//! x), centred on the TCP and offset ±opening/2 along the closing axis (its y). The part is a
//! prism (outline extruded by its thickness), so the pads grip it along the closing lines
//! through the chord where the pad plate crosses the part's mid-plane.

use crate::workpiece::Workpiece;
use nalgebra::{Isometry3, Point3, Vector3};

/// Half the pad's length along the approach axis (m): 2F-85 pads are about 37 mm long.
pub const PAD_HALF_LENGTH_M: f64 = agile_shared::tool::PAD_HALF_LENGTH_M;
/// Half the pad's width across the finger (m): 22 mm pads.
pub const PAD_HALF_WIDTH_M: f64 = agile_shared::tool::PAD_HALF_WIDTH_M;
/// Radius of the wrist's flange disc that must stay above the table (m): UR5e wrist 3 is about
/// 90 mm across.
pub const WRIST_RADIUS_M: f64 = 0.045;
/// How far a pad may overlap material and still be touching it, not in it (mm).
const OVERLAP_TOL_MM: f64 = 1.0;
/// Pad points closer than this to a part's boundary count as touching, not inside (m).
const SURFACE_TOL_M: f64 = 0.0005;
/// Closing lines on each side of the pad's centre across its width (2.75 mm apart over the
/// 22 mm pad).
const WIDTH_LINES: i32 = 4;

/// What the closing pads meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PadContact {
    /// No material between the pads.
    Nothing,
    /// Material between the pads and nowhere under them.
    Material {
        /// Extent of the material along the closing axis: the width the pads stop at (m).
        width_m: f64,
        /// Part-frame point (mm) midway between where the pads touch.
        center_mm: [f64; 2],
        /// Part-frame offset (mm) from the pads' centre line to that midpoint: closing pushes
        /// the part by minus this until both pads touch.
        offset_mm: [f64; 2],
    },
    /// Material extends under a pad: the finger lands on the part.
    Blocked,
}

/// The pad tips (the lowest pad points along the approach axis) at the given opening (m).
pub fn tips(tcp: &Isometry3<f64>, opening_m: f64) -> [Point3<f64>; 2] {
    let y = opening_m / 2.0;
    [
        tcp * Point3::new(0.0, y, PAD_HALF_LENGTH_M),
        tcp * Point3::new(0.0, -y, PAD_HALF_LENGTH_M),
    ]
}

pub use agile_shared::tool::{lowest_pad_z, pad_corners};

/// Height of the lowest point of the flange disc above the table (m), minus nothing: negative
/// means the wrist is in the table.
pub fn wrist_clearance(flange: &Isometry3<f64>) -> f64 {
    let axis = flange.rotation * Vector3::z();
    let c = flange.translation.vector;
    c.z - WRIST_RADIUS_M * (1.0 - axis.z * axis.z).max(0.0).sqrt()
}

/// Whether a world point lies inside the part's solid (beyond a half-millimetre skin).
pub fn inside_part(part: &Workpiece, part_iso: &Isometry3<f64>, p: &Point3<f64>) -> bool {
    let l = part_iso.inverse_transform_point(p);
    let half_t = part.thickness_m() / 2.0 - SURFACE_TOL_M;
    if l.z.abs() > half_t {
        return false;
    }
    let mm = [l.x * 1000.0, l.y * 1000.0];
    part.contains(mm)
        && crate::geometry::dist_to_boundary(&part.def.outline_mm, &part.def.holes_mm, mm)
            > SURFACE_TOL_M * 1000.0
}

/// Where pads at `opening_m` around `tcp` meet the part at `part_iso`. Closing pads push
/// material they touch ahead of them; pads that are not closing and have material under them
/// have landed on the part.
///
/// A pad is a plate: where it crosses the part's slab it meets the part along a chord across
/// its width, so the material between the pads is the union of the closing lines through that
/// chord, and they stop at its outermost points (one line through the pad's centre would let
/// an irregular outline's wider side pass under a pad).
pub fn pad_contact(
    part: &Workpiece,
    part_iso: &Isometry3<f64>,
    tcp: &Isometry3<f64>,
    opening_m: f64,
    closing: bool,
) -> PadContact {
    let local = part_iso.inverse() * tcp;
    let half_t = part.thickness_m() / 2.0;
    let y = local.rotation * Vector3::y();
    let yl = y.x.hypot(y.y);
    if yl < 0.5 {
        // Closing axis mostly along the part's normal: the pads would squeeze its faces, which
        // this model does not grip.
        return PadContact::Nothing;
    }
    let d = [y.x / yl, y.y / yl];
    // Along-closing positions are measured from the pads' centre line (through the TCP).
    let o = local * Point3::origin();
    let o_mm = [o.x * 1000.0, o.y * 1000.0];
    let reach = opening_m / 2.0 * yl * 1000.0;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in -WIDTH_LINES..=WIDTH_LINES {
        // The point of this line across the pad's width nearest the part's mid-plane (a tilted
        // pad meets a thin part with its lowest corner first), nearest the pad centre among
        // equals.
        let x = PAD_HALF_WIDTH_M * f64::from(i) / f64::from(WIDTH_LINES);
        let mut p = local * Point3::new(x, 0.0, 0.0);
        let mut best = f64::INFINITY;
        for j in -8i32..=8 {
            let q = local * Point3::new(x, 0.0, PAD_HALF_LENGTH_M * f64::from(j) / 8.0);
            let score = q.z.abs() + 1e-6 * f64::from(j * j);
            if score < best {
                best = score;
                p = q;
            }
        }
        if p.z.abs() > half_t {
            continue;
        }
        let p_mm = [p.x * 1000.0, p.y * 1000.0];
        let shift = (p_mm[0] - o_mm[0]) * d[0] + (p_mm[1] - o_mm[1]) * d[1];
        for (t0, t1) in material_along(part, p_mm, d) {
            let (t0, t1) = (t0 + shift, t1 + shift);
            if t1 <= -reach || t0 >= reach {
                continue; // material wholly outside the fingers
            }
            // Closing pads stop within a tick's travel of the material; deeper is a finger in
            // it.
            if !closing && (t0 < -reach - OVERLAP_TOL_MM || t1 > reach + OVERLAP_TOL_MM) {
                return PadContact::Blocked;
            }
            lo = lo.min(t0);
            hi = hi.max(t1);
        }
    }
    if lo > hi {
        return PadContact::Nothing;
    }
    let mid = 0.5 * (lo + hi);
    PadContact::Material {
        width_m: (hi - lo) / 1000.0 / yl,
        center_mm: [o_mm[0] + d[0] * mid, o_mm[1] + d[1] * mid],
        offset_mm: [d[0] * mid, d[1] * mid],
    }
}

/// The stretches of material along the line through `p_mm` (part frame, mm) in the unit
/// direction `d`, as parameters `(t0, t1)` along it (mm), in order.
fn material_along(part: &Workpiece, p_mm: [f64; 2], d: [f64; 2]) -> Vec<(f64, f64)> {
    // Crossings of the line with every boundary edge.
    let mut cross: Vec<f64> = Vec::new();
    let rings = std::iter::once(&part.def.outline_mm).chain(part.def.holes_mm.iter());
    for ring in rings {
        let n = ring.len();
        for i in 0..n {
            let (e0, e1) = (ring[i], ring[(i + 1) % n]);
            let e = [e1[0] - e0[0], e1[1] - e0[1]];
            let den = d[0] * e[1] - d[1] * e[0];
            if den.abs() < 1e-12 {
                continue;
            }
            let w = [e0[0] - p_mm[0], e0[1] - p_mm[1]];
            let t = (w[0] * e[1] - w[1] * e[0]) / den;
            let u = (w[0] * d[1] - w[1] * d[0]) / den;
            if (0.0..1.0).contains(&u) {
                cross.push(t);
            }
        }
    }
    cross.sort_by(f64::total_cmp);
    let at = |t: f64| [p_mm[0] + d[0] * t, p_mm[1] + d[1] * t];
    cross
        .windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|&(t0, t1)| t1 - t0 >= 1e-9 && part.contains(at(0.5 * (t0 + t1))))
        .collect()
}
