//! Implicit affordance anchoring, Φ: O = {c, p} → primitive. Front → Primitive I (stable
//! pick-and-place at the centroid anchor); Back → Primitive II (pivot flip at the rim anchor).
//! The anchor's class *is* the choice; this module turns it and the depth geometry into the
//! primitive's parameters.

use agile_shared::Face;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// What perception established about the part (world frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorObservation {
    /// Front or Back.
    pub class: Face,
    /// The anchor on the part's surface.
    pub anchor: Point3<f64>,
    /// Centroid of the visible surface.
    pub centroid: Point3<f64>,
    /// Part yaw (major axis).
    pub yaw_rad: f64,
    /// The footprint's spread along the major axis over that along the minor (≥ 1): how well
    /// the shape defines the yaw (near 1, a round or square part, it does not).
    pub elongation: f64,
    /// Outline tangent at the anchor (rim anchors).
    pub tangent: Option<Vector3<f64>>,
    /// Surface normal.
    pub normal: Vector3<f64>,
    /// For rim anchors: the far side of the part's footprint along the inward direction, on the
    /// table (z = 0): where the part will pivot.
    pub pivot: Option<Point3<f64>>,
    /// Where Primitive I's closing pads centre the part: the midpoint of the footprint's extent
    /// along the closing axis (across the yaw), over the pads' width around the point it
    /// grasps — the anchor of a Front part, the centroid of a Back one (moved before a flip).
    /// Primitive I grasps there, so the part does not slide as the fingers close.
    pub grip_mid: Option<Point3<f64>>,
}

impl AnchorObservation {
    /// The same part taken as front up: Primitive I picks a part at its visible centroid
    /// whichever face shows (perception measured where the pads centre it there: `grip_mid`).
    pub fn as_front(&self) -> Self {
        Self {
            class: Face::Front,
            anchor: self.centroid,
            ..*self
        }
    }
}

/// Primitive I: approach along the surface normal, grasp across the minor axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickPlan {
    /// TCP pose at the grasp: z along the approach (into the part), y the closing direction.
    pub grasp: Isometry3<f64>,
    /// Approach direction (unit, −normal).
    pub approach: Vector3<f64>,
    /// Height of the part's top surface above the table (m).
    pub part_height_m: f64,
    /// Centroid of the visible surface: what is set down on the goal.
    pub centroid: Point3<f64>,
}

/// Primitive II: tangential approach at a pre-tilt, pinch at the rim, rotate about the far edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotPlan {
    /// Rim contact point where the fingers pinch.
    pub rim: Point3<f64>,
    /// Edge tangent at the rim (unit, horizontal): the fingers' closing axis and the rotation axis
    /// direction.
    pub tangent: Vector3<f64>,
    /// From the rim through the centroid (unit, horizontal): toward the pivot edge.
    pub inward: Vector3<f64>,
    /// Pre-tilt of the approach from vertical, away from the part (rad).
    pub pre_tilt_rad: f64,
    /// TCP pose at the pinch.
    pub grasp: Isometry3<f64>,
    /// The pivot on the table: the footprint's far side along `inward`.
    pub pivot: Point3<f64>,
    /// Centroid of the visible surface.
    pub centroid: Point3<f64>,
    /// Height of the part's top surface above the table (m).
    pub part_height_m: f64,
}

impl PivotPlan {
    /// The same plan for the part moved by `d` (horizontal, m) without turning it.
    pub fn shifted(&self, d: Vector3<f64>) -> PivotPlan {
        let d = Vector3::new(d.x, d.y, 0.0);
        PivotPlan {
            rim: self.rim + d,
            grasp: Translation3::from(d) * self.grasp,
            pivot: self.pivot + d,
            centroid: self.centroid + d,
            ..*self
        }
    }

    /// Where the visible centroid and the rim will lie once the flip has turned the part over
    /// the pivot: half a turn about the table line through the pivot along the tangent mirrors
    /// every point of the part across that line (and the rim, farthest from it, marks the far
    /// end of the landed footprint). The heights stay those of the top surface.
    pub fn landing(&self) -> [Point3<f64>; 2] {
        let across = |p: &Point3<f64>| {
            let s = (self.pivot - p).dot(&self.inward);
            Point3::new(
                p.x + 2.0 * s * self.inward.x,
                p.y + 2.0 * s * self.inward.y,
                p.z,
            )
        };
        [across(&self.centroid), across(&self.rim)]
    }
}

/// The primitive Φ chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// Front up: pick and place.
    PickPlace(PickPlan),
    /// Back up: pivot flip.
    PivotFlip(PivotPlan),
}

/// Why an observation cannot be anchored.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AnchorError {
    /// A rim anchor without a tangent.
    #[error("rim anchor has no edge tangent (too few boundary points near it)")]
    NoTangent,
    /// The rim anchor coincides with the centroid: no inward direction.
    #[error("rim anchor lies at the centroid; no lever to pivot with")]
    NoLever,
    /// The surface normal points down or is not finite.
    #[error("surface normal {0:?} is not upward")]
    BadNormal([f64; 3]),
    /// A rim anchor without the footprint's far side.
    #[error("rim anchor has no pivot (the part's far side was not measured)")]
    NoPivot,
}

/// Horizontal unit vector perpendicular to the rim tangent `t`, pointing from `anchor` toward
/// `centroid`; `None` when the two coincide or the tangent is vertical.
pub fn inward(
    t: &Vector3<f64>,
    anchor: &Point3<f64>,
    centroid: &Point3<f64>,
) -> Option<Vector3<f64>> {
    let t = Vector3::new(t.x, t.y, 0.0);
    let d = centroid - anchor;
    let d = Vector3::new(d.x, d.y, 0.0);
    if d.norm() < 1e-4 || t.norm() < 1e-9 {
        return None;
    }
    let mut n = Vector3::z().cross(&t.normalize());
    if n.dot(&d) < 0.0 {
        n = -n;
    }
    Some(n)
}

fn frame(x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>, at: Point3<f64>) -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(at.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Φ: maps an observation to its primitive.
pub fn anchor(obs: &AnchorObservation, pre_tilt_rad: f64) -> Result<Primitive, AnchorError> {
    let n = obs.normal;
    if !(n.iter().all(|v| v.is_finite()) && n.z > 0.5) {
        return Err(AnchorError::BadNormal([n.x, n.y, n.z]));
    }
    let n = n.normalize();
    match obs.class {
        Face::Front => {
            let z = -n;
            // Close across the minor axis: x along the major axis, projected onto the surface.
            let major = Vector3::new(obs.yaw_rad.cos(), obs.yaw_rad.sin(), 0.0);
            let x = (major - n * major.dot(&n)).normalize();
            let y = z.cross(&x);
            let at = obs
                .grip_mid
                .map_or(obs.anchor, |m| Point3::new(m.x, m.y, obs.anchor.z));
            Ok(Primitive::PickPlace(PickPlan {
                grasp: frame(x, y, z, at),
                approach: z,
                part_height_m: obs.centroid.z,
                centroid: obs.centroid,
            }))
        }
        Face::Back => {
            let t = obs.tangent.ok_or(AnchorError::NoTangent)?;
            // Toward the centroid; for an anchor at the centroid (the × Center ablation),
            // toward the pivot perception found on the far side.
            let inward = inward(&t, &obs.anchor, &obs.centroid)
                .or_else(|| obs.pivot.and_then(|p| inward(&t, &obs.anchor, &p)))
                .ok_or(AnchorError::NoLever)?;
            let pivot = obs.pivot.ok_or(AnchorError::NoPivot)?;
            let t = Vector3::new(t.x, t.y, 0.0).normalize();
            // Approach axis tilted from straight down away from the part by θ_pre, in the plane
            // spanned by the inward direction and the vertical.
            let z = (-Vector3::z() * pre_tilt_rad.cos() + inward * pre_tilt_rad.sin()).normalize();
            let y = t;
            let x = y.cross(&z);
            Ok(Primitive::PivotFlip(PivotPlan {
                rim: obs.anchor,
                tangent: t,
                inward,
                pre_tilt_rad,
                grasp: frame(x, y, z, obs.anchor),
                pivot: Point3::new(pivot.x, pivot.y, 0.0),
                centroid: obs.centroid,
                part_height_m: obs.centroid.z,
            }))
        }
    }
}
