//! Whether the table can carry a pivot: the agent's own quasi-static estimate of the friction
//! a pivot flip asks of the table, from what perception measured of the part.
//!
//! The part is taken as a uniform slab: its centre of mass under the visible centroid at half
//! the measured height, pinched `pivot_inset` inside the rim at half its height, turned about the
//! footprint's far side (the pivot B) lying on the table. At each tilt θ, in the vertical plane
//! through the grasp A and B, gravity's moment about B is carried by the pinch as a force
//! perpendicular to B→A — the arm turns about the contact and commands no squeeze along it —
//! and the table at B balances the rest of the weight. What the table must supply sideways over
//! what it carries is the friction coefficient the pivot needs at that tilt:
//!
//! ```text
//! τ(θ) = x_c·cosθ − z_c·sinθ          (gravity's moment about B, per unit weight)
//! A(θ) = rot(θ)·(L, h/2),  ρ = |A|,  φ = atan2(A_z, A_x)
//! μ_req(θ) = |τ/ρ · sinφ| / (1 − τ/ρ · cosφ)
//! ```
//!
//! with `L` the lever from B to the grasp and `x_c` from B to the centroid. The weight cancels:
//! the demand is the part's geometry alone, which is why the agent can estimate it before it
//! has touched the part. Pads that also carry a share of the moment in torsion ask less of the
//! table, by at most `(⅔·r_pad/ρ)²` (under 6 % for a 3 cm lever with the 2F-85's 11 mm pads):
//! leaving it out errs toward the air. A normal force that would have to pull is a lift-off,
//! an infinite demand.

use crate::anchoring::PivotPlan;

/// Tilt step at which the demand is evaluated (rad): one degree.
const STEP_RAD: f64 = std::f64::consts::PI / 180.0;

/// The largest friction a pivot asks of the table over its turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionDemand {
    /// `|f| / N` at its worst (∞ where the table would have to pull).
    pub mu: f64,
    /// The tilt where it is worst (rad).
    pub at_tilt_rad: f64,
}

/// The friction demand of pivoting the part of `plan`, pinched `inset_m` inside its rim,
/// from lying flat up to `turn_rad`.
pub fn friction_demand(plan: &PivotPlan, inset_m: f64, turn_rad: f64) -> FrictionDemand {
    let e = plan.inward;
    let lever = ((plan.pivot - plan.rim).dot(&e) - inset_m).max(1e-4);
    let com_x = (plan.pivot - plan.centroid).dot(&e);
    let half_h = plan.part_height_m.max(0.0) / 2.0;
    let steps = (turn_rad.max(0.0) / STEP_RAD).ceil() as usize;
    let mut worst = FrictionDemand {
        mu: 0.0,
        at_tilt_rad: 0.0,
    };
    for k in 0..=steps {
        let theta = (k as f64 * STEP_RAD).min(turn_rad.max(0.0));
        let mu = demand_at(lever, com_x, half_h, theta);
        if mu > worst.mu {
            worst = FrictionDemand {
                mu,
                at_tilt_rad: theta,
            };
        }
    }
    worst
}

/// `μ_req(θ)` for a lever `lever` (m), the centre of mass `com_x` from the pivot along it and
/// `half_h` up, the grasp `half_h` up.
fn demand_at(lever: f64, com_x: f64, half_h: f64, theta: f64) -> f64 {
    let (s, c) = theta.sin_cos();
    let tau = com_x * c - half_h * s;
    let (ax, az) = (c * lever - s * half_h, s * lever + c * half_h);
    let rho = ax.hypot(az);
    let share = tau / rho;
    let (sin_phi, cos_phi) = (az / rho, ax / rho);
    let normal = 1.0 - share * cos_phi;
    if normal <= 0.0 {
        return f64::INFINITY;
    }
    (share * sin_phi).abs() / normal
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point3, Vector3};

    /// A flat part `length` long along +x, pinched at its rim x = 0, pivoting about x = length,
    /// its centroid at `com_x` from the rim.
    fn plan(length: f64, com_from_rim: f64, height: f64) -> PivotPlan {
        PivotPlan {
            rim: Point3::new(0.0, 0.0, height),
            tangent: Vector3::y(),
            inward: Vector3::x(),
            pre_tilt_rad: 0.4,
            grasp: Isometry3::identity(),
            pivot: Point3::new(length, 0.0, 0.0),
            centroid: Point3::new(com_from_rim, 0.0, height),
            part_height_m: height,
        }
    }

    #[test]
    fn a_thin_plate_grasped_at_its_rim_asks_for_about_a_third() {
        // Thin limit, centre of mass halfway: μ(θ) = ½·sinθcosθ / (1 − ½·cos²θ), whose
        // maximum is 1/(2√2) = 0.354 at tan θ = 1/√2 (35.3°).
        let d = friction_demand(&plan(0.2, 0.1, 1e-6), 0.0, 1.5);
        assert!((d.mu - 0.3536).abs() < 2e-3, "{d:?}");
        assert!((d.at_tilt_rad.to_degrees() - 35.3).abs() < 1.0, "{d:?}");
    }

    #[test]
    fn an_inset_grasp_shortens_the_lever_and_asks_for_more() {
        let rim = friction_demand(&plan(0.1, 0.05, 0.005), 0.0, 1.5).mu;
        let inset = friction_demand(&plan(0.1, 0.05, 0.005), 0.02, 1.5).mu;
        assert!(inset > rim + 0.05, "rim {rim}, inset {inset}");
    }

    #[test]
    fn a_thick_part_asks_for_less_than_a_thin_one_of_its_footprint() {
        // Height lowers gravity's moment as the part tilts (the centre of mass rises toward
        // the pivot's vertical).
        let thin = friction_demand(&plan(0.08, 0.04, 0.002), 0.008, 1.5).mu;
        let thick = friction_demand(&plan(0.08, 0.04, 0.03), 0.008, 1.5).mu;
        assert!(thick < thin, "thin {thin}, thick {thick}");
    }

    #[test]
    fn a_centre_of_mass_beyond_the_grasp_lifts_the_pivot_off() {
        // The centroid measured outside the grasp, away from the pivot: the pinch would
        // carry more than the weight and the table would have to pull.
        let d = friction_demand(&plan(0.1, -0.05, 0.004), 0.0, 1.0);
        assert!(d.mu.is_infinite(), "{d:?}");
    }

    #[test]
    fn no_turn_asks_for_almost_nothing() {
        let d = friction_demand(&plan(0.1, 0.05, 0.004), 0.0, 0.0);
        assert!(d.mu < 0.03 && d.at_tilt_rad == 0.0, "{d:?}");
    }
}
