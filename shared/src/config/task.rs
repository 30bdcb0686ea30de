//! `[primitives]` and `[task]` of `configs/edge.toml`: how the two primitives move, and what a
//! task is asked to achieve.

use super::{in_range, Invalid};
use serde::{Deserialize, Serialize};

/// `[primitives]`: motion parameters of Primitive I (pick-and-place) and Primitive II (pivot).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrimitivesConfig {
    /// Free-space TCP speed (m/s) of the trapezoidal profile.
    pub speed_m_s: f64,
    /// Free-space TCP acceleration (m/s²).
    pub accel_m_s2: f64,
    /// Speed of the last few centimetres toward a grasp or a place (m/s).
    pub contact_speed_m_s: f64,
    /// Height of the approach and retreat points above a grasp or a place (m).
    pub hover_m: f64,
    /// Grip force (N), within the 2F-85's 20..=235.
    pub grip_force_n: f64,
    /// Pre-tilt θ_pre of Primitive II's approach from vertical, away from the part (degrees).
    pub pre_tilt_deg: f64,
    /// How far inside the rim the pads pinch (m).
    pub pivot_inset_m: f64,
    /// Rotation beyond the estimated balance angle before letting go (degrees).
    pub pivot_overshoot_deg: f64,
    /// Angular speed of the leverage rotation (rad/s).
    pub pivot_speed_rad_s: f64,
    /// Height of the pad tips above the table at a grasp (m), capped at half the part's height.
    pub tip_clearance_m: f64,
    /// Height of the table top in the robot's base frame (m), as the cell's calibration has it:
    /// the height descents plan to.
    pub table_z_m: f64,
    /// Whether descents to a grasp or a place are guarded by the wrist force: a descent that
    /// meets the table early (it is higher than `table_z_m`) stops there, backs off to its
    /// clearance and the rest of the primitive plans to the table where it was met.
    pub guard_contact: bool,
    /// Rise of the wrist's vertical force over its reading when the descent began at which a
    /// guarded descent counts the table met (N). Above the sensor's noise (a UR e-Series reads
    /// a few newtons) and well under the controller's 150 N safety stop.
    pub contact_force_n: f64,
    /// The last stretch of a guarded descent, where the table may be met (m): how far above
    /// `table_z_m` the table could be, the calibration's error.
    pub contact_band_m: f64,
    /// Speed of that stretch (m/s). A contact is felt one control period after it began (and
    /// once the force has risen past `contact_force_n`), so the pads press into the table about
    /// this times the period further: 0.3 mm at 15 mm/s and 50 Hz.
    pub search_speed_m_s: f64,
    /// What carries a Back part while Primitive II turns it over: the table it pivots on, or
    /// the grasp alone in the air (the paper's Table V "× Direct" ablation).
    pub flip_support: FlipSupport,
    /// How high a flip in the air lifts the pinched part before turning it, and lowers it
    /// again to set its far edge down (m).
    pub aerial_lift_m: f64,
    /// The part–table friction coefficient a flip is chosen by (`flip_support = "choose"`):
    /// the lowest the cell expects of its parts on its table, since a part's own is not
    /// known before it is handled. A pivot whose estimated friction demand exceeds it is
    /// made in the air instead. Dry plastics and anodised aluminium on a steel or laminate
    /// top range about 0.3–0.6: the default takes the low end.
    pub table_friction: f64,
}

/// What carries the part while it is turned over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlipSupport {
    /// Pivoting on the table about the footprint's far edge (extrinsic dexterity).
    #[default]
    Table,
    /// Lifted clear and turned in the air by the grasp alone, then set down on its far edge
    /// at the same tilt and let go: the same anchor and release as the pivot, without the
    /// table's support during the turn.
    Air,
    /// Chosen per flip: on the table where the pivot's estimated friction demand is within
    /// `table_friction`, in the air where it is not or where a pivot of this task has
    /// already let the part fall back (the planner's choice, edge/src/agent/plan.rs).
    Choose,
}

impl Default for PrimitivesConfig {
    fn default() -> Self {
        Self {
            speed_m_s: 0.25,
            accel_m_s2: 0.8,
            contact_speed_m_s: 0.05,
            hover_m: 0.08,
            grip_force_n: 100.0,
            pre_tilt_deg: 25.0,
            pivot_inset_m: 0.008,
            pivot_overshoot_deg: 5.0,
            pivot_speed_rad_s: 0.6,
            tip_clearance_m: 0.003,
            table_z_m: 0.0,
            guard_contact: true,
            contact_force_n: 10.0,
            contact_band_m: 0.008,
            search_speed_m_s: 0.015,
            flip_support: FlipSupport::Table,
            aerial_lift_m: 0.05,
            table_friction: 0.3,
        }
    }
}

/// `[task]`: where a rectified part goes and when the agent gives up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Goal centroid `[x, y]` on the table (m, base frame).
    pub goal_xy_m: [f64; 2],
    /// The agent counts the part placed when it sees it front up this close to the goal (m).
    /// The default, 8 mm, is the task's 10 mm less 2 mm for the error of the segmented
    /// centroid (under 1 mm against the truth in simulation, docs/closed-loop.md; a real depth
    /// sensor is noisier). A tighter check re-places parts that are already placed, and each
    /// re-place risks more than it gains.
    pub place_tolerance_m: f64,
    /// Primitives tried before a task is given up.
    pub max_primitives: u32,
    /// A look that reads a part back up right after a pick-and-place carried it front up (one
    /// of the two places misread it) is settled by carrying the part to a third place and
    /// looking there before any flip (docs/closed-loop.md, "A contradicting look settled at a
    /// third place"); false believes the contradicting look at once and flips.
    pub recheck: bool,
    /// Joint positions the arm starts from and returns to (rad).
    pub home_q_rad: [f64; 6],
    /// A file holding the task in flight (written when one starts, removed when it ends), so
    /// that an edge restarted mid-task reports that task failed (`interrupted`, with the fault
    /// `edge_restart`) at its next start. Unset: no journal, and a task cut by a restart is
    /// never reported. Its folder is created; a path relative to the working directory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub journal: Option<std::path::PathBuf>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            goal_xy_m: [0.45, 0.0],
            place_tolerance_m: 0.008,
            max_primitives: 4,
            recheck: true,
            // Elbow up, tool pointing down, TCP at (0.40, 0, 0.30) m.
            home_q_rad: [2.802, -1.844, 1.839, -1.566, -1.571, -1.911],
            journal: None,
        }
    }
}

impl PrimitivesConfig {
    /// Range checks, naming `[primitives]` keys.
    pub fn validate(&self) -> Result<(), Invalid> {
        in_range("primitives.speed_m_s", self.speed_m_s, 0.001, 1.0)?;
        in_range("primitives.accel_m_s2", self.accel_m_s2, 0.01, 10.0)?;
        in_range(
            "primitives.contact_speed_m_s",
            self.contact_speed_m_s,
            0.001,
            0.25,
        )?;
        in_range("primitives.hover_m", self.hover_m, 0.01, 0.3)?;
        in_range("primitives.grip_force_n", self.grip_force_n, 20.0, 235.0)?;
        in_range("primitives.pre_tilt_deg", self.pre_tilt_deg, 0.0, 60.0)?;
        in_range("primitives.pivot_inset_m", self.pivot_inset_m, 0.001, 0.04)?;
        in_range(
            "primitives.pivot_overshoot_deg",
            self.pivot_overshoot_deg,
            0.0,
            45.0,
        )?;
        in_range(
            "primitives.pivot_speed_rad_s",
            self.pivot_speed_rad_s,
            0.05,
            3.0,
        )?;
        in_range(
            "primitives.tip_clearance_m",
            self.tip_clearance_m,
            0.0,
            0.02,
        )?;
        in_range("primitives.table_z_m", self.table_z_m, -0.2, 0.2)?;
        in_range(
            "primitives.contact_force_n",
            self.contact_force_n,
            2.0,
            100.0,
        )?;
        in_range("primitives.contact_band_m", self.contact_band_m, 0.0, 0.05)?;
        in_range("primitives.aerial_lift_m", self.aerial_lift_m, 0.01, 0.3)?;
        in_range("primitives.table_friction", self.table_friction, 0.05, 1.5)?;
        in_range(
            "primitives.search_speed_m_s",
            self.search_speed_m_s,
            0.001,
            self.contact_speed_m_s,
        )
    }
}

impl TaskConfig {
    /// Range checks, naming `[task]` keys.
    pub fn validate(&self) -> Result<(), Invalid> {
        for (i, v) in self.goal_xy_m.iter().enumerate() {
            in_range(&format!("task.goal_xy_m[{i}]"), *v, -1.0, 1.0)?;
        }
        in_range(
            "task.place_tolerance_m",
            self.place_tolerance_m,
            0.0005,
            0.05,
        )?;
        in_range(
            "task.max_primitives",
            f64::from(self.max_primitives),
            1.0,
            20.0,
        )?;
        for (i, v) in self.home_q_rad.iter().enumerate() {
            in_range(&format!("task.home_q_rad[{i}]"), *v, -6.3, 6.3)?;
        }
        Ok(())
    }
}
