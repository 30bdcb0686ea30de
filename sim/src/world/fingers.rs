//! The 2F-85's fingers as the world sees them: pad geometry, where the pads meet a part when they
//! close, and the points that must stay out of the table and the part.
//!
//! Each pad is idealised as a segment along the approach axis (the TCP frame's z), centred on the
//! TCP and offset ±opening/2 along the closing axis (the TCP frame's y). The part is a prism
//! (outline extruded by its thickness), so the pads grip it on the line along the closing axis
//! through the pad point nearest the part's mid-plane.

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

/// Height of the lowest pad corner above the table (m).
pub fn lowest_pad_z(tcp: &Isometry3<f64>, opening_m: f64) -> f64 {
    let y = opening_m / 2.0;
    let mut z = f64::INFINITY;
    for sy in [-y, y] {
        for sx in [-PAD_HALF_WIDTH_M, PAD_HALF_WIDTH_M] {
            z = z.min((tcp * Point3::new(sx, sy, PAD_HALF_LENGTH_M)).z);
        }
    }
    z
}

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
pub fn pad_contact(
    part: &Workpiece,
    part_iso: &Isometry3<f64>,
    tcp: &Isometry3<f64>,
    opening_m: f64,
    closing: bool,
) -> PadContact {
    let local = part_iso.inverse() * tcp;
    let half_t = part.thickness_m() / 2.0;
    // The pad point nearest the part's mid-plane (a tilted pad meets a thin part with its
    // lowest corner first), nearest the pad centre among equals.
    let mut p = local * Point3::origin();
    let mut best = f64::INFINITY;
    for i in -4i32..=4 {
        for j in -8i32..=8 {
            let q = local
                * Point3::new(
                    PAD_HALF_WIDTH_M * f64::from(i) / 4.0,
                    0.0,
                    PAD_HALF_LENGTH_M * f64::from(j) / 8.0,
                );
            let score = q.z.abs() + 1e-6 * f64::from(i * i + j * j);
            if score < best {
                best = score;
                p = q;
            }
        }
    }
    if p.z.abs() > half_t {
        return PadContact::Nothing;
    }
    let y = local.rotation * Vector3::y();
    let yl = y.x.hypot(y.y);
    if yl < 0.5 {
        // Closing axis mostly along the part's normal: the pads would squeeze its faces, which
        // this model does not grip.
        return PadContact::Nothing;
    }
    let d = [y.x / yl, y.y / yl];
    let p_mm = [p.x * 1000.0, p.y * 1000.0];
    let reach = opening_m / 2.0 * yl * 1000.0;
    // Crossings of the closing line with every boundary edge, as parameters along d (mm).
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
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for w in cross.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        if t1 - t0 < 1e-9 || !part.contains(at(0.5 * (t0 + t1))) {
            continue;
        }
        if t1 <= -reach || t0 >= reach {
            continue; // material wholly outside the fingers
        }
        // Closing pads stop within a tick's travel of the material; deeper is a finger in it.
        if !closing && (t0 < -reach - OVERLAP_TOL_MM || t1 > reach + OVERLAP_TOL_MM) {
            return PadContact::Blocked;
        }
        lo = lo.min(t0);
        hi = hi.max(t1);
    }
    if lo > hi {
        return PadContact::Nothing;
    }
    let mid = 0.5 * (lo + hi);
    PadContact::Material {
        width_m: (hi - lo) / 1000.0 / yl,
        center_mm: at(mid),
        offset_mm: [d[0] * mid, d[1] * mid],
    }
}
