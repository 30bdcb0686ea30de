//! Where the arm shows the board: views spread over the camera's field at two heights, the
//! board tilted both ways and turned about its normal between views (AX = XB needs rotations
//! about distinct axes), each one reachable, inside the safety gate's workspace, and showing
//! the whole board to the camera as the configured calibration places it.

use crate::servo::SafetyGate;
use agile_shared::kinematics::Joints;
use agile_shared::tool::TCP_OFFSET_M;
use agile_vision::calib::Board;
use agile_vision::camera::MountedCamera;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Board centres within this of the field's centre, along the image's axes (fraction of the
/// field's half size at that height).
const SPREAD: f64 = 0.25;
/// Heights of the board above the table (m).
const HEIGHTS_M: [f64; 2] = [0.12, 0.20];
/// Tilt of the board's normal from vertical (rad, about 17°).
const TILT_RAD: f64 = 0.30;
/// The board must keep this far inside the image (px).
const MARGIN_PX: f64 = 12.0;

/// Where the board sits on the tool, nominally: its centre `offset_m` from the TCP along the
/// approach axis, its printed face against the approach (facing up when the tool points down).
pub fn nominal_mount(board: &Board, offset_m: f64) -> Isometry3<f64> {
    let c = board.center();
    let flange_from_tcp = Isometry3::translation(0.0, 0.0, TCP_OFFSET_M);
    let tcp_from_center = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, offset_m),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    flange_from_tcp * tcp_from_center * Isometry3::translation(-c.x, -c.y, 0.0)
}

/// Where the simulated cells mount the board: 2 mm and 1° off [`nominal_mount`], as a person
/// fixing it to the tool would leave it, so the solve has a mount to find.
pub fn mounted_by_hand(board: &Board, offset_m: f64) -> Isometry3<f64> {
    nominal_mount(board, offset_m)
        * Isometry3::from_parts(
            Translation3::new(0.002, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1f64.to_radians()),
        )
}

/// One planned view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedView {
    /// Joints to go to.
    pub q: Joints,
    /// Where the board should then be (base frame), nominally.
    pub base_from_board: Isometry3<f64>,
}

/// Why no plan came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Too few candidate views were reachable and visible.
    #[error("only {got} of {tried} candidate views are reachable with the board in view (need {need}): {why}")]
    TooFew {
        /// Views kept.
        got: usize,
        /// Candidates tried.
        tried: usize,
        /// Views needed.
        need: usize,
        /// The reasons candidates were dropped, counted.
        why: String,
    },
}

/// Up to `count` views of `board` mounted at `flange_from_board` for `camera` (at least
/// `need`), joints seeded from `q_start` and each view from the previous one's.
pub fn plan_views(
    gate: &SafetyGate,
    camera: &MountedCamera,
    board: &Board,
    flange_from_board: &Isometry3<f64>,
    q_start: &Joints,
    count: usize,
    need: usize,
) -> Result<Vec<PlannedView>, PlanError> {
    let flange_from_tcp = Isometry3::translation(0.0, 0.0, TCP_OFFSET_M);
    let center_local = board.center();
    let intr = &camera.intrinsics;
    let cam = camera.world_from_camera;
    let cam_pos = Point3::from(cam.translation.vector);
    let mut views = Vec::new();
    let mut seed = *q_start;
    let (mut unreachable, mut unseen) = (0usize, 0usize);
    let candidates = candidates(count.max(need) * 2);
    let tried = candidates.len();
    for (k, (sx, sy, height, tilt_dir, yaw)) in candidates.into_iter().enumerate() {
        if views.len() >= count {
            break;
        }
        // The field at this height: the camera's rays through the image at (sx, sy) of its
        // half size, met at the board's height above the table (z = 0 of the base frame).
        let px = nalgebra::Point2::new(
            intr.cx + sx * SPREAD * intr.cx,
            intr.cy + sy * SPREAD * intr.cy,
        );
        let (o, d) = camera.world_ray(&px);
        if d.z.abs() < 1e-6 {
            unseen += 1;
            continue;
        }
        let t = (height - o.z) / d.z;
        let centre = o + d * t;
        let tilt_axis = Vector3::new(tilt_dir.cos(), tilt_dir.sin(), 0.0);
        let rot =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(tilt_axis), TILT_RAD)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let board_center_pose = Isometry3::from_parts(Translation3::from(centre.coords), rot);
        let base_from_board =
            board_center_pose * Isometry3::translation(-center_local.x, -center_local.y, 0.0);
        let visible = board
            .outline()
            .iter()
            .all(|p| camera.sees(&(base_from_board * p), MARGIN_PX));
        let normal = base_from_board.rotation * Vector3::z();
        let facing = normal.dot(&(cam_pos - centre).normalize()) > 0.5;
        if !(visible && facing) {
            unseen += 1;
            continue;
        }
        let flange = base_from_board * flange_from_board.inverse();
        let tcp = flange * flange_from_tcp;
        match gate.check_pose(&tcp, &seed) {
            Ok(q) => {
                seed = q;
                views.push(PlannedView { q, base_from_board });
            }
            Err(e) => {
                tracing::debug!("calibration view {k} dropped: {e}");
                unreachable += 1;
            }
        }
    }
    if views.len() < need {
        return Err(PlanError::TooFew {
            got: views.len(),
            tried,
            need,
            why: format!(
                "{unreachable} outside the gate's workspace or reach, {unseen} with the board not wholly in view"
            ),
        });
    }
    Ok(views)
}

/// Candidate views `(sx, sy, height, tilt direction, yaw)`: image positions on a 3 × 3 pattern
/// (centre first), heights alternating, the tilt direction turning by 135° and the yaw
/// stepping through ±30° from view to view.
fn candidates(n: usize) -> Vec<(f64, f64, f64, f64, f64)> {
    const SPOTS: [(f64, f64); 9] = [
        (0.0, 0.0),
        (-1.0, -1.0),
        (1.0, 1.0),
        (1.0, -1.0),
        (-1.0, 1.0),
        (0.0, -1.0),
        (0.0, 1.0),
        (-1.0, 0.0),
        (1.0, 0.0),
    ];
    const YAWS_DEG: [f64; 5] = [0.0, 30.0, -30.0, 15.0, -15.0];
    (0..n)
        .map(|k| {
            let (sx, sy) = SPOTS[k % SPOTS.len()];
            (
                sx,
                sy,
                HEIGHTS_M[k % HEIGHTS_M.len()],
                (k as f64 * 135.0).to_radians(),
                YAWS_DEG[k % YAWS_DEG.len()].to_radians(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use agile_shared::config::SafetyConfig;
    use agile_shared::kinematics::UR5E;

    fn overhead() -> MountedCamera {
        MountedCamera::overhead(Default::default(), Vector3::new(0.45, 0.0, 0.70))
    }

    #[test]
    fn twelve_views_of_the_default_board_are_reachable_in_view_and_turned_about_distinct_axes() {
        let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
        let board = Board::default();
        let mount = nominal_mount(&board, 0.02);
        let home = agile_shared::config::TaskConfig::default().home_q_rad;
        let views = plan_views(&gate, &overhead(), &board, &mount, &home, 12, 8).unwrap();
        assert_eq!(views.len(), 12);
        for v in &views {
            let flange = UR5E.fk(&v.q);
            let board_at = flange * mount;
            assert!(
                (board_at.translation.vector - v.base_from_board.translation.vector).norm() < 1e-6
            );
        }
        // Rotations between views about more than one axis.
        let axes: Vec<Vector3<f64>> = views
            .windows(2)
            .filter_map(|w| {
                (w[0].base_from_board.rotation.inverse() * w[1].base_from_board.rotation).axis()
            })
            .map(|a| a.into_inner())
            .collect();
        assert!(axes.iter().any(|a| a.cross(&axes[0]).norm() > 0.5));
    }

    #[test]
    fn a_camera_that_sees_nothing_of_the_workspace_leaves_too_few_views() {
        let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
        let board = Board::default();
        // Looking up from under the table.
        let cam = MountedCamera {
            world_from_camera: Isometry3::translation(0.45, 0.0, -0.5),
            ..overhead()
        };
        let home = agile_shared::config::TaskConfig::default().home_q_rad;
        let e = plan_views(
            &gate,
            &cam,
            &board,
            &nominal_mount(&board, 0.02),
            &home,
            12,
            8,
        )
        .unwrap_err();
        assert!(e.to_string().contains("not wholly in view"), "{e}");
    }
}
