//! Where a released part comes to rest.
//!
//! A part let go lying (nearly) flat is set down flat. A tilted part let go in the air falls in
//! pure translation — released from rest it has no spin — until its lowest corner meets the
//! table (the drop height is recorded for the judge), and from then on behaves like a part let
//! go while that edge touches the table (impact bounce is not modelled). Touching at an edge, it
//! rotates about that edge: back onto the face it lay on when the centre of mass is on the grasp
//! side of the edge, over onto the other face when the centre of mass has passed above the edge
//! (then about the second edge, one thickness further, as in [`crate::contact::topple_over_pivot`]).

use crate::pose::PartPose;
use crate::workpiece::Workpiece;
use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// A part whose lowest point is within this of the table touches it (m).
pub const CONTACT_TOL_M: f64 = 0.001;

/// The outcome of letting a part go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled {
    /// Where it rests.
    pub pose: PartPose,
    /// How far it fell before touching the table (m; 0 when it was touching).
    pub fall_m: f64,
    /// Whether it went over onto its other face.
    pub toppled: bool,
    /// Tilt of the up face from vertical when let go (rad).
    pub tilt_rad: f64,
    /// How far the centre of mass had passed above the touching edge in the direction of
    /// toppling (m; negative: short of it; 0 for a part set down flat).
    pub com_past_edge_m: f64,
}

/// The part's outline corners on both faces, in the world.
pub fn corners<'a>(
    part: &'a Workpiece,
    iso: &Isometry3<f64>,
) -> impl Iterator<Item = Point3<f64>> + 'a {
    let half_t = part.thickness_m() / 2.0;
    let iso = *iso;
    part.def.outline_mm.iter().flat_map(move |p| {
        [-half_t, half_t]
            .into_iter()
            .map(move |z| iso * Point3::new(p[0] / 1000.0, p[1] / 1000.0, z))
    })
}

/// The lowest corner of the part in the world.
pub fn lowest_corner(part: &Workpiece, iso: &Isometry3<f64>) -> Point3<f64> {
    corners(part, iso).fold(Point3::new(0.0, 0.0, f64::INFINITY), |a, b| {
        if b.z < a.z {
            b
        } else {
            a
        }
    })
}

/// The rest pose of a part frame lying flat (its z axis vertical).
pub fn pose_of(iso: &Isometry3<f64>) -> PartPose {
    let x = iso.rotation * Vector3::x();
    let z = iso.rotation * Vector3::z();
    PartPose {
        x_m: iso.translation.vector.x,
        y_m: iso.translation.vector.y,
        yaw_rad: x.y.atan2(x.x),
        face: if z.z >= 0.0 { Face::Front } else { Face::Back },
    }
}

/// Rotates `iso` by the smallest rotation taking world vector `from` to `to`, about `pivot`.
fn turn_about(
    iso: &Isometry3<f64>,
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    pivot: &Point3<f64>,
) -> Isometry3<f64> {
    let r = UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        // Opposite vectors: any horizontal axis does.
        UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(from.cross(&Vector3::x())),
            std::f64::consts::PI,
        )
    });
    let about = Translation3::from(pivot.coords);
    about * Isometry3::from_parts(Translation3::identity(), r) * about.inverse() * iso
}

/// Lets the part at `iso` go. `up` is the part-frame normal that was up when it was picked.
pub fn release(part: &Workpiece, iso: &Isometry3<f64>, up: &Vector3<f64>) -> Settled {
    let t = part.thickness_m();
    let low = lowest_corner(part, iso);
    let up_w = iso.rotation * up;
    let z = Vector3::z();
    // The rest height needs no correction: a PartPose carries none.
    let tilt_rad = up_w.z.clamp(-1.0, 1.0).acos();
    let flat_on = |iso: Isometry3<f64>, fall_m, toppled, com_past_edge_m| Settled {
        pose: pose_of(&iso),
        fall_m,
        toppled,
        tilt_rad,
        com_past_edge_m,
    };
    if up_w.z.abs() > (1.0f64).to_radians().cos() {
        // Set down (or dropped) flat: the face nearer up stays up, centred where it was.
        let target = if up_w.z >= 0.0 { z } else { -z };
        let com = iso * Point3::from(com_m(part));
        let flat = turn_about(iso, &up_w, &target, &com);
        return flat_on(flat, low.z.max(0.0), false, 0.0);
    }
    let fall_m = if low.z > CONTACT_TOL_M { low.z } else { 0.0 };
    // Falls straight down onto its lowest corner.
    let iso = &(Translation3::new(0.0, 0.0, -fall_m) * iso);
    let low = Point3::new(low.x, low.y, low.z - fall_m);
    // Touching at an edge: which side of it is the centre of mass?
    let e = Vector3::new(up_w.x, up_w.y, 0.0);
    let e = if e.norm() > 1e-9 {
        e.normalize()
    } else {
        Vector3::x()
    };
    let com = iso * Point3::from(com_m(part));
    let past = (com - low).dot(&e);
    if past <= 0.0 {
        flat_on(turn_about(iso, &up_w, &z, &low), fall_m, false, past)
    } else {
        let over = turn_about(iso, &up_w, &(-z), &low);
        let shifted = Translation3::from(e * t) * over;
        flat_on(shifted, fall_m, true, past)
    }
}

fn com_m(part: &Workpiece) -> Vector3<f64> {
    let c = part.def.com_offset_mm;
    Vector3::new(c[0] / 1000.0, c[1] / 1000.0, 0.0)
}
