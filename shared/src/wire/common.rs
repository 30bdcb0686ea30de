//! Types shared by messages of both directions.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// Message header, flattened into every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// Schema version of the message type.
    pub schema: u32,
    /// Time the content refers to, ns since the Unix epoch (or since start in virtual time).
    pub stamp_ns: u64,
    /// Per-topic sequence number, starting at 0 and increasing by one per message.
    pub seq: u64,
}

/// Which face of a part looks up at the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Face {
    /// The functional face (labels, pads, ports) is up.
    Front,
    /// The plain back is up: the part must be flipped.
    Back,
}

impl Face {
    /// The other face.
    pub fn flipped(self) -> Face {
        match self {
            Face::Front => Face::Back,
            Face::Back => Face::Front,
        }
    }
}

/// A rigid pose on the wire: position in metres and a unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation quaternion, `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
}

impl From<&Isometry3<f64>> for Pose {
    fn from(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Self {
            position_m: [t.x, t.y, t.z],
            orientation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }
}

impl Pose {
    /// How far a quaternion's norm may be from 1 and still count as a rotation (a pose rounded
    /// to a few digits, or written by hand).
    pub const UNIT_NORM_TOLERANCE: f64 = 1e-3;

    /// Whether this is a rigid pose: finite metres and a quaternion of unit norm (within
    /// [`Self::UNIT_NORM_TOLERANCE`]).
    pub fn check(&self) -> Result<(), PoseProblem> {
        if !self.position_m.iter().all(|v| v.is_finite()) {
            return Err(PoseProblem::Position);
        }
        let norm = self
            .orientation_xyzw
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if norm.is_finite() && (norm - 1.0).abs() < Self::UNIT_NORM_TOLERANCE {
            Ok(())
        } else {
            Err(PoseProblem::Rotation { norm })
        }
    }

    /// Converts to an isometry, normalising the quaternion.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation_xyzw;
        let [px, py, pz] = self.position_m;
        Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }
}

/// Why a [`Pose`] is not a rigid pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseProblem {
    /// A position coordinate is not finite.
    Position,
    /// The quaternion is not of unit norm (its norm).
    Rotation {
        /// The quaternion's norm.
        norm: f64,
    },
}

/// Force/torque at the tool flange, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force_n: [f64; 3],
    /// Torque (N·m).
    pub torque_nm: [f64; 3],
}
