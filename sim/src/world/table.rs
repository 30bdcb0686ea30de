//! The table pushing back. Whatever is below the table top (z = 0) — a pad corner, or a corner
//! of the part the fingers hold — is pushed up with a force proportional to how deep it is, and
//! the wrist's force/torque sensor reads that force on top of the part's weight.
//!
//! The arm stays kinematic (a stiff position servo goes where it is commanded), so the depth is
//! geometric and the force is what the chain in series — the table top, the pads' rubber and the
//! arm's own compliance — pushes back with: [`CONTACT_STIFFNESS_N_M`], a stated assumption, on
//! the soft side (a stiffer chain trips a force guard after less depth). A UR controller stops
//! the arm when the TCP force passes its safety limit; so does the simulated one
//! ([`FORCE_LIMIT_N`]).

use nalgebra::{Point3, Vector3};

/// Contact stiffness of table, pads and arm in series (N/m): 20 N per millimetre.
pub const CONTACT_STIFFNESS_N_M: f64 = 2.0e4;
/// TCP force at which the controller raises a protective stop (N): UR's default "normal"
/// safety limit for the force a robot may exert.
pub const FORCE_LIMIT_N: f64 = 150.0;

/// The deepest point below the table top and how deep it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableContact {
    /// Where (world, m).
    pub point: Point3<f64>,
    /// How far below the table top (m, > 0).
    pub depth_m: f64,
}

impl TableContact {
    /// The deepest of `points` that lies more than `skin_m` below the table, with the depth
    /// counted from `skin_m` down (a contact model that already carries the first `skin_m`
    /// passes it here); `None` when none does.
    pub fn deepest(points: impl IntoIterator<Item = Point3<f64>>, skin_m: f64) -> Option<Self> {
        points
            .into_iter()
            .filter(|p| -p.z > skin_m)
            .map(|p| Self {
                point: p,
                depth_m: -p.z - skin_m,
            })
            .max_by(|a, b| a.depth_m.total_cmp(&b.depth_m))
    }

    /// The table's push (N, upward).
    pub fn force_n(&self) -> f64 {
        CONTACT_STIFFNESS_N_M * self.depth_m
    }

    /// The push as a force on the flange and its moment about `flange` (world axes).
    pub fn on_flange(&self, flange: &Point3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let f = Vector3::new(0.0, 0.0, self.force_n());
        (f, (self.point - flange).cross(&f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deepest_point_below_the_skin_sets_the_force() {
        let c = TableContact::deepest(
            [
                Point3::new(0.0, 0.0, 0.001),
                Point3::new(0.1, 0.0, -0.002),
                Point3::new(0.2, 0.0, -0.0005),
            ],
            0.0,
        )
        .expect("a point is below the table");
        assert_eq!(c.point.x, 0.1);
        assert!((c.force_n() - 40.0).abs() < 1e-9, "{}", c.force_n());
        let skinned = TableContact::deepest([Point3::new(0.1, 0.0, -0.002)], 0.001).unwrap();
        assert!((skinned.depth_m - 0.001).abs() < 1e-12);
        assert!(TableContact::deepest([Point3::new(0.0, 0.0, -0.0005)], 0.001).is_none());
    }

    #[test]
    fn a_push_beside_the_flange_turns_it() {
        let c = TableContact {
            point: Point3::new(0.1, 0.0, 0.0),
            depth_m: 0.001,
        };
        let (f, m) = c.on_flange(&Point3::new(0.0, 0.0, 0.2));
        assert_eq!(f, Vector3::new(0.0, 0.0, 20.0));
        // r = (0.1, 0, -0.2) × (0, 0, 20) = (0, -2, 0).
        assert!((m - Vector3::new(0.0, -2.0, 0.0)).norm() < 1e-12, "{m}");
    }
}
