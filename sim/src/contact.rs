//! Quasi-static contact model of a part pivoted against the table under a pinch grasp, and the
//! same grasp flipping the part in the air, so the two can be compared.
//!
//! The model lives in the vertical plane through the grasp point A (rim anchor) and the pivot B
//! (the outline's far side, where the part's bottom edge stays on the table). The gripper closes
//! along the edge tangent, so every in-plane load on the part is carried by pad friction:
//! a force limit `F_max = 2·μ_f·F_grip` and a torsional limit `M_max = 2·μ_f·F_grip·(2/3)·r_pad`
//! (two pads, uniform pressure on discs of radius r_pad), combined as the elliptical limit surface
//! `(F/F_max)² + (M/M_max)² ≤ 1` (Goyal et al.; used for prehensile pushing by Chavan-Dafle &
//! Rodriguez). Table contact at B is a Coulomb point contact: `N ≥ 0`, `|f| ≤ μ_t·N`. At each tilt
//! angle θ the part is in equilibrium (quasi-static: slow rotation, inertia neglected):
//!
//! - gravity moment about B: `τ_g = m·g·(x_c·cosθ − z_c·sinθ)`;
//! - the grasp supplies it as force ⊥ BA and moment, split by the least limit-surface load
//!   (no internal squeeze along BA is commanded because the arm rotates about the true contact);
//! - force balance gives the table's `f`, `N`; the wrist torque is the grasp wrench moved to the
//!   flange.
//!
//! Equations and sources are written out in sim/README.md.

use crate::pose::PartPose;
use crate::workpiece::Workpiece;
use crate::G_M_S2;
use agile_shared::Face;
use nalgebra::{Point3, UnitQuaternion, Vector3};

/// The mechanical setup of one pivot (or aerial) flip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotSetup {
    /// Part mass (kg).
    pub mass_kg: f64,
    /// Distance from pivot B to grasp A along the part, lying flat (m).
    pub lever_m: f64,
    /// Centre of mass relative to B: along B→A, and height above the table (m).
    pub com_m: [f64; 2],
    /// Height of the grasp point above the table, lying flat (m).
    pub grasp_height_m: f64,
    /// Part thickness (m).
    pub thickness_m: f64,
    /// Friction part–table.
    pub mu_table: f64,
    /// Friction part–finger pads.
    pub mu_finger: f64,
    /// Grip force (N).
    pub grip_force_n: f64,
    /// Effective pad contact radius for torsion (m).
    pub pad_radius_m: f64,
    /// Flange-to-grasp distance along the approach axis (m).
    pub tcp_offset_m: f64,
    /// Pre-tilt of the approach axis from vertical, away from the part (rad).
    pub pre_tilt_rad: f64,
    /// Largest moment the wrist may apply at the flange (N·m).
    pub wrist_limit_nm: f64,
}

/// 2F-85 pad contact radius used for torsional friction (m): the pads are 22 mm wide.
pub const PAD_RADIUS_M: f64 = 0.011;
/// Flange to fingertip-centre distance of a 2F-85 on a UR coupling (m).
pub const TCP_OFFSET_M: f64 = agile_shared::tool::TCP_OFFSET_M;
/// UR5e wrist joints' rated torque (N·m).
pub const WRIST_LIMIT_NM: f64 = 28.0;

impl PivotSetup {
    /// The setup for grasping `part` at outline vertex `rim_vertex`, pivoting about the outline's
    /// far side along the line from the anchor through the centroid.
    pub fn for_part(
        part: &Workpiece,
        rim_vertex: usize,
        grip_force_n: f64,
        pre_tilt_rad: f64,
    ) -> Self {
        let o = &part.def.outline_mm;
        let a = o[rim_vertex % o.len()];
        let al = a[0].hypot(a[1]).max(1e-9);
        // From A toward the centroid and beyond, to B.
        Self::for_grasp(
            part,
            a,
            [-a[0] / al, -a[1] / al],
            grip_force_n,
            pre_tilt_rad,
        )
    }

    /// The setup for a grasp at part-frame point `grasp_mm`, pivoting about the outline's extreme
    /// along the in-plane unit direction `toward_pivot` (the part tips about its support line
    /// perpendicular to it).
    pub fn for_grasp(
        part: &Workpiece,
        grasp_mm: [f64; 2],
        toward_pivot: [f64; 2],
        grip_force_n: f64,
        pre_tilt_rad: f64,
    ) -> Self {
        let e = toward_pivot;
        let dot = |p: [f64; 2]| p[0] * e[0] + p[1] * e[1];
        let b = part
            .def
            .outline_mm
            .iter()
            .map(|p| dot(*p))
            .fold(f64::NEG_INFINITY, f64::max);
        let com = part.def.com_offset_mm;
        let t = part.thickness_m();
        Self {
            mass_kg: part.def.mass_kg,
            lever_m: (b - dot(grasp_mm)) / 1000.0,
            com_m: [(b - dot(com)) / 1000.0, t / 2.0],
            grasp_height_m: t / 2.0,
            thickness_m: t,
            mu_table: part.def.friction_table,
            mu_finger: part.def.friction_finger,
            grip_force_n,
            pad_radius_m: PAD_RADIUS_M,
            tcp_offset_m: TCP_OFFSET_M,
            pre_tilt_rad,
            wrist_limit_nm: WRIST_LIMIT_NM,
        }
    }

    /// Pad force limit `2·μ_f·F_grip` (N).
    pub fn grasp_force_limit_n(&self) -> f64 {
        2.0 * self.mu_finger * self.grip_force_n
    }

    /// Pad torsional limit `2·μ_f·F_grip·(2/3)·r_pad` (N·m).
    pub fn grasp_moment_limit_nm(&self) -> f64 {
        2.0 * self.mu_finger * self.grip_force_n * (2.0 / 3.0) * self.pad_radius_m
    }

    /// Tilt at which the centre of mass passes over the pivot (rad): beyond it the part falls over
    /// onto its other face when released.
    pub fn balance_angle_rad(&self) -> f64 {
        self.com_m[0].atan2(self.com_m[1])
    }
}

/// Where the weight is carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// Pivoting on the table (extrinsic dexterity).
    Table,
    /// Held in the air by the grasp alone.
    Aerial,
}

/// Loads at one tilt angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotSample {
    /// Tilt (rad).
    pub theta_rad: f64,
    /// Table normal force (N); zero in the air.
    pub normal_n: f64,
    /// Table friction force (N).
    pub friction_n: f64,
    /// `|f| / (μ_t·N)`: ≤ 1 means no slip at the pivot.
    pub friction_use: f64,
    /// Grasp force on the part (N).
    pub grasp_force_n: f64,
    /// Grasp moment on the part about the grasp axis (N·m).
    pub grasp_moment_nm: f64,
    /// Limit-surface load of the grasp: ≤ 1 means the part does not slip in the fingers.
    pub grasp_load: f64,
    /// Moment the wrist must apply at the flange (N·m).
    pub wrist_torque_nm: f64,
}

/// What went wrong, and where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PivotFailure {
    /// The pivot slides on the table.
    TableSlip {
        /// Tilt (rad).
        theta_rad: f64,
        /// `|f| / (μ_t·N)` there.
        friction_use: f64,
    },
    /// The table would have to pull: the part lifts off the pivot.
    LiftOff {
        /// Tilt (rad).
        theta_rad: f64,
    },
    /// The part slips or turns in the fingers.
    GraspSlip {
        /// Tilt (rad).
        theta_rad: f64,
        /// Limit-surface load there.
        load: f64,
    },
    /// The wrist torque exceeds its rating: protective stop.
    TorqueOverload {
        /// Tilt (rad).
        theta_rad: f64,
        /// Torque needed (N·m).
        torque_nm: f64,
    },
}

/// The loads along a flip and its verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct PivotResult {
    /// Table or aerial.
    pub support: Support,
    /// Loads at each sampled angle.
    pub samples: Vec<PivotSample>,
    /// The first failure, if any.
    pub failure: Option<PivotFailure>,
    /// Largest friction use at the pivot.
    pub max_friction_use: f64,
    /// Largest grasp load.
    pub max_grasp_load: f64,
    /// Largest wrist torque (N·m).
    pub max_wrist_torque_nm: f64,
}

impl PivotResult {
    /// Whether the whole rotation is feasible.
    pub fn feasible(&self) -> bool {
        self.failure.is_none()
    }
}

fn rot(theta: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

fn cross(r: [f64; 2], f: [f64; 2]) -> f64 {
    // Moment about the axis normal to the (x, z) plane, positive lifting A.
    r[0] * f[1] - r[1] * f[0]
}

/// Loads at tilt `theta` for the given support.
pub fn sample(s: &PivotSetup, support: Support, theta: f64) -> PivotSample {
    let mg = s.mass_kg * G_M_S2;
    let (fmax, mmax) = (s.grasp_force_limit_n(), s.grasp_moment_limit_nm());
    let a0 = [s.lever_m, s.grasp_height_m];
    // Flange relative to A: up and away from the part along the pre-tilted approach axis.
    let w_rel = rot(
        theta,
        [
            s.tcp_offset_m * s.pre_tilt_rad.sin(),
            s.tcp_offset_m * s.pre_tilt_rad.cos(),
        ],
    );
    let r_wa = [-w_rel[0], -w_rel[1]];
    match support {
        Support::Table => {
            let tau_g = mg * (s.com_m[0] * theta.cos() - s.com_m[1] * theta.sin());
            let ra = rot(theta, a0);
            let rho = ra[0].hypot(ra[1]);
            let d2 = (fmax * rho).powi(2) + mmax * mmax;
            let (f_perp, m) = if d2 > 0.0 {
                (tau_g * fmax * fmax * rho / d2, tau_g * mmax * mmax / d2)
            } else {
                (f64::INFINITY, 0.0)
            };
            let phi = ra[1].atan2(ra[0]);
            let f = [-f_perp * phi.sin(), f_perp * phi.cos()];
            let friction = -f[0];
            let normal = mg - f[1];
            let friction_use = if normal > 0.0 {
                friction.abs() / (s.mu_table * normal)
            } else {
                f64::INFINITY
            };
            PivotSample {
                theta_rad: theta,
                normal_n: normal,
                friction_n: friction,
                friction_use,
                grasp_force_n: f_perp.abs(),
                grasp_moment_nm: m,
                grasp_load: if d2 > 0.0 {
                    tau_g.abs() / d2.sqrt()
                } else {
                    f64::INFINITY
                },
                wrist_torque_nm: (m + cross(r_wa, f)).abs(),
            }
        }
        Support::Aerial => {
            let rc = rot(
                theta,
                [s.com_m[0] - s.lever_m, s.com_m[1] - s.grasp_height_m],
            );
            let f = [0.0, mg];
            let m = -cross(rc, [0.0, -mg]);
            let load = ((mg / fmax).powi(2) + (m / mmax).powi(2)).sqrt();
            PivotSample {
                theta_rad: theta,
                normal_n: 0.0,
                friction_n: 0.0,
                friction_use: 0.0,
                grasp_force_n: mg,
                grasp_moment_nm: m,
                grasp_load: load,
                wrist_torque_nm: (m + cross(r_wa, f)).abs(),
            }
        }
    }
}

/// Evaluates a rotation from 0 to `theta_end_rad` in `steps` samples and returns the first
/// failure: table slip or lift-off (table support only), grasp slip, wrist overload.
pub fn rotate(s: &PivotSetup, support: Support, theta_end_rad: f64, steps: usize) -> PivotResult {
    let steps = steps.max(2);
    let mut out = PivotResult {
        support,
        samples: Vec::with_capacity(steps),
        failure: None,
        max_friction_use: 0.0,
        max_grasp_load: 0.0,
        max_wrist_torque_nm: 0.0,
    };
    for k in 0..steps {
        let theta = theta_end_rad * k as f64 / (steps - 1) as f64;
        let smp = sample(s, support, theta);
        out.max_friction_use = out.max_friction_use.max(smp.friction_use);
        out.max_grasp_load = out.max_grasp_load.max(smp.grasp_load);
        out.max_wrist_torque_nm = out.max_wrist_torque_nm.max(smp.wrist_torque_nm);
        if out.failure.is_none() {
            out.failure = if support == Support::Table && smp.normal_n < 0.0 {
                Some(PivotFailure::LiftOff { theta_rad: theta })
            } else if support == Support::Table && smp.friction_use > 1.0 {
                Some(PivotFailure::TableSlip {
                    theta_rad: theta,
                    friction_use: smp.friction_use,
                })
            } else if smp.grasp_load > 1.0 {
                Some(PivotFailure::GraspSlip {
                    theta_rad: theta,
                    load: smp.grasp_load,
                })
            } else if smp.wrist_torque_nm > s.wrist_limit_nm {
                Some(PivotFailure::TorqueOverload {
                    theta_rad: theta,
                    torque_nm: smp.wrist_torque_nm,
                })
            } else {
                None
            };
        }
        out.samples.push(smp);
    }
    out
}

/// Where a part comes to rest after toppling over its pivot: rotated by π about the pivot line,
/// first about the bottom edge at B, then about the former top edge, so the centroid moves to
/// `B + (s_c + h)·e` where `e` points from the anchor through the centroid toward B.
pub fn topple_over_pivot(pose: &PartPose, part: &Workpiece, rim_vertex: usize) -> PartPose {
    let t = part.thickness_m();
    let o = &part.def.outline_mm;
    let a = o[rim_vertex % o.len()];
    let al = a[0].hypot(a[1]).max(1e-9);
    let e_part = [-a[0] / al, -a[1] / al];
    let b = o
        .iter()
        .map(|p| p[0] * e_part[0] + p[1] * e_part[1])
        .fold(f64::NEG_INFINITY, f64::max);
    let e = pose.top_dir_world(e_part);
    let s_c = b / 1000.0; // centroid is the part origin
    let c_new = Point3::new(pose.x_m, pose.y_m, 0.0) + e * (2.0 * s_c + t);
    // Orientation: a half turn about the horizontal pivot axis.
    let axis = Vector3::z().cross(&e);
    let turn =
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), std::f64::consts::PI);
    let r = turn * pose.isometry(t).rotation;
    let x_axis = r * Vector3::x();
    let z_axis = r * Vector3::z();
    PartPose {
        x_m: c_new.x,
        y_m: c_new.y,
        yaw_rad: x_axis.y.atan2(x_axis.x),
        face: if z_axis.z > 0.0 {
            Face::Front
        } else {
            Face::Back
        },
    }
}

/// Loads of a part carried in the air by a pinch grasp, in 3-D: gravity at the centre of mass,
/// carried by pad friction (force ≤ `F_max`) and pad torsion about the closing axis (≤ `M_max`),
/// combined by the same elliptical limit surface as the pivot; the wrist carries the weight's
/// moment about the flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AerialLoad {
    /// Limit-surface load of the grasp: ≤ 1 holds.
    pub grasp_load: f64,
    /// Moment of the weight about the flange (N·m).
    pub wrist_torque_nm: f64,
}

/// The aerial load for a part of `mass_kg` with centre of mass `com`, grasped at `grasp` with
/// closing axis `closing` (unit), the flange at `flange` (all world frame, m), and pad limits
/// `force_limit_n` / `moment_limit_nm`.
pub fn aerial_load(
    mass_kg: f64,
    com: &Point3<f64>,
    grasp: &Point3<f64>,
    closing: &Vector3<f64>,
    flange: &Point3<f64>,
    force_limit_n: f64,
    moment_limit_nm: f64,
) -> AerialLoad {
    let w = Vector3::new(0.0, 0.0, -mass_kg * G_M_S2);
    // Weight component along the closing axis presses one pad and is carried by normal force,
    // not friction; the rest is in the pad plane.
    let along = closing.dot(&w);
    let in_plane = (w - closing * along).norm();
    let torsion = (com - grasp).cross(&w).dot(closing);
    let grasp_load = if force_limit_n > 0.0 && moment_limit_nm > 0.0 {
        ((in_plane / force_limit_n).powi(2) + (torsion / moment_limit_nm).powi(2)).sqrt()
    } else {
        f64::INFINITY
    };
    AerialLoad {
        grasp_load,
        wrist_torque_nm: (com - flange).cross(&w).norm(),
    }
}
