//! Primitive I, stable pick-and-place at the centroid anchor: approach a hover point above the
//! grasp (re-targeted by new anchors), descend along the surface normal, close, lift, carry to
//! the goal, lower, open, retreat. Every path is a straight line on a trapezoidal profile. The
//! descent and the lowering are guarded ([`super::guard`]): a table met early moves the grasp,
//! and the place after it, up to where it is.

use super::guard::{descent, Guard};
use super::motion::{nearest_flip, path_length, Limits, Line, RetargetableLine};
use super::sequence::{Action, GripperCmd, Path, Phases, PrimitiveFault};
use crate::anchoring::{anchor, AnchorObservation, PickPlan, Primitive};
use crate::servo::safety::HELD_POINTS;
use agile_shared::config::PrimitivesConfig;
use agile_shared::tool::PAD_HALF_LENGTH_M;
use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const PHASES: &[&str] = &[
    "approach", "descend", "grasp", "lift", "transfer", "lower", "release", "retreat",
];

/// Time constant of the approach goal's re-target filter (s).
pub const RETARGET_TAU_S: f64 = 0.3;
/// A re-target farther than this from the current goal (path length: metres, or radians at
/// 0.3 m) is not the same anchor seen again, and is ignored (m).
pub const RETARGET_GATE_M: f64 = 0.02;

/// Primitive I.
#[derive(Debug, Clone)]
pub struct PickPlace {
    plan: PickPlan,
    cfg: PrimitivesConfig,
    goal_xy_m: [f64; 2],
    goal_yaw_rad: Option<f64>,
    pre_tilt_rad: f64,
    reference: UnitQuaternion<f64>,
}

/// How far above where it was picked up the part is set down (m): released, not pressed.
const SET_DOWN_M: f64 = 0.001;

impl PickPlace {
    /// Picks the part `plan` describes and places it centred on `goal_xy_m`, with the wrist
    /// turned the way nearer `reference` (the TCP orientation it starts from).
    pub fn new(
        plan: PickPlan,
        cfg: &PrimitivesConfig,
        goal_xy_m: [f64; 2],
        reference: UnitQuaternion<f64>,
    ) -> Self {
        Self {
            plan,
            cfg: cfg.clone(),
            goal_xy_m,
            goal_yaw_rad: None,
            pre_tilt_rad: cfg.pre_tilt_deg.to_radians(),
            reference,
        }
    }

    /// The same primitive setting the part's major axis down at `goal_yaw_rad` (world, rad;
    /// an axis, so modulo π); `None` keeps the yaw it was picked at.
    pub fn to_yaw(mut self, goal_yaw_rad: Option<f64>) -> Self {
        self.goal_yaw_rad = goal_yaw_rad;
        self
    }

    /// The turn about the vertical between grasp and place that sets the major axis on the
    /// goal yaw (rad, within ±π/2: the axis has no direction, and the smaller turn asks less of
    /// the wrist); 0 without a goal yaw.
    pub fn place_turn_rad(&self) -> f64 {
        let Some(goal) = self.goal_yaw_rad else {
            return 0.0;
        };
        // The grasp frame's x lies along the major axis (anchoring::anchor).
        let x = self.plan.grasp.rotation * Vector3::x();
        half_turn_wrapped(goal - x.y.atan2(x.x))
    }

    /// The plan as last re-targeted.
    pub fn plan(&self) -> &PickPlan {
        &self.plan
    }

    /// Height of the pad tips above the table at the grasp: `tip_clearance`, at most half the
    /// part's height, so the pads overlap it (m).
    fn tip_clearance_m(&self) -> f64 {
        self.cfg.tip_clearance_m.min(self.plan.part_height_m / 2.0)
    }

    /// TCP at the grasp: pad tips [`Self::tip_clearance_m`] above the table.
    pub fn grasp_tcp(&self) -> Isometry3<f64> {
        let tip_z = self.cfg.table_z_m + self.tip_clearance_m();
        let mut g = self.plan.grasp;
        g.rotation = nearest_flip(&g.rotation, &self.reference);
        let a = self.plan.approach;
        // Tip = TCP + h·a; the tip goes to (anchor x, y, tip_z).
        let tip = Vector3::new(g.translation.x, g.translation.y, tip_z);
        g.translation = Translation3::from(tip - a * PAD_HALF_LENGTH_M);
        g
    }

    fn above(&self, p: &Isometry3<f64>) -> Isometry3<f64> {
        Translation3::new(0.0, 0.0, self.cfg.hover_m) * p
    }

    fn place_tcp(&self) -> Isometry3<f64> {
        let mut p = self.grasp_tcp();
        // The centroid goes on the goal; the fingers hold the part where they grasped it, off
        // the centroid by what the grasp point is, turned with the part. Set down a little
        // above where it was picked.
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.place_turn_rad());
        let (g, c) = (self.plan.grasp.translation.vector, self.plan.centroid);
        let off = turn * Vector3::new(g.x - c.x, g.y - c.y, 0.0);
        p.translation = Translation3::new(
            self.goal_xy_m[0] + off.x,
            self.goal_xy_m[1] + off.y,
            p.translation.z + SET_DOWN_M,
        );
        p.rotation = turn * p.rotation;
        p
    }

    fn free(&self) -> Limits {
        Limits {
            speed: self.cfg.speed_m_s,
            accel: self.cfg.accel_m_s2,
        }
    }

    fn slow(&self) -> Limits {
        Limits {
            speed: self.cfg.contact_speed_m_s,
            accel: self.cfg.accel_m_s2,
        }
    }
}

/// `a` moved by whole half turns into (−π/2, π/2].
pub fn half_turn_wrapped(a: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let w = a - PI * (a / PI).round();
    if w <= -FRAC_PI_2 {
        w + PI
    } else {
        w
    }
}

impl Phases for PickPlace {
    fn name(&self) -> &'static str {
        "pick_place"
    }

    /// The grasp closes on a settled arm: the pads straddle a part lying flat by its sides, at
    /// half its height, which on sheet stock is a millimetre or two. (The pivot flip's grasp
    /// pinches the rim from a tilted approach and does not wait: measured, waiting moved two
    /// marginal flips of training parts short of their balance angle, docs/closed-loop.md.)
    fn settles_before_close(&self, i: usize) -> bool {
        PHASES.get(i) == Some(&"grasp")
    }

    fn phase_names(&self) -> &'static [&'static str] {
        PHASES
    }

    /// The descent ends with the pad tips their clearance above the table; the lowering with
    /// the part's underside [`SET_DOWN_M`] above it.
    fn guard(&self, i: usize) -> Option<Guard> {
        let clearance_m = match PHASES.get(i) {
            Some(&"descend") => self.tip_clearance_m(),
            Some(&"lower") => SET_DOWN_M,
            _ => return None,
        };
        self.cfg.guard_contact.then_some(Guard {
            force_n: self.cfg.contact_force_n,
            clearance_m,
        })
    }

    fn touched(&mut self, _i: usize, table_offset_m: f64) {
        self.cfg.table_z_m += table_offset_m;
    }

    /// Under the centroid and under the grasp: the part is carried flat, so its underside is
    /// the plane through them.
    fn underside(&self) -> [Point3<f64>; HELD_POINTS] {
        let z = self.cfg.table_z_m;
        let (c, g) = (self.plan.centroid, self.grasp_tcp().translation.vector);
        let (c, g) = (Point3::new(c.x, c.y, z), Point3::new(g.x, g.y, z));
        [c, g, c, g]
    }

    fn enter(&mut self, i: usize, from: &Isometry3<f64>) -> Result<Action, PrimitiveFault> {
        let line = |to, lim| -> Result<Action, PrimitiveFault> {
            Ok(Action::Move(Path::Line(Line::new(*from, to, lim)?)))
        };
        match PHASES[i] {
            "approach" => Ok(Action::Move(Path::Retargetable(RetargetableLine::new(
                *from,
                self.above(&self.grasp_tcp()),
                self.free(),
                RETARGET_TAU_S,
            )?))),
            "descend" => Ok(Action::Move(descent(*from, self.grasp_tcp(), &self.cfg)?)),
            "grasp" => Ok(Action::Grip(GripperCmd::Close {
                force_n: self.cfg.grip_force_n,
            })),
            "lift" => line(self.above(from), self.slow()),
            "transfer" => line(self.above(&self.place_tcp()), self.free()),
            "lower" => Ok(Action::Move(descent(*from, self.place_tcp(), &self.cfg)?)),
            "release" => Ok(Action::Grip(GripperCmd::Open)),
            _ => line(self.above(from), self.slow()),
        }
    }

    fn observe(
        &mut self,
        i: usize,
        obs: &AnchorObservation,
    ) -> Result<Option<Isometry3<f64>>, PrimitiveFault> {
        if i != 0 || obs.class != Face::Front {
            return Ok(None);
        }
        let Primitive::PickPlace(plan) = anchor(obs, self.pre_tilt_rad)? else {
            return Ok(None);
        };
        let before = self.above(&self.grasp_tcp());
        let previous = std::mem::replace(&mut self.plan, plan);
        let after = self.above(&self.grasp_tcp());
        if path_length(&before, &after) > RETARGET_GATE_M {
            self.plan = previous;
            return Ok(None);
        }
        Ok(Some(after))
    }
}
