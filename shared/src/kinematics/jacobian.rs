//! Geometric Jacobian, Yoshikawa manipulability and named singularities.

use super::dh::{origin, z_axis, DhParams, Joints};
use nalgebra::{Matrix6, Point3, Vector3};

/// A named kinematic singularity of a UR-style arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Singularity {
    /// Axes 4 and 6 align (sin θ5 ≈ 0): one rotational direction is lost.
    Wrist,
    /// Upper arm and forearm aligned (sin θ3 ≈ 0): arm fully stretched or folded.
    Elbow,
    /// The wrist lies on the plane through axis 1 and axis 2 (its distance to axis 1 in the arm
    /// plane is ≈ 0): base rotation cannot move it.
    Shoulder,
}

/// How close to each singularity counts as singular.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SingularityMargins {
    /// Minimum |sin θ5|.
    pub wrist_sin: f64,
    /// Minimum |sin θ3|.
    pub elbow_sin: f64,
    /// Minimum distance (m) of the wrist from the joint-1 axis in the arm plane.
    pub shoulder_m: f64,
}

impl Default for SingularityMargins {
    fn default() -> Self {
        // ≈ 5.7° at wrist and elbow, 5 cm at the shoulder: the Jacobian's condition number stays
        // below a few hundred outside these margins on the UR5e.
        Self {
            wrist_sin: 0.1,
            elbow_sin: 0.1,
            shoulder_m: 0.05,
        }
    }
}

impl DhParams {
    /// Geometric Jacobian of the flange: rows 0–2 linear velocity, rows 3–5 angular velocity, in the
    /// base frame.
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        let frames = self.frames(q);
        let pe = origin(&frames[5]);
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let (z, p) = if i == 0 {
                (Vector3::z(), Point3::origin())
            } else {
                (z_axis(&frames[i - 1]), origin(&frames[i - 1]))
            };
            let lin = z.cross(&(pe - p));
            for r in 0..3 {
                j[(r, i)] = lin[r];
                j[(r + 3, i)] = z[r];
            }
        }
        j
    }

    /// Yoshikawa manipulability `sqrt(det(J Jᵀ))`, which is |det J| for a six-axis arm.
    pub fn manipulability(&self, q: &Joints) -> f64 {
        self.jacobian(q).determinant().abs()
    }

    /// The three factors whose product (times `a2·a3`) is det J for a UR-style arm:
    /// `(sin θ3, sin θ5, shoulder distance)`; each vanishing is one named singularity.
    pub fn singularity_factors(&self, q: &Joints) -> (f64, f64, f64) {
        let (a2, a3, d5) = (self.a[1], self.a[2], self.d[4]);
        let shoulder = a2 * q[1].cos() + a3 * (q[1] + q[2]).cos() + d5 * (q[1] + q[2] + q[3]).sin();
        (q[2].sin(), q[4].sin(), shoulder)
    }

    /// The most severe singularity whose margin `q` violates, without allocating.
    pub fn nearest_singularity(&self, q: &Joints, m: &SingularityMargins) -> Option<Singularity> {
        let (s3, s5, sh) = self.singularity_factors(q);
        [
            (s5.abs() / m.wrist_sin, Singularity::Wrist),
            (s3.abs() / m.elbow_sin, Singularity::Elbow),
            (sh.abs() / m.shoulder_m, Singularity::Shoulder),
        ]
        .into_iter()
        .filter(|(r, _)| *r < 1.0)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, s)| s)
    }

    /// Singularities whose margin `q` violates, most severe (smallest relative margin) first.
    pub fn singularities(&self, q: &Joints, m: &SingularityMargins) -> Vec<Singularity> {
        let (s3, s5, sh) = self.singularity_factors(q);
        let mut found: Vec<(f64, Singularity)> = [
            (s5.abs() / m.wrist_sin, Singularity::Wrist),
            (s3.abs() / m.elbow_sin, Singularity::Elbow),
            (sh.abs() / m.shoulder_m, Singularity::Shoulder),
        ]
        .into_iter()
        .filter(|(r, _)| *r < 1.0)
        .collect();
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        found.into_iter().map(|(_, s)| s).collect()
    }
}
