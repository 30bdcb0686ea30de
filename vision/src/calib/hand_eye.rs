//! Eye-to-hand calibration: the camera's pose in the arm's base from views of a board the arm
//! holds. With `A_k` the flange in the base (the arm's forward kinematics), `B_k` the board in
//! the camera (its detected corners, [`super::board_pose`]), `X` the camera in the base and `Y`
//! the board on the flange, every view says `A_k · Y = X · B_k`. Pairs of views give
//! `(A_j⁻¹ A_k) · Y = Y · (B_j⁻¹ B_k)`, an AX = XB problem solved for `Y` by Park and Martin's
//! method (the rotation from the motions' rotation vectors, the translation by least
//! squares); `X` follows from each view and is averaged. Both are then refined together on
//! every corner's reprojection through the arm's poses, which is what is measured.

use super::lm::{minimize, perturb};
use super::pnp::{nearest_rotation, reprojection, rms};
use super::{board_pose, Board};
use crate::camera::PinholeCamera;
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point2, Translation3, UnitQuaternion, Vector3,
};

/// Pairs whose rotations differ by less than this say nothing about the rotation (rad).
const MIN_PAIR_ROTATION_RAD: f64 = 0.05;

/// One view: where the arm was and where the board's corners were seen.
#[derive(Debug, Clone)]
pub struct View {
    /// The flange in the base frame (forward kinematics of the measured joints).
    pub base_from_flange: Isometry3<f64>,
    /// The board's inner corners in the image, [`Board::corners`] order.
    pub corners_px: Vec<Point2<f64>>,
}

/// The calibration.
#[derive(Debug, Clone)]
pub struct HandEye {
    /// The camera's pose in the arm's base frame (its extrinsics).
    pub base_from_camera: Isometry3<f64>,
    /// The board on the flange.
    pub flange_from_board: Isometry3<f64>,
    /// Per view: how far the board seen by the camera (`X · B_k`) lies from where the arm put it
    /// (`A_k · Y`): millimetres and degrees.
    pub residuals: Vec<(f64, f64)>,
    /// Per view: RMS reprojection of its corners through the solution (px).
    pub reprojection_px: Vec<f64>,
    /// RMS reprojection over every corner of every view (px).
    pub rms_px: f64,
}

/// Why no calibration came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandEyeError {
    /// Too few views.
    #[error("{0} views; at least 3 with different orientations are needed (8 or more advised)")]
    TooFew(usize),
    /// The board pose of one view could not be found.
    #[error("view {view}: {source}")]
    View {
        /// Index of the view.
        view: usize,
        /// Why.
        source: super::PnpError,
    },
    /// The views' rotations are about one axis only (or none): the rotation is not determined.
    #[error("the views turn the board about fewer than two distinct axes: tilt it both ways between views")]
    Degenerate,
}

/// Solves for the camera's and the board's poses from `views` of `board` through `intr`.
pub fn solve(views: &[View], board: &Board, intr: &PinholeCamera) -> Result<HandEye, HandEyeError> {
    if views.len() < 3 {
        return Err(HandEyeError::TooFew(views.len()));
    }
    let b: Vec<Isometry3<f64>> = views
        .iter()
        .enumerate()
        .map(|(k, v)| {
            board_pose(board, &v.corners_px, intr)
                .map(|(p, _)| p)
                .map_err(|source| HandEyeError::View { view: k, source })
        })
        .collect::<Result<_, _>>()?;
    let a: Vec<Isometry3<f64>> = views.iter().map(|v| v.base_from_flange).collect();
    let y = park_martin(&a, &b)?;
    let x = average(a.iter().zip(&b).map(|(ak, bk)| ak * y * bk.inverse()))
        .ok_or(HandEyeError::Degenerate)?;

    // Refine X and Y on every corner: camera_from_board = X⁻¹ · A_k · Y.
    let pts = board.corners();
    let residual = |s: &(Isometry3<f64>, Isometry3<f64>)| -> Vec<f64> {
        views
            .iter()
            .flat_map(|v| {
                let cam_from_board = s.0.inverse() * v.base_from_flange * s.1;
                reprojection(&cam_from_board, &pts, &v.corners_px, intr)
            })
            .collect()
    };
    let step = |s: &(Isometry3<f64>, Isometry3<f64>), d: &[f64]| {
        (perturb(&s.0, &d[..6]), perturb(&s.1, &d[6..]))
    };
    let ((x, y), r) = minimize((x, y), 12, 50, residual, step);
    let per_view = pts.len() * 2;
    let reprojection_px = r.chunks(per_view).map(rms).collect();
    let residuals = a
        .iter()
        .zip(&b)
        .map(|(ak, bk)| {
            let arm = ak * y;
            let seen = x * bk;
            (
                (arm.translation.vector - seen.translation.vector).norm() * 1e3,
                arm.rotation.angle_to(&seen.rotation).to_degrees(),
            )
        })
        .collect();
    Ok(HandEye {
        base_from_camera: x,
        flange_from_board: y,
        residuals,
        reprojection_px,
        rms_px: rms(&r),
    })
}

/// `Y` of `A_k · Y = X · B_k` over all view pairs (Park & Martin 1994).
fn park_martin(a: &[Isometry3<f64>], b: &[Isometry3<f64>]) -> Result<Isometry3<f64>, HandEyeError> {
    let mut pairs = Vec::new();
    for j in 0..a.len() {
        for k in j + 1..a.len() {
            let ma = a[j].inverse() * a[k];
            let mb = b[j].inverse() * b[k];
            if ma.rotation.angle() > MIN_PAIR_ROTATION_RAD
                && mb.rotation.angle() > MIN_PAIR_ROTATION_RAD
            {
                pairs.push((ma, mb));
            }
        }
    }
    // α = R_Y · β for each pair's rotation vectors: R_Y by orthogonal Procrustes on Σ α βᵀ.
    let mut m = Matrix3::<f64>::zeros();
    for (ma, mb) in &pairs {
        m += ma.rotation.scaled_axis() * mb.rotation.scaled_axis().transpose();
    }
    let sv = m.svd(false, false).singular_values;
    let mut sorted: Vec<f64> = sv.iter().copied().collect();
    sorted.sort_by(|x, y| y.total_cmp(x));
    if pairs.len() < 2 || sorted[1] < 1e-3 * sorted[0].max(1e-12) {
        return Err(HandEyeError::Degenerate);
    }
    let r_y = nearest_rotation(&m).ok_or(HandEyeError::Degenerate)?;
    // (R_A − I) · t_Y = R_Y · t_B − t_A, stacked.
    let n = pairs.len();
    let mut lhs = DMatrix::<f64>::zeros(3 * n, 3);
    let mut rhs = DVector::<f64>::zeros(3 * n);
    for (p, (ma, mb)) in pairs.iter().enumerate() {
        let ra = ma.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        let v = r_y * mb.translation.vector - ma.translation.vector;
        for r in 0..3 {
            for c in 0..3 {
                lhs[(3 * p + r, c)] = ra[(r, c)];
            }
            rhs[3 * p + r] = v[r];
        }
    }
    let t = lhs
        .svd(true, true)
        .solve(&rhs, 1e-12)
        .map_err(|_| HandEyeError::Degenerate)?;
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_rotation_matrix(&r_y),
    ))
}

/// The mean pose: translations averaged, rotations by the rotation nearest their sum.
fn average(poses: impl Iterator<Item = Isometry3<f64>>) -> Option<Isometry3<f64>> {
    let (mut t, mut r, mut n) = (Vector3::zeros(), Matrix3::zeros(), 0.0);
    for p in poses {
        t += p.translation.vector;
        r += p.rotation.to_rotation_matrix().into_inner();
        n += 1.0;
    }
    if n == 0.0 {
        return None;
    }
    let rot = nearest_rotation(&r)?;
    Some(Isometry3::from_parts(
        Translation3::from(t / n),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera looking down 0.7 m above the table, a board 0.12 m beside a downward tool.
    fn truth() -> (Isometry3<f64>, Isometry3<f64>) {
        let x = Isometry3::from_parts(
            Translation3::new(0.46, 0.012, 0.705),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.02, -0.015, 0.03),
        );
        let y = Isometry3::from_parts(
            Translation3::new(0.12, -0.07, 0.17),
            UnitQuaternion::from_euler_angles(0.01, std::f64::consts::PI, 0.02),
        );
        (x, y)
    }

    fn views(noise_px: f64) -> Vec<View> {
        let (x, y) = truth();
        let board = Board::default();
        let intr = PinholeCamera::default();
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        (0..10)
            .map(|k| {
                let k = k as f64;
                let tilt = UnitQuaternion::from_euler_angles(
                    0.25 * (k * 1.3).sin(),
                    0.25 * (k * 0.7).cos(),
                    0.6 * (k * 0.9).sin(),
                );
                let a = Isometry3::from_parts(
                    Translation3::new(0.30 + 0.02 * k, -0.05 + 0.01 * k, 0.35),
                    tilt * down,
                );
                let cam_from_board = x.inverse() * a * y;
                let corners_px = board
                    .corners()
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let q = intr.project(&(cam_from_board * p)).unwrap();
                        let e = noise_px * (((i * 7 + k as usize * 3) % 11) as f64 / 5.0 - 1.0);
                        Point2::new(q.x + e, q.y - e)
                    })
                    .collect();
                View {
                    base_from_flange: a,
                    corners_px,
                }
            })
            .collect()
    }

    #[test]
    fn exact_views_give_back_the_camera_and_the_board_on_the_flange() {
        let (x, y) = truth();
        let got = solve(&views(0.0), &Board::default(), &PinholeCamera::default()).unwrap();
        assert!((got.base_from_camera.translation.vector - x.translation.vector).norm() < 1e-6);
        assert!(got.base_from_camera.rotation.angle_to(&x.rotation) < 1e-6);
        assert!((got.flange_from_board.translation.vector - y.translation.vector).norm() < 1e-6);
        assert!(got.rms_px < 1e-6);
        assert!(got
            .residuals
            .iter()
            .all(|(mm, deg)| *mm < 1e-3 && *deg < 1e-4));
    }

    #[test]
    fn corners_off_by_a_third_of_a_pixel_cost_under_a_millimetre() {
        let (x, _) = truth();
        let got = solve(&views(0.3), &Board::default(), &PinholeCamera::default()).unwrap();
        let mm = (got.base_from_camera.translation.vector - x.translation.vector).norm() * 1e3;
        let deg = got
            .base_from_camera
            .rotation
            .angle_to(&x.rotation)
            .to_degrees();
        assert!(mm < 1.0 && deg < 0.1, "{mm} mm, {deg}°");
        assert!(got.rms_px > 0.05 && got.rms_px < 0.4, "{}", got.rms_px);
    }

    #[test]
    fn too_few_views_or_one_rotation_axis_are_refused() {
        let v = views(0.0);
        let (b, i) = (Board::default(), PinholeCamera::default());
        assert_eq!(solve(&v[..2], &b, &i).unwrap_err(), HandEyeError::TooFew(2));
        // Translations only: no rotation between views.
        let mut same = v.clone();
        for s in &mut same {
            s.base_from_flange.rotation = v[0].base_from_flange.rotation;
        }
        assert!(solve(&same, &b, &i).is_err());
    }
}
