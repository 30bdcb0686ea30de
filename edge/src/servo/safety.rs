//! The gate every commanded pose passes before it is sent: workspace box, IK (nearest solution to
//! the current joints), joint limits, joint and TCP speed, singularity margin, and the table
//! plane (no pad corner and no held part's lowest point below it by more than a margin). A
//! violation is a named fault; nothing is sent.

use agile_shared::config::SafetyConfig;
use agile_shared::kinematics::{DhParams, IkError, Joints, Singularity, SingularityMargins};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    /// The TCP would leave the workspace box.
    #[error("workspace: TCP {axis} = {value:.3} m outside [{min:.3}, {max:.3}]")]
    Workspace {
        /// Axis name.
        axis: &'static str,
        /// Value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// No IK solution within the joint limits.
    #[error("ik_failure: {0}")]
    Ik(#[from] IkError),
    /// A joint would move faster than its limit.
    #[error("joint_speed: joint {joint} needs {speed:.2} rad/s (limit {limit:.2})")]
    JointSpeed {
        /// Joint.
        joint: usize,
        /// Needed.
        speed: f64,
        /// Limit.
        limit: f64,
    },
    /// The TCP would move faster than allowed.
    #[error("tcp_speed: {speed:.3} m/s (limit {limit:.3})")]
    TcpSpeed {
        /// Needed.
        speed: f64,
        /// Limit.
        limit: f64,
    },
    /// Too close to a singularity.
    #[error("singularity: {kind:?} (manipulability {manipulability:.4})")]
    Singularity {
        /// The nearest named singularity, if inside a margin.
        kind: Option<Singularity>,
        /// Yoshikawa manipulability.
        manipulability: f64,
    },
    /// A pad corner or the held part would go below the table plane by more than the margin.
    #[error(
        "table_plane: the {what} would be {depth_mm:.1} mm below the table plane (at most {margin_mm:.1} mm)"
    )]
    TablePlane {
        /// `pads` or `held part`.
        what: &'static str,
        /// How far below (mm).
        depth_mm: f64,
        /// The margin allowed (mm).
        margin_mm: f64,
    },
}

/// How many points stand for a held part's underside ([`ToolState::held`]).
pub const HELD_POINTS: usize = 4;

/// The tool as the table check needs it at one pose: the pads' opening and, while a part is
/// held, points of the part's underside in the TCP frame (fixed when the grip closed: the part
/// moves with the pads). A fixed-size array: the check runs on the control thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolState {
    /// Distance between the pads (m).
    pub opening_m: f64,
    /// The held part's underside (TCP frame), or `None` with nothing in the fingers.
    pub held: Option<[Point3<f64>; HELD_POINTS]>,
}

impl ToolState {
    /// Open fully, nothing held.
    pub fn open() -> Self {
        Self {
            opening_m: agile_shared::tool::STROKE_MM / 1000.0,
            held: None,
        }
    }
}

/// The plane the tool must stay above.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TablePlane {
    z_m: f64,
    margin_m: f64,
}

impl Fault {
    /// Short machine-readable code for events.
    pub fn code(&self) -> &'static str {
        match self {
            Fault::Workspace { .. } => "workspace",
            Fault::Ik(_) => "ik_failure",
            Fault::JointSpeed { .. } => "joint_speed",
            Fault::TcpSpeed { .. } => "tcp_speed",
            Fault::Singularity { .. } => "singularity",
            Fault::TablePlane { .. } => "table_plane",
        }
    }
}

/// The safety gate of one arm and tool.
#[derive(Debug, Clone)]
pub struct SafetyGate {
    arm: DhParams,
    /// Flange-to-TCP transform.
    tool: Isometry3<f64>,
    cfg: SafetyConfig,
    margins: SingularityMargins,
    table: Option<TablePlane>,
}

impl SafetyGate {
    /// A gate for `arm` with a tool whose TCP is `tcp_offset_m` along the flange z axis.
    pub fn new(arm: DhParams, tcp_offset_m: f64, cfg: SafetyConfig) -> Self {
        Self {
            arm,
            tool: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, tcp_offset_m),
                UnitQuaternion::identity(),
            ),
            cfg,
            margins: SingularityMargins::default(),
            table: None,
        }
    }

    /// The same gate guarding the table top at height `z_m` (base frame) with the configured
    /// `table_margin_m` ([`Self::check_table`]).
    pub fn with_table(self, z_m: f64) -> Self {
        let margin_m = self.cfg.table_margin_m;
        Self {
            table: Some(TablePlane { z_m, margin_m }),
            ..self
        }
    }

    /// Checks the tool at TCP pose `tcp` against the table plane: every pad corner at the
    /// opening `tool` gives, and every point of a held part's underside, no lower than the
    /// plane by more than the margin. Passes when the gate guards no table.
    pub fn check_table(&self, tcp: &Isometry3<f64>, tool: &ToolState) -> Result<(), Fault> {
        let Some(t) = self.table else {
            return Ok(());
        };
        let floor = t.z_m - t.margin_m;
        let refuse = |what, z: f64| Fault::TablePlane {
            what,
            depth_mm: (t.z_m - z) * 1000.0,
            margin_mm: t.margin_m * 1000.0,
        };
        // The deepest point under the floor; NaN first, which is never above the table (a
        // folded minimum would skip it).
        let below = |zs: &mut dyn Iterator<Item = f64>| {
            let mut worst: Option<f64> = None;
            for z in zs {
                if z.is_nan() {
                    return Some(z);
                }
                if z < floor && worst.is_none_or(|w| z < w) {
                    worst = Some(z);
                }
            }
            worst
        };
        let pads = agile_shared::tool::pad_corners(tcp, tool.opening_m);
        if let Some(z) = below(&mut pads.iter().map(|p| p.z)) {
            return Err(refuse("pads", z));
        }
        if let Some(held) = &tool.held {
            if let Some(z) = below(&mut held.iter().map(|p| (tcp * p).z)) {
                return Err(refuse("held part", z));
            }
        }
        Ok(())
    }

    /// The arm this gate guards.
    pub fn arm(&self) -> &DhParams {
        &self.arm
    }

    /// Joints placing the TCP at `tcp`, nearest `seed`, within the joint limits (no other check).
    pub fn ik_nearest(&self, tcp: &Isometry3<f64>, seed: &Joints) -> Result<Joints, IkError> {
        self.arm.ik_nearest(&(tcp * self.tool.inverse()), seed)
    }

    /// TCP pose for joints `q`.
    pub fn tcp(&self, q: &Joints) -> Isometry3<f64> {
        self.arm.fk(q) * self.tool
    }

    /// Checks a TCP target reached from `q_now` within `dt_s`, returning the joints to command.
    pub fn check(
        &self,
        tcp_target: &Isometry3<f64>,
        q_now: &Joints,
        dt_s: f64,
    ) -> Result<Joints, Fault> {
        let q = self.check_without_margin(tcp_target, q_now, dt_s)?;
        self.singularity_margin(&q)?;
        Ok(q)
    }

    /// Checks a pose regardless of timing — workspace box, IK nearest `seed`, singularity
    /// margin — returning its joints: for planning a path before it runs (its speeds are the
    /// time scaling's business, `super::time_scaling`).
    pub fn check_pose(&self, tcp: &Isometry3<f64>, seed: &Joints) -> Result<Joints, Fault> {
        self.in_workspace(&tcp.translation.vector)?;
        let q = self.ik_nearest(tcp, seed)?;
        self.singularity_margin(&q)?;
        Ok(q)
    }

    /// [`Self::check_pose`] and [`Self::check_table`] (the tool as `tool`) along a path
    /// sampled every `step_s` of its time from 0 to `duration_s` (`pose_at` gives the TCP), each
    /// sample's IK seeded by the previous one's joints as the control stream would; the joints
    /// at its end.
    pub fn check_path(
        &self,
        seed: &Joints,
        tool: &ToolState,
        step_s: f64,
        duration_s: f64,
        pose_at: &dyn Fn(f64) -> Isometry3<f64>,
    ) -> Result<Joints, Fault> {
        let mut q = *seed;
        let steps = if step_s > 0.0 && duration_s.is_finite() && duration_s > 0.0 {
            (duration_s / step_s).ceil() as usize
        } else {
            0
        };
        for i in 0..=steps {
            let t = (i as f64 * step_s).min(duration_s.max(0.0));
            let pose = pose_at(t);
            self.check_table(&pose, tool)?;
            q = self.check_pose(&pose, &q)?;
        }
        Ok(q)
    }

    fn singularity_margin(&self, q: &Joints) -> Result<(), Fault> {
        let w = self.arm.manipulability(q);
        let near = self.arm.nearest_singularity(q, &self.margins);
        if w < self.cfg.min_manipulability || near.is_some() {
            return Err(Fault::Singularity {
                kind: near,
                manipulability: w,
            });
        }
        Ok(())
    }

    /// Like [`Self::check`] without the singularity margin, for slow moves away from a poorly
    /// conditioned pose (homing's lift): near a singularity IK asks for fast joints, which the
    /// speed checks here and the spline's limits still refuse.
    pub fn check_without_margin(
        &self,
        tcp_target: &Isometry3<f64>,
        q_now: &Joints,
        dt_s: f64,
    ) -> Result<Joints, Fault> {
        let p = tcp_target.translation.vector;
        self.in_workspace(&p)?;
        let q = self.ik_nearest(tcp_target, q_now)?;
        self.speeds(&q, &p, q_now, dt_s)?;
        Ok(q)
    }

    /// Checks a joint-space waypoint `q` reached from `q_now` within `dt_s`: its TCP inside the
    /// workspace box, joint and TCP speeds. No IK and no singularity margin: a joint-space move
    /// commands joints directly, and a singular configuration only hurts Cartesian tracking.
    pub fn check_joints(&self, q: &Joints, q_now: &Joints, dt_s: f64) -> Result<(), Fault> {
        let p = self.tcp(q).translation.vector;
        self.in_workspace(&p)?;
        self.speeds(q, &p, q_now, dt_s)
    }

    fn in_workspace(&self, p: &nalgebra::Vector3<f64>) -> Result<(), Fault> {
        for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
            let (min, max) = (self.cfg.workspace_min_m[i], self.cfg.workspace_max_m[i]);
            if !(p[i] >= min && p[i] <= max) {
                return Err(Fault::Workspace {
                    axis,
                    value: p[i],
                    min,
                    max,
                });
            }
        }
        Ok(())
    }

    /// Joint speeds from `q_now` to `q`, and the TCP's to `p`, over `dt_s`.
    fn speeds(
        &self,
        q: &Joints,
        p: &nalgebra::Vector3<f64>,
        q_now: &Joints,
        dt_s: f64,
    ) -> Result<(), Fault> {
        let dt = dt_s.max(1e-6);
        for j in 0..6 {
            let speed = (q[j] - q_now[j]).abs() / dt;
            let limit = self.arm.limits.max_speed_rad_s[j];
            if speed > limit {
                return Err(Fault::JointSpeed {
                    joint: j,
                    speed,
                    limit,
                });
            }
        }
        let now = self.tcp(q_now).translation.vector;
        let speed = (p - now).norm() / dt;
        if speed > self.cfg.max_tcp_speed_m_s {
            return Err(Fault::TcpSpeed {
                speed,
                limit: self.cfg.max_tcp_speed_m_s,
            });
        }
        Ok(())
    }
}
