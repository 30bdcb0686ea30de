//! Primitive II, the pivot flip at the rim anchor, in the paper's four phases:
//!
//! 1. tangential approach: the fingers, closing along the edge tangent and tilted by θ_pre away
//!    from the part, go to a point back along the approach axis (re-targeted by new anchors),
//!    then down that axis until the pad tips sit `pivot_inset` inside the rim near the table;
//! 2. pivoting grasp: close;
//! 3. leverage rotation: rotate the TCP about the horizontal axis through the pivot (the
//!    footprint's far side, on the table) parallel to the tangent, lifting the rim over the
//!    pivot until `pivot_overshoot` past the estimated balance angle — rotating about the
//!    contact is the no-slip constraint `v_contact ≈ 0`;
//! 4. retract: open, letting the part go over onto its front, lift the fingers clear, and turn
//!    upright above the part for the next look.
//!
//! The descent is guarded ([`super::guard`]): a table met early moves the pinch and the pivot
//! axis up to where it is.
//!
//! With `flip_support = "air"` (the paper's Table V "× Direct" ablation) the same pinch is
//! lifted `aerial_lift_m` clear of the table, the same rotation is made about the pivot line
//! raised by that much — the grasp alone carries the part's weight and moment through the turn —
//! and a guarded descent sets the far edge down where the pivot would have held it before the
//! same release. Only the support during the turn differs; a full 180° turn in the air is not
//! made because a parallel gripper that has turned a part over holds it from below and can only
//! drop it.

use super::guard::{descent, Guard};
use super::motion::{nearest_flip, path_length, Limits, Line, RetargetableLine, Rotation};
use super::pick_place::{RETARGET_GATE_M, RETARGET_TAU_S};
use super::sequence::{Action, GripperCmd, Path, Phases, PrimitiveFault};
use crate::anchoring::{anchor, AnchorObservation, PivotPlan, Primitive};
use crate::servo::safety::HELD_POINTS;
use agile_shared::config::{FlipSupport, PrimitivesConfig};
use agile_shared::tool::{PAD_HALF_LENGTH_M, PAD_HALF_WIDTH_M};
use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

const PHASES: &[&str] = &[
    "tangential_approach",
    "tangential_descend",
    "pivoting_grasp",
    "leverage_rotation",
    "release",
    "retract",
    "clear",
];

/// The phases of a flip in the air: the pinch is lifted, turned, and set down on its far edge.
const AIR_PHASES: &[&str] = &[
    "tangential_approach",
    "tangential_descend",
    "pivoting_grasp",
    "lift",
    "aerial_rotation",
    "set_down",
    "release",
    "retract",
    "clear",
];

/// Distance back along the approach axis the descent starts from (m).
const STANDOFF_M: f64 = 0.06;
/// The retract lifts the open fingers this far (m).
const RETRACT_M: f64 = 0.06;
/// The leverage rotation turns about a point this far beyond the perceived pivot (m). The
/// footprint's far side is measured to about a pixel (~1 mm on the table); rotating about a
/// point just outside the true edge lifts that edge by at most this·sin θ, where an axis inside
/// it would press the far corner into the table. The price: once the edge is more than the
/// simulator's 1 mm contact tolerance up (past about 30° for an edge where it was perceived),
/// the grasp carries the part in the air. An axis also 2 mm below the table keeps the edge
/// within 0.83 mm of it from 0 to 90°, but where the edge was perceived short it pressed the
/// part 2.0–2.8 mm into the table (4 of 29 held-out episodes on dev seed 7): keeping the
/// contact through the turn needs the wrist force in the loop, not a fixed offset.
const PIVOT_MARGIN_M: f64 = 0.002;

/// The leverage rotation stops short of this tilt (deg). Past vertical the part rests on the
/// outer edge of its end face and goes over only once its centre of mass passes that edge too,
/// at 180° minus the balance angle; let go in between it stands on end or falls back. Thin
/// parts balance at 85–88°, where balance + overshoot would cross 90° (seen in the simulator's
/// release record: did-104 let go at 91° fell back, three times).
pub const MAX_RELEASE_TILT_DEG: f64 = 89.0;
/// A part estimated to balance above this tilt (deg) leaves a window of at most a few degrees
/// short of vertical; when a flip there has let it fall back, the retry takes the window past
/// vertical instead ([`PivotFlip::past_vertical`]).
pub const NARROW_WINDOW_BALANCE_DEG: f64 = 85.0;

/// Primitive II.
#[derive(Debug, Clone)]
pub struct PivotFlip {
    plan: PivotPlan,
    cfg: PrimitivesConfig,
    reference: UnitQuaternion<f64>,
    past_vertical: bool,
    /// Where a flip in the air sets the part down: the end of its turn, lowered by the lift
    /// (planned when the turn is entered; moved up with a table met early).
    set_down: Option<Isometry3<f64>>,
}

impl PivotFlip {
    /// Flips the part `plan` describes, with the wrist turned the way nearer `reference`.
    /// `flip_support = "choose"` is the planner's to resolve ([`crate::agent::plan`]); a flip
    /// built with it is made on the table.
    pub fn new(plan: PivotPlan, cfg: &PrimitivesConfig, reference: UnitQuaternion<f64>) -> Self {
        let mut cfg = cfg.clone();
        if cfg.flip_support == FlipSupport::Choose {
            cfg.flip_support = FlipSupport::Table;
        }
        Self {
            plan,
            cfg,
            reference,
            past_vertical: false,
            set_down: None,
        }
    }

    fn phases(&self) -> &'static [&'static str] {
        match self.support() {
            FlipSupport::Air => AIR_PHASES,
            FlipSupport::Table | FlipSupport::Choose => PHASES,
        }
    }

    /// What carries the part while this flip turns it: the table or the grasp alone (never
    /// [`FlipSupport::Choose`], which [`PivotFlip::new`] resolves).
    pub fn support(&self) -> FlipSupport {
        self.cfg.flip_support
    }

    /// The same flip letting go past vertical, once the centre of mass has passed the outer edge
    /// of the part's end face too (180° minus the balance angle, plus the overshoot) — for a
    /// thin part (estimated balance above [`NARROW_WINDOW_BALANCE_DEG`]) that a release short of
    /// vertical let fall back. Unchanged for other parts.
    pub fn past_vertical(mut self) -> Self {
        self.past_vertical = self.balance_rad() > NARROW_WINDOW_BALANCE_DEG.to_radians();
        self
    }

    /// The plan as last re-targeted.
    pub fn plan(&self) -> &PivotPlan {
        &self.plan
    }

    /// TCP at the pinch. The tilted pad's tip edge slopes across the part's thickness: its lowest
    /// corner sits `tip_clearance` above the table (at most half the part's height), and the
    /// point where that edge crosses the part's mid-plane — where the pads grip a prism — lies
    /// `pivot_inset` inside the rim.
    pub fn grasp_tcp(&self) -> Isometry3<f64> {
        let p = &self.plan;
        let mut g = p.grasp;
        g.rotation = nearest_flip(&g.rotation, &self.reference);
        let a = g.rotation * Vector3::z();
        let x = g.rotation * Vector3::x();
        let lowest_z = self.lowest_clearance_m();
        let tip_z = lowest_z + PAD_HALF_WIDTH_M * x.z.abs();
        // Where along the tip edge (m from its middle, along x) the mid-plane is crossed.
        let s_mid = if x.z.abs() > 1e-6 {
            ((p.part_height_m / 2.0 - tip_z) / x.z).clamp(-PAD_HALF_WIDTH_M, PAD_HALF_WIDTH_M)
        } else {
            0.0
        };
        let x_h = Vector3::new(x.x, x.y, 0.0);
        let grip = p.rim + p.inward * self.cfg.pivot_inset_m;
        let tip =
            Vector3::new(grip.x, grip.y, self.cfg.table_z_m) - x_h * s_mid + Vector3::z() * tip_z;
        g.translation = Translation3::from(tip - a * PAD_HALF_LENGTH_M);
        g
    }

    /// Height of the tilted pads' lowest corner above the table at the pinch: `tip_clearance`,
    /// at most half the part's height (m).
    fn lowest_clearance_m(&self) -> f64 {
        self.cfg.tip_clearance_m.min(self.plan.part_height_m / 2.0)
    }

    /// The TCP upright (approach straight down, closing along the tangent) `hover` above the
    /// part's visible centroid.
    fn clear_pose(&self) -> Isometry3<f64> {
        let g = self.grasp_tcp();
        let a = g.rotation * Vector3::z();
        let upright = UnitQuaternion::rotation_between(&a, &-Vector3::z())
            .unwrap_or_else(UnitQuaternion::identity)
            * g.rotation;
        let c = self.plan.centroid;
        Isometry3::from_parts(
            Translation3::new(
                c.x,
                c.y,
                self.cfg.table_z_m + self.plan.part_height_m + self.cfg.hover_m,
            ),
            upright,
        )
    }

    fn standoff(&self) -> Isometry3<f64> {
        let g = self.grasp_tcp();
        let a = g.rotation * Vector3::z();
        Translation3::from(-a * STANDOFF_M) * g
    }

    /// Rotation needed: the estimated balance angle (centre of mass over the pivot, taking the
    /// visible centroid for it) plus the overshoot, but never past [`MAX_RELEASE_TILT_DEG`];
    /// past vertical, 180° minus the balance plus the overshoot (rad).
    pub fn rotation_rad(&self) -> f64 {
        let balance = self.balance_rad();
        let overshoot = self.cfg.pivot_overshoot_deg.to_radians();
        if self.past_vertical {
            std::f64::consts::PI - balance + overshoot
        } else {
            (balance + overshoot).min(MAX_RELEASE_TILT_DEG.to_radians())
        }
    }

    /// The tilt at which the centre of mass (taken at the visible centroid, half the height up)
    /// is above the pivot (rad).
    fn balance_rad(&self) -> f64 {
        let p = &self.plan;
        let s_c = (p.pivot - p.centroid).dot(&p.inward).max(0.0);
        s_c.atan2(p.part_height_m / 2.0)
    }
}

impl Phases for PivotFlip {
    fn name(&self) -> &'static str {
        match self.support() {
            FlipSupport::Air => "direct_flip",
            FlipSupport::Table | FlipSupport::Choose => "pivot_flip",
        }
    }

    fn phase_names(&self) -> &'static [&'static str] {
        self.phases()
    }

    fn guard(&self, i: usize) -> Option<Guard> {
        if !self.cfg.guard_contact {
            return None;
        }
        let clearance_m = match self.phases().get(i) {
            Some(&"tangential_descend") => self.lowest_clearance_m(),
            // The far edge is planned onto the table: the pivot's line, less the lift.
            Some(&"set_down") => 0.0,
            _ => return None,
        };
        Some(Guard {
            force_n: self.cfg.contact_force_n,
            clearance_m,
        })
    }

    /// The pinched rim, the pivot (the footprint's far side), the centroid and the midpoint
    /// between rim and pivot: turning about the pivot line lifts all of them, so one that goes
    /// under the table is a plan that presses the part into it.
    fn underside(&self) -> [Point3<f64>; HELD_POINTS] {
        let z = self.cfg.table_z_m;
        let p = &self.plan;
        let on_table = |q: Point3<f64>| Point3::new(q.x, q.y, z);
        [
            on_table(p.rim),
            on_table(p.pivot),
            on_table(p.centroid),
            on_table(nalgebra::center(&p.rim, &p.pivot)),
        ]
    }

    fn touched(&mut self, i: usize, table_offset_m: f64) {
        self.cfg.table_z_m += table_offset_m;
        if self.phases().get(i) == Some(&"set_down") {
            self.set_down = self
                .set_down
                .map(|g| Translation3::new(0.0, 0.0, table_offset_m) * g);
        }
    }

    fn enter(&mut self, i: usize, from: &Isometry3<f64>) -> Result<Action, PrimitiveFault> {
        let free = Limits {
            speed: self.cfg.speed_m_s,
            accel: self.cfg.accel_m_s2,
        };
        let slow = Limits {
            speed: self.cfg.contact_speed_m_s,
            accel: self.cfg.accel_m_s2,
        };
        let line = |to, lim| -> Result<Action, PrimitiveFault> {
            Ok(Action::Move(Path::Line(Line::new(*from, to, lim)?)))
        };
        let lift = Vector3::z() * self.cfg.aerial_lift_m;
        match self.phases()[i] {
            "tangential_approach" => Ok(Action::Move(Path::Retargetable(RetargetableLine::new(
                *from,
                self.standoff(),
                free,
                RETARGET_TAU_S,
            )?))),
            "tangential_descend" => Ok(Action::Move(descent(*from, self.grasp_tcp(), &self.cfg)?)),
            "pivoting_grasp" => Ok(Action::Grip(GripperCmd::Close {
                force_n: self.cfg.grip_force_n,
            })),
            "lift" => line(Translation3::from(lift) * from, slow),
            turn @ ("leverage_rotation" | "aerial_rotation") => {
                let p = &self.plan;
                // Lifting the rim over the pivot: rim − pivot = −L·inward rotates toward +z.
                let axis = Unit::new_normalize(Vector3::z().cross(&p.inward));
                // The pivot lies on the table, where the descent found it; in the air, the
                // same line raised by the lift.
                let on_table = Vector3::z() * (self.cfg.table_z_m - p.pivot.z);
                let raised = if turn == "aerial_rotation" {
                    lift
                } else {
                    Vector3::zeros()
                };
                let path = Path::Rotation(Rotation::new(
                    *from,
                    p.pivot + p.inward * PIVOT_MARGIN_M + on_table + raised,
                    axis,
                    self.rotation_rad(),
                    Limits {
                        speed: self.cfg.pivot_speed_rad_s,
                        accel: self.cfg.pivot_speed_rad_s * 2.0,
                    },
                )?);
                if turn == "aerial_rotation" {
                    self.set_down = Some(Translation3::from(-lift) * path.at(path.duration_s()));
                }
                Ok(Action::Move(path))
            }
            "set_down" => {
                // The turn that precedes this phase planned where it ends; entered without it
                // (never, in phase order), the part goes straight down by the lift.
                let goal = self
                    .set_down
                    .unwrap_or_else(|| Translation3::from(-lift) * from);
                Ok(Action::Move(descent(*from, goal, &self.cfg)?))
            }
            "release" => Ok(Action::Grip(GripperCmd::Open)),
            "retract" => {
                // Straight up: the part went over (or back) away from the open fingers, and
                // backing off along the now near-horizontal approach axis can stretch the arm
                // toward its elbow singularity.
                line(Translation3::new(0.0, 0.0, RETRACT_M) * from, slow)
            }
            _ => {
                // Upright again above the part, turning in free space at half the acceleration:
                // the next primitive starts from a well-conditioned pose, as Primitive I ends.
                let gentle = Limits {
                    speed: self.cfg.speed_m_s,
                    accel: self.cfg.accel_m_s2 / 2.0,
                };
                line(self.clear_pose(), gentle)
            }
        }
    }

    fn observe(
        &mut self,
        i: usize,
        obs: &AnchorObservation,
    ) -> Result<Option<Isometry3<f64>>, PrimitiveFault> {
        if i != 0 || obs.class != Face::Back {
            return Ok(None);
        }
        let Primitive::PivotFlip(plan) = anchor(obs, self.plan.pre_tilt_rad)? else {
            return Ok(None);
        };
        let before = self.standoff();
        let previous = std::mem::replace(&mut self.plan, plan);
        let after = self.standoff();
        if path_length(&before, &after) > RETARGET_GATE_M {
            self.plan = previous;
            return Ok(None);
        }
        Ok(Some(after))
    }
}
