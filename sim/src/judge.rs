//! The episode judge. Its criteria are constants fixed in code (and in sim/README.md) before any
//! result is seen; nothing here is tuned toward a target number.

use crate::pose::PartPose;
use agile_shared::kinematics::Singularity;
use agile_shared::Face;
use serde::Serialize;

/// The fixed criteria.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Criteria {
    /// Final centroid within this distance of the goal (m).
    pub position_tol_m: f64,
    /// Final yaw within this angle of the goal, modulo the part's symmetry (rad).
    pub yaw_tol_rad: f64,
    /// Fingers or part deeper than this into the table is a collision (m).
    pub penetration_tol_m: f64,
    /// Manipulability below this is a singularity.
    pub min_manipulability: f64,
    /// Episodes longer than this time out (s).
    pub timeout_s: f64,
    /// A part let go higher than this above its rest height has been dropped (m).
    pub drop_height_m: f64,
    /// The pivot contact sliding farther than this across the table is slip (m).
    pub pivot_slide_tol_m: f64,
    /// A goal yaw is judged only for parts whose outline is at least this elongated (major
    /// over minor spread, [`crate::workpiece::Workpiece::principal_axis`]): rounder parts
    /// have no major axis to set down at a yaw.
    pub yaw_min_elongation: f64,
}

/// The criteria every reported number is judged by.
pub const CRITERIA: Criteria = Criteria {
    position_tol_m: 0.010,
    yaw_tol_rad: 10.0 * std::f64::consts::PI / 180.0,
    penetration_tol_m: 0.002,
    min_manipulability: 0.005,
    timeout_s: 60.0,
    drop_height_m: 0.010,
    pivot_slide_tol_m: 0.005,
    yaw_min_elongation: 1.2,
};

/// Where the part should end.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Goal {
    /// Goal centroid `[x, y]` (m).
    pub xy_m: [f64; 2],
    /// Goal yaw (rad), or `None` when any yaw is acceptable.
    pub yaw_rad: Option<f64>,
    /// Rotational symmetry period of the part's outline (rad): 2π for none, π for a rectangle.
    pub yaw_period_rad: f64,
}

impl Goal {
    /// The goal of a task that puts `part` front up centred on `xy_m` with its outline's major
    /// axis at `major_yaw_rad` (world, rad, modulo π; `None`: any yaw). The yaw is judged
    /// only when the outline has a major axis ([`Criteria::yaw_min_elongation`]), as the
    /// final pose's yaw of the part frame plus the axis' angle in that frame.
    pub fn for_part(
        part: &crate::workpiece::Workpiece,
        xy_m: [f64; 2],
        major_yaw_rad: Option<f64>,
        c: &Criteria,
    ) -> Self {
        let (axis_rad, elongation) = part.principal_axis();
        match major_yaw_rad.filter(|_| elongation >= c.yaw_min_elongation) {
            Some(yaw) => Goal {
                xy_m,
                yaw_rad: Some(yaw - axis_rad),
                yaw_period_rad: std::f64::consts::PI,
            },
            None => Goal {
                xy_m,
                yaw_rad: None,
                yaw_period_rad: crate::scene::yaw_period(part),
            },
        }
    }
}

/// Something that happened during an episode, reported by the world as it stepped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Incident {
    /// The contact model found slip (table pivot or fingers).
    Slip {
        /// Phase it happened in.
        phase: String,
        /// Detail.
        detail: String,
    },
    /// The wrist or a joint needed more torque than rated.
    TorqueOverload {
        /// Torque (N·m).
        torque_nm: f64,
        /// Rating (N·m).
        limit_nm: f64,
    },
    /// The planner found no IK solution.
    IkFailure {
        /// Detail.
        detail: String,
    },
    /// A finger or the wrist ran into the part or the table.
    Collision {
        /// Detail.
        detail: String,
    },
    /// The controller stopped the arm.
    ProtectiveStop {
        /// Detail.
        detail: String,
    },
}

/// What the world measured over an episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeLog {
    /// Incidents in order.
    pub incidents: Vec<Incident>,
    /// Episode duration (s).
    pub duration_s: f64,
    /// Final resting pose of the part, `None` if it is still held or left the table.
    pub final_pose: Option<PartPose>,
    /// Highest point from which the part was released above its rest height (m).
    pub max_release_height_m: f64,
    /// Lowest fingertip height above the table during the episode (m; negative = penetration).
    pub min_finger_clearance_m: f64,
    /// Lowest point of the wrist (flange disc) above the table (m; negative = collision).
    pub min_wrist_clearance_m: f64,
    /// Deepest the part was pressed into the table (m; 0 if never).
    pub max_part_penetration_m: f64,
    /// Farthest the pivot contact slid across the table while pivoting (m).
    pub max_pivot_slide_m: f64,
    /// Lowest manipulability along the executed path, with the nearest named singularity.
    pub min_manipulability: (f64, Option<Singularity>),
    /// Every time the fingers let the part go, in order (not judged: for reading a failure).
    pub releases: Vec<Release>,
}

/// One letting-go of the part, as [`crate::world::settle::release`] resolved it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Release {
    /// Episode time (s).
    pub at_s: f64,
    /// Tilt of the part's up face from vertical when let go (rad).
    pub tilt_rad: f64,
    /// How far the centre of mass had passed above the edge the part rests on, horizontally, in
    /// the direction it would topple (m; negative: short of it, so it falls back).
    pub com_past_edge_m: f64,
    /// Whether it went over onto its other face.
    pub toppled: bool,
}

/// The verdict's category.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Front up within tolerance of the goal.
    Success,
    /// Ended back up.
    WrongFace,
    /// Front up but outside position or yaw tolerance.
    Misplaced,
    /// The part slipped (pivot or fingers).
    Slip,
    /// The part was dropped or lost.
    Drop,
    /// Fingers or part into the table.
    Collision,
    /// Torque above rating.
    TorqueOverload,
    /// Too close to a singularity.
    Singularity,
    /// No IK solution.
    IkFailure,
    /// Ran out of time.
    Timeout,
}

impl Outcome {
    /// As files and tables spell it (the serialised name: `wrong_face`).
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::WrongFace => "wrong_face",
            Outcome::Misplaced => "misplaced",
            Outcome::Slip => "slip",
            Outcome::Drop => "drop",
            Outcome::Collision => "collision",
            Outcome::TorqueOverload => "torque_overload",
            Outcome::Singularity => "singularity",
            Outcome::IkFailure => "ik_failure",
            Outcome::Timeout => "timeout",
        }
    }
}

/// Outcome plus an explanation a person can check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// Category.
    pub outcome: Outcome,
    /// Why.
    pub reason: String,
}

fn angle_diff(a: f64, b: f64, period: f64) -> f64 {
    let p = if period > 0.0 {
        period
    } else {
        std::f64::consts::TAU
    };
    let d = (a - b).rem_euclid(p);
    d.min(p - d)
}

/// Judges an episode. Precedence (first match wins): IK failure, protective stop / torque
/// overload, singularity, collision (fingers, wrist, reported contacts, part into the table),
/// slip (reported, or the pivot sliding), drop, timeout, then the final state (face, position,
/// yaw).
pub fn judge(c: &Criteria, goal: &Goal, log: &EpisodeLog) -> Verdict {
    let v = |outcome, reason: String| Verdict { outcome, reason };
    for i in &log.incidents {
        if let Incident::IkFailure { detail } = i {
            return v(Outcome::IkFailure, detail.clone());
        }
    }
    for i in &log.incidents {
        match i {
            Incident::TorqueOverload {
                torque_nm,
                limit_nm,
            } => {
                return v(
                    Outcome::TorqueOverload,
                    format!("{torque_nm:.2} N·m needed, rated {limit_nm:.2} N·m"),
                )
            }
            Incident::ProtectiveStop { detail } => {
                return v(Outcome::TorqueOverload, detail.clone())
            }
            _ => {}
        }
    }
    let (w, s) = log.min_manipulability;
    if w < c.min_manipulability {
        return v(
            Outcome::Singularity,
            format!(
                "manipulability {w:.4} < {} (nearest: {s:?})",
                c.min_manipulability
            ),
        );
    }
    if log.min_finger_clearance_m < -c.penetration_tol_m {
        return v(
            Outcome::Collision,
            format!(
                "fingers {:.1} mm into the table",
                -log.min_finger_clearance_m * 1000.0
            ),
        );
    }
    if log.min_wrist_clearance_m < 0.0 {
        return v(
            Outcome::Collision,
            format!(
                "wrist {:.1} mm into the table",
                -log.min_wrist_clearance_m * 1000.0
            ),
        );
    }
    for i in &log.incidents {
        if let Incident::Collision { detail } = i {
            return v(Outcome::Collision, detail.clone());
        }
    }
    if log.max_part_penetration_m > c.penetration_tol_m {
        return v(
            Outcome::Collision,
            format!(
                "part pressed {:.1} mm into the table",
                log.max_part_penetration_m * 1000.0
            ),
        );
    }
    for i in &log.incidents {
        if let Incident::Slip { phase, detail } = i {
            return v(Outcome::Slip, format!("{phase}: {detail}"));
        }
    }
    if log.max_pivot_slide_m > c.pivot_slide_tol_m {
        return v(
            Outcome::Slip,
            format!(
                "pivot contact slid {:.1} mm across the table (tolerance {:.1} mm)",
                log.max_pivot_slide_m * 1000.0,
                c.pivot_slide_tol_m * 1000.0
            ),
        );
    }
    if log.max_release_height_m > c.drop_height_m {
        return v(
            Outcome::Drop,
            format!(
                "released {:.1} mm above rest",
                log.max_release_height_m * 1000.0
            ),
        );
    }
    if log.duration_s > c.timeout_s {
        return v(
            Outcome::Timeout,
            format!("{:.1} s > {} s", log.duration_s, c.timeout_s),
        );
    }
    let Some(p) = log.final_pose else {
        return v(
            Outcome::Drop,
            "part not resting on the table at the end".into(),
        );
    };
    if p.face != Face::Front {
        return v(Outcome::WrongFace, "ended back up".into());
    }
    let pos_err = (p.x_m - goal.xy_m[0]).hypot(p.y_m - goal.xy_m[1]);
    if pos_err > c.position_tol_m {
        return v(
            Outcome::Misplaced,
            format!(
                "{:.1} mm from goal (tolerance {:.1} mm)",
                pos_err * 1000.0,
                c.position_tol_m * 1000.0
            ),
        );
    }
    if let Some(yaw) = goal.yaw_rad {
        let e = angle_diff(p.yaw_rad, yaw, goal.yaw_period_rad);
        if e > c.yaw_tol_rad {
            return v(
                Outcome::Misplaced,
                format!(
                    "yaw off by {:.1}° (tolerance {:.1}°)",
                    e.to_degrees(),
                    c.yaw_tol_rad.to_degrees()
                ),
            );
        }
    }
    v(
        Outcome::Success,
        format!("front up, {:.1} mm from goal", pos_err * 1000.0),
    )
}
