//! The simulated cell as one world: the arm's servo model, the gripper, and a part that rests on
//! the table, is held in the fingers, or pivots on the table while held. Stepping it advances
//! the physics in 2 ms ticks and accumulates what the judge needs ([`EpisodeLog`]).
//!
//! - Grasping: when the closing pads meet material (see [`fingers::pad_contact`]) the part,
//!   pushed across the table until both pads touch, is held rigidly.
//! - Held: the part follows the TCP. Each tick the world finds its lowest corner. Touching the
//!   table while tilted is a pivot: the quasi-static model of [`crate::contact`] is evaluated at
//!   the current tilt for table slip, grasp slip and wrist torque, and the contact's travel
//!   across the table is measured (the no-slip constraint `v_contact ≈ 0`). Off the table it is
//!   carried: the 3-D aerial grasp load and wrist torque are evaluated.
//! - Released: the part settles ([`settle::release`]), falling flat or rotating about its
//!   touching edge, toppling over when its centre of mass has passed above the edge.
//!
//! - The table pushes back on whatever goes below its top ([`table`]): the wrist sensor reads
//!   that force, and past the controller's force limit the arm stops.
//!
//! Ground truth stays in here; the agent sees only the arm's joints, the gripper's registers and
//! camera frames.

pub mod fingers;
pub mod settle;
pub mod table;

use crate::arm::{ArmFault, ArmSim, ServoParams, TICK_S};
use crate::contact::{self, PivotSetup, Support, TCP_OFFSET_M, WRIST_LIMIT_NM};
use crate::gripper::{GripperError, GripperSim};
use crate::judge::{EpisodeLog, Incident, Release};
use crate::pose::PartPose;
use crate::render::{Frame, Look, Renderer};
use crate::workpiece::Workpiece;
use agile_shared::kinematics::{DhParams, Joints, Singularity, SingularityMargins};
use agile_vision::calib::Board;
use fingers::PadContact;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use table::{TableContact, FORCE_LIMIT_N};

/// Tilt below which a held part touching the table counts as lying on it, not pivoting (rad).
const PIVOT_MIN_TILT_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

#[derive(Debug, Clone)]
enum PartState {
    Resting,
    Held(Held),
}

#[derive(Debug, Clone)]
struct Held {
    /// Part frame relative to the TCP.
    in_tcp: Isometry3<f64>,
    /// Part-frame normal that was up at the grasp.
    up: Vector3<f64>,
    /// Part-frame grasp point (mm).
    grasp_mm: [f64; 2],
    /// Where the pivot contact started, and the horizontal direction it may not move along.
    pivot_start: Option<(Point3<f64>, Vector3<f64>)>,
}

/// The wrench the wrist's force/torque sensor reads (world axes, at the flange).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Force on the flange (N).
    pub force_n: [f64; 3],
    /// Torque on the flange (N·m).
    pub torque_nm: [f64; 3],
}

/// Why a part cannot be placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PlaceError {
    /// The fingers hold the current part.
    #[error("the gripper holds the current part; open it before loading another")]
    Held,
}

fn fresh_log(pose: PartPose) -> EpisodeLog {
    EpisodeLog {
        incidents: Vec::new(),
        duration_s: 0.0,
        final_pose: Some(pose),
        max_release_height_m: 0.0,
        min_finger_clearance_m: f64::INFINITY,
        min_wrist_clearance_m: f64::INFINITY,
        max_part_penetration_m: 0.0,
        max_pivot_slide_m: 0.0,
        min_manipulability: (f64::INFINITY, None),
        releases: Vec::new(),
    }
}

/// The simulated cell.
#[derive(Debug, Clone)]
pub struct World {
    part: Workpiece,
    part_iso: Isometry3<f64>,
    state: PartState,
    arm: ArmSim,
    dh: DhParams,
    tool: Isometry3<f64>,
    gripper: GripperSim,
    tick_acc_s: f64,
    /// Simulated time the current episode (part) began (s).
    episode_start_s: f64,
    /// False from a release until the fingertips are out of the part: opening fingers move away
    /// from a part they just let go, they do not run into it.
    clear_of_part: bool,
    wrench: Wrench,
    log: EpisodeLog,
    margins: SingularityMargins,
    /// A calibration board mounted on the flange, and where on it.
    board: Option<(Board, Isometry3<f64>)>,
}

impl World {
    /// A world with `part` resting at `pose` and the arm at `q0`.
    pub fn new(dh: DhParams, q0: Joints, part: Workpiece, pose: PartPose) -> Self {
        let part_iso = pose.isometry(part.thickness_m());
        let arm = ArmSim::new(dh, q0);
        let mut w = Self {
            part,
            part_iso,
            state: PartState::Resting,
            arm,
            dh,
            tool: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, TCP_OFFSET_M),
                UnitQuaternion::identity(),
            ),
            gripper: GripperSim::default(),
            tick_acc_s: 0.0,
            episode_start_s: 0.0,
            clear_of_part: true,
            wrench: Wrench::default(),
            log: fresh_log(pose),
            margins: SingularityMargins::default(),
            board: None,
        };
        w.observe();
        w
    }

    /// Puts `part` on the table at `pose` in place of the current one (an operator loading the
    /// cell) and starts a new episode log. Refused while the fingers hold the part.
    pub fn place(&mut self, part: Workpiece, pose: PartPose) -> Result<(), PlaceError> {
        if matches!(self.state, PartState::Held(_)) {
            return Err(PlaceError::Held);
        }
        self.part_iso = pose.isometry(part.thickness_m());
        self.part = part;
        self.state = PartState::Resting;
        self.clear_of_part = true;
        self.log = fresh_log(pose);
        self.episode_start_s = self.time_s();
        self.observe();
        Ok(())
    }

    /// The part.
    pub fn part(&self) -> &Workpiece {
        &self.part
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.arm.time_s()
    }

    /// Joint positions (rad), as RTDE `actual_q` reports them.
    pub fn q(&self) -> Joints {
        self.arm.q()
    }

    /// Joint velocities (rad/s), as RTDE `actual_qd`.
    pub fn qd(&self) -> Joints {
        self.arm.qd()
    }

    /// TCP pose (fingertip-pad centre).
    pub fn tcp(&self) -> Isometry3<f64> {
        self.arm.flange() * self.tool
    }

    /// Mounts `board` on the flange at `flange_from_board` (a person fixing the calibration
    /// target to the tool), or takes it off (`None`). The board has no mass or contact: it is
    /// only seen.
    pub fn mount_board(&mut self, board: Option<(Board, Isometry3<f64>)>) {
        self.board = board;
    }

    /// The mounted board and where it is now (world frame), from the arm's actual joints.
    pub fn board(&self) -> Option<(Board, Isometry3<f64>)> {
        self.board.map(|(b, fb)| (b, self.arm.flange() * fb))
    }

    /// The arm's protective stop, if one happened.
    pub fn arm_fault(&self) -> Option<&ArmFault> {
        self.arm.fault()
    }

    /// Gripper opening (mm) and whether it holds an object (the 2F-85's `gPO` / `gOBJ`).
    pub fn gripper_state(&self) -> (f64, bool) {
        (self.gripper.width_mm(), self.gripper.object_detected())
    }

    /// The simulated gripper (its registers' source).
    pub fn gripper(&self) -> &GripperSim {
        &self.gripper
    }

    /// The wrist F/T reading.
    pub fn wrench(&self) -> Wrench {
        self.wrench
    }

    /// servoJ, as on the controller.
    pub fn servo_j(&mut self, q: Joints, p: ServoParams) -> Result<(), ArmFault> {
        let r = self.arm.servo_j(q, p);
        if let Err(e) = &r {
            if self.arm.fault().is_some() && !self.has_stop_incident() {
                self.log.incidents.push(Incident::ProtectiveStop {
                    detail: e.to_string(),
                });
            }
        }
        r
    }

    fn has_stop_incident(&self) -> bool {
        self.log
            .incidents
            .iter()
            .any(|i| matches!(i, Incident::ProtectiveStop { .. }))
    }

    /// stopJ: decelerate to rest.
    pub fn stop_j(&mut self) {
        self.arm.stop_j();
    }

    /// The servo target last accepted (rad).
    pub fn target_q(&self) -> Joints {
        self.arm.target()
    }

    /// A protective stop from outside the servo model (a simulated safety event).
    pub fn protective_stop(&mut self, reason: &str) {
        self.arm.protective_stop(reason);
        if !self.has_stop_incident() {
            self.log.incidents.push(Incident::ProtectiveStop {
                detail: reason.to_owned(),
            });
        }
    }

    /// Clears the arm's protective stop (the operator's unlock on the teach pendant).
    pub fn clear_arm_fault(&mut self) {
        self.arm.clear_fault();
    }

    /// Gripper move request (width mm, speed mm/s, force N).
    pub fn grip(
        &mut self,
        width_mm: f64,
        speed_mm_s: f64,
        force_n: f64,
    ) -> Result<(), GripperError> {
        self.gripper.command(width_mm, speed_mm_s, force_n)
    }

    /// Where the part rests, or `None` while it is held.
    pub fn resting_pose(&self) -> Option<PartPose> {
        match self.state {
            PartState::Resting => Some(settle::pose_of(&self.part_iso)),
            PartState::Held(_) => None,
        }
    }

    /// A camera frame, or `None` while the part is held (the renderer draws parts lying flat;
    /// it draws no arm either, so frames during an approach show the part unoccluded).
    pub fn render(&self, renderer: &Renderer, look: &Look, rng: &mut impl Rng) -> Option<Frame> {
        self.resting_pose()
            .map(|p| renderer.render(&self.part, &p, look, rng))
    }

    /// What the judge needs, so far.
    pub fn episode_log(&self) -> EpisodeLog {
        let mut log = self.log.clone();
        log.duration_s = self.time_s() - self.episode_start_s;
        log.final_pose = self.resting_pose();
        log
    }

    /// Adds an incident the world cannot see itself (the controller's own refusals).
    pub fn report(&mut self, incident: Incident) {
        self.log.incidents.push(incident);
    }

    /// Advances the world by `dt_s` in 2 ms ticks.
    pub fn step(&mut self, dt_s: f64) {
        self.tick_acc_s += dt_s.max(0.0);
        while self.tick_acc_s >= TICK_S - 1e-12 {
            self.tick_acc_s -= TICK_S;
            self.tick();
        }
    }

    fn once(&mut self, incident: Incident) {
        let same = |a: &Incident| std::mem::discriminant(a) == std::mem::discriminant(&incident);
        if !self.log.incidents.iter().any(same) {
            self.log.incidents.push(incident);
        }
    }

    fn tick(&mut self) {
        self.arm.step(TICK_S);
        let tcp = self.tcp();
        let opening_m = self.gripper.width_mm() / 1000.0;
        match &self.state {
            PartState::Resting => {
                self.wrench = Wrench::default();
                let closing = self.gripper.closing();
                let object = match fingers::pad_contact(
                    &self.part,
                    &self.part_iso,
                    &tcp,
                    opening_m,
                    closing,
                ) {
                    PadContact::Material { width_m, .. } => Some(width_m * 1000.0),
                    PadContact::Blocked => {
                        self.once(Incident::Collision {
                            detail: "a finger landed on the part".into(),
                        });
                        None
                    }
                    PadContact::Nothing => None,
                };
                self.gripper.step(TICK_S, object);
                if self.gripper.object_detected() {
                    self.attach(&tcp, opening_m);
                } else {
                    let inside = fingers::tips(&tcp, opening_m)
                        .iter()
                        .any(|tip| fingers::inside_part(&self.part, &self.part_iso, tip));
                    // Closing fingers push the part ahead of them (it is centred at the grasp).
                    if inside && self.clear_of_part && !closing {
                        self.once(Incident::Collision {
                            detail: "a fingertip ran into the part".into(),
                        });
                    }
                    self.clear_of_part |= !inside;
                }
            }
            PartState::Held(_) => {
                let w = self.gripper.width_mm();
                self.gripper.step(TICK_S, Some(w));
                if self.gripper.grip_force_n() <= 0.0 {
                    self.let_go();
                } else {
                    self.carry(&tcp);
                }
            }
        }
        self.press_on_table(&tcp, opening_m);
        self.observe();
    }

    /// Adds the table's push on pads or held part to the wrench, and stops the arm as the
    /// controller does when that push passes its force limit.
    fn press_on_table(&mut self, tcp: &Isometry3<f64>, opening_m: f64) {
        let pads = fingers::pad_corners(tcp, opening_m);
        let mut contact = TableContact::deepest(pads, 0.0);
        if let PartState::Held(h) = &self.state {
            // A pivot's quasi-static model already carries the table's reaction within the
            // contact tolerance; what lies deeper is pressed into the table.
            let skin = if h.pivot_start.is_some() {
                settle::CONTACT_TOL_M
            } else {
                0.0
            };
            let low = settle::lowest_corner(&self.part, &self.part_iso);
            if let Some(c) = TableContact::deepest([low], skin) {
                if contact.is_none_or(|p| c.depth_m > p.depth_m) {
                    contact = Some(c);
                }
            }
        }
        let Some(c) = contact else {
            return;
        };
        let (f, m) = c.on_flange(&Point3::from(self.arm.flange().translation.vector));
        for k in 0..3 {
            self.wrench.force_n[k] += f[k];
            self.wrench.torque_nm[k] += m[k];
        }
        if c.force_n() > FORCE_LIMIT_N && self.arm.fault().is_none() {
            self.protective_stop(&format!(
                "force limit: the table pushes back with {:.0} N (limit {FORCE_LIMIT_N:.0} N)",
                c.force_n()
            ));
        }
    }

    fn attach(&mut self, tcp: &Isometry3<f64>, opening_m: f64) {
        let PadContact::Material {
            center_mm,
            offset_mm,
            ..
        } = fingers::pad_contact(
            &self.part,
            &self.part_iso,
            tcp,
            opening_m.max(0.0) + 1e-4,
            true,
        )
        else {
            return;
        };
        // Closing pushed the part until both pads touched.
        let shift = self.part_iso.rotation
            * Vector3::new(-offset_mm[0] / 1000.0, -offset_mm[1] / 1000.0, 0.0);
        self.part_iso = Translation3::from(Vector3::new(shift.x, shift.y, 0.0)) * self.part_iso;
        let up = self.part_iso.rotation.inverse() * Vector3::z();
        self.state = PartState::Held(Held {
            in_tcp: tcp.inverse() * self.part_iso,
            up,
            grasp_mm: center_mm,
            pivot_start: None,
        });
    }

    fn let_go(&mut self) {
        let PartState::Held(h) = &self.state else {
            return;
        };
        let s = settle::release(&self.part, &self.part_iso, &h.up);
        self.log.max_release_height_m = self.log.max_release_height_m.max(s.fall_m);
        self.log.releases.push(Release {
            at_s: self.time_s() - self.episode_start_s,
            tilt_rad: s.tilt_rad,
            com_past_edge_m: s.com_past_edge_m,
            toppled: s.toppled,
        });
        self.part_iso = s.pose.isometry(self.part.thickness_m());
        self.state = PartState::Resting;
        self.clear_of_part = false;
        self.wrench = Wrench::default();
    }

    fn carry(&mut self, tcp: &Isometry3<f64>) {
        let PartState::Held(h) = &mut self.state else {
            return;
        };
        self.part_iso = tcp * h.in_tcp;
        let iso = self.part_iso;
        let low = settle::lowest_corner(&self.part, &iso);
        self.log.max_part_penetration_m = self.log.max_part_penetration_m.max(-low.z);
        let up_w = iso.rotation * h.up;
        let tilt = up_w.z.clamp(-1.0, 1.0).acos();
        let grip = self.gripper.grip_force_n();
        let flange = self.arm.flange();
        let mg = self.part.def.mass_kg * crate::G_M_S2;
        let com = iso
            * Point3::new(
                self.part.def.com_offset_mm[0] / 1000.0,
                self.part.def.com_offset_mm[1] / 1000.0,
                0.0,
            );
        let f_flange = Point3::from(flange.translation.vector);
        let touching = low.z <= settle::CONTACT_TOL_M;
        if touching && tilt > PIVOT_MIN_TILT_RAD {
            let e = Vector3::new(up_w.x, up_w.y, 0.0).normalize();
            let (start, e0) = *h.pivot_start.get_or_insert((low, e));
            self.log.max_pivot_slide_m =
                self.log.max_pivot_slide_m.max((low - start).dot(&e0).abs());
            // The planar model in the vertical plane through grasp and pivot.
            let e_part = iso.rotation.inverse() * e;
            let el = e_part.x.hypot(e_part.y).max(1e-9);
            let approach = iso.rotation.inverse() * (tcp.rotation * Vector3::z());
            let pre_tilt = (approach.x * e_part.x / el + approach.y * e_part.y / el)
                .atan2(approach.dot(&-h.up));
            let setup = PivotSetup::for_grasp(
                &self.part,
                h.grasp_mm,
                [e_part.x / el, e_part.y / el],
                grip,
                pre_tilt,
            );
            let s = contact::sample(&setup, Support::Table, tilt);
            if s.normal_n >= 0.0 {
                let deg = tilt.to_degrees();
                if s.friction_use > 1.0 {
                    self.once(Incident::Slip {
                        phase: "pivot".into(),
                        detail: format!(
                            "pivot slides on the table at {deg:.1}° (|f|/μN = {:.2})",
                            s.friction_use
                        ),
                    });
                }
                if s.grasp_load > 1.0 {
                    self.once(Incident::Slip {
                        phase: "pivot".into(),
                        detail: format!(
                            "part turns in the fingers at {deg:.1}° (load {:.2})",
                            s.grasp_load
                        ),
                    });
                }
                if s.wrist_torque_nm > WRIST_LIMIT_NM {
                    self.once(Incident::TorqueOverload {
                        torque_nm: s.wrist_torque_nm,
                        limit_nm: WRIST_LIMIT_NM,
                    });
                }
                // The table carries the normal force; the F/T sensor reads the rest of the
                // weight and the planar wrist moment about the pivot axis.
                let axis = Vector3::z().cross(&e).normalize();
                let f = Vector3::new(0.0, 0.0, -(mg - s.normal_n));
                self.wrench = Wrench {
                    force_n: [f.x, f.y, f.z],
                    torque_nm: (axis * s.wrist_torque_nm).into(),
                };
                return;
            }
            // The table would have to pull: the part hangs in the grasp.
        } else if !touching {
            h.pivot_start = None;
        }
        if touching && tilt <= PIVOT_MIN_TILT_RAD {
            self.wrench = Wrench::default(); // lying on the table
            return;
        }
        let closing = tcp.rotation * Vector3::y();
        let grasp_w = iso * Point3::new(h.grasp_mm[0] / 1000.0, h.grasp_mm[1] / 1000.0, 0.0);
        let limits = PivotSetup::for_grasp(&self.part, h.grasp_mm, [1.0, 0.0], grip, 0.0);
        let a = contact::aerial_load(
            self.part.def.mass_kg,
            &com,
            &grasp_w,
            &closing,
            &f_flange,
            limits.grasp_force_limit_n(),
            limits.grasp_moment_limit_nm(),
        );
        if a.grasp_load > 1.0 {
            self.once(Incident::Slip {
                phase: "carry".into(),
                detail: format!(
                    "part slips in the fingers in the air (load {:.2})",
                    a.grasp_load
                ),
            });
        }
        if a.wrist_torque_nm > WRIST_LIMIT_NM {
            self.once(Incident::TorqueOverload {
                torque_nm: a.wrist_torque_nm,
                limit_nm: WRIST_LIMIT_NM,
            });
        }
        let w = Vector3::new(0.0, 0.0, -mg);
        let tq = (com - f_flange).cross(&w);
        self.wrench = Wrench {
            force_n: [w.x, w.y, w.z],
            torque_nm: [tq.x, tq.y, tq.z],
        };
    }

    fn observe(&mut self) {
        let tcp = self.tcp();
        let opening_m = self.gripper.width_mm() / 1000.0;
        let l = &mut self.log;
        l.min_finger_clearance_m = l
            .min_finger_clearance_m
            .min(fingers::lowest_pad_z(&tcp, opening_m));
        l.min_wrist_clearance_m = l
            .min_wrist_clearance_m
            .min(fingers::wrist_clearance(&self.arm.flange()));
        let q = self.arm.q();
        let w = self.dh.manipulability(&q);
        if w < l.min_manipulability.0 {
            let near: Option<Singularity> = self.dh.nearest_singularity(&q, &self.margins);
            l.min_manipulability = (w, near);
        }
    }
}
