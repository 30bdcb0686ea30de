//! The board's pose in the camera from its detected corners: a homography (normalised DLT)
//! decomposed into rotation and translation, then refined on the reprojection error.

use super::lm::{minimize, perturb};
use super::Board;
use crate::camera::PinholeCamera;
use nalgebra::{
    DMatrix, Isometry3, Matrix3, Point2, Point3, Rotation3, SymmetricEigen, Translation3,
    UnitQuaternion, Vector3,
};

/// Why no pose came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PnpError {
    /// Corners and board points differ in number, or are too few.
    #[error("{got} image points for {want} board corners (at least 4 needed)")]
    Count {
        /// Image points.
        got: usize,
        /// Board corners.
        want: usize,
    },
    /// The points are degenerate (collinear, or the board seen edge-on).
    #[error("the corners do not determine a pose (collinear, or the board seen edge-on)")]
    Degenerate,
}

/// The board's pose in the camera (`camera_from_board`) and its RMS reprojection error (px).
pub fn board_pose(
    board: &Board,
    corners_px: &[Point2<f64>],
    intr: &PinholeCamera,
) -> Result<(Isometry3<f64>, f64), PnpError> {
    let pts = board.corners();
    if corners_px.len() != pts.len() || pts.len() < 4 {
        return Err(PnpError::Count {
            got: corners_px.len(),
            want: pts.len(),
        });
    }
    let normalized: Vec<Point2<f64>> = corners_px
        .iter()
        .map(|p| Point2::new((p.x - intr.cx) / intr.fx, (p.y - intr.cy) / intr.fy))
        .collect();
    if !spread_in_2d(&normalized) {
        return Err(PnpError::Degenerate);
    }
    let plane: Vec<Point2<f64>> = pts.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let h = homography(&plane, &normalized).ok_or(PnpError::Degenerate)?;
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let scale = 2.0 / (h1.norm() + h2.norm());
    if !scale.is_finite() {
        return Err(PnpError::Degenerate);
    }
    // The board is in front of the camera: t.z > 0 fixes the homography's sign.
    let sign = if h3[2] < 0.0 { -scale } else { scale };
    let (r1, r2, t) = (h1 * sign, h2 * sign, h3 * sign);
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1.into_owned(), r2.into_owned(), r3]);
    let rot = nearest_rotation(&m).ok_or(PnpError::Degenerate)?;
    let init = Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let residual = |s: &Isometry3<f64>| reprojection(s, &pts, corners_px, intr);
    let (pose, r) = minimize(init, 6, 30, residual, perturb);
    let rms = rms(&r);
    if !rms.is_finite() {
        return Err(PnpError::Degenerate);
    }
    Ok((pose, rms))
}

/// Pixel residuals `[du, dv, …]` of board points `pts` seen at `px` through
/// `camera_from_board`; a point behind the camera is infinitely wrong.
pub(crate) fn reprojection(
    camera_from_board: &Isometry3<f64>,
    pts: &[Point3<f64>],
    px: &[Point2<f64>],
    intr: &PinholeCamera,
) -> Vec<f64> {
    pts.iter()
        .zip(px)
        .flat_map(|(p, seen)| match intr.project(&(camera_from_board * p)) {
            Some(q) => [q.x - seen.x, q.y - seen.y],
            None => [f64::INFINITY, f64::INFINITY],
        })
        .collect()
}

/// Whether points span a plane region rather than a line: the smaller principal spread at least
/// 1 % of the larger.
fn spread_in_2d(pts: &[Point2<f64>]) -> bool {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p.x - mx, p.y - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (big, small) = (tr / 2.0 + disc, tr / 2.0 - disc);
    big.is_finite() && big > 0.0 && small >= 1e-4 * big
}

/// RMS of pixel residual pairs.
pub(crate) fn rms(r: &[f64]) -> f64 {
    if r.is_empty() {
        return f64::NAN;
    }
    (r.iter().map(|x| x * x).sum::<f64>() / (r.len() / 2).max(1) as f64).sqrt()
}

/// The rotation nearest `m` (Frobenius): `U · diag(1, 1, det) · Vᵀ` of its SVD.
pub(crate) fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    r.iter()
        .all(|x| x.is_finite())
        .then(|| Rotation3::from_matrix_unchecked(r))
}

/// The homography taking `src` to `dst` (≥ 4 pairs), by the DLT on Hartley-normalised points.
pub fn homography(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    if src.len() != dst.len() || src.len() < 4 {
        return None;
    }
    let (ts, td) = (normalizer(src)?, normalizer(dst)?);
    let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
    for (k, (s, d)) in src.iter().zip(dst).enumerate() {
        let s = ts * Vector3::new(s.x, s.y, 1.0);
        let d = td * Vector3::new(d.x, d.y, 1.0);
        let (x, y, u, v) = (s[0], s[1], d[0], d[1]);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (c, val) in row.iter().enumerate() {
                a[(2 * k + r, c)] = *val;
            }
        }
    }
    let ata = a.transpose() * a;
    let eig = SymmetricEigen::new(ata);
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = eig.eigenvectors.column(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let out = td.try_inverse()? * hn * ts;
    let scale = out[(2, 2)];
    let out = if scale.abs() > 1e-12 {
        out / scale
    } else {
        out
    };
    out.iter().all(|x| x.is_finite()).then_some(out)
}

/// Moves points to their centroid and scales them to a mean distance of √2.
fn normalizer(pts: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
    let mean_d = pts
        .iter()
        .map(|p| ((p.x - mx).powi(2) + (p.y - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if !(mean_d.is_finite() && mean_d > 1e-12) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_d;
    Some(Matrix3::new(
        s,
        0.0,
        -s * mx,
        0.0,
        s,
        -s * my,
        0.0,
        0.0,
        1.0,
    ))
}

/// Applies a homography to a point.
pub fn apply(h: &Matrix3<f64>, p: &Point2<f64>) -> Option<Point2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    (q[2].abs() > 1e-12).then(|| Point2::new(q[0] / q[2], q[1] / q[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(pose: &Isometry3<f64>) -> (Board, Vec<Point2<f64>>, PinholeCamera) {
        let b = Board::default();
        let intr = PinholeCamera::default();
        let px = b
            .corners()
            .iter()
            .map(|p| intr.project(&(pose * p)).unwrap())
            .collect();
        (b, px, intr)
    }

    #[test]
    fn a_tilted_board_pose_comes_back_from_its_exact_corners() {
        let truth = Isometry3::new(Vector3::new(-0.08, 0.05, 0.45), Vector3::new(2.8, 0.3, 0.4));
        let (b, px, intr) = view(&truth);
        let (got, rms) = board_pose(&b, &px, &intr).unwrap();
        assert!(rms < 1e-6, "{rms}");
        assert!((got.translation.vector - truth.translation.vector).norm() < 1e-7);
        assert!(got.rotation.angle_to(&truth.rotation) < 1e-7);
    }

    #[test]
    fn noisy_corners_give_a_pose_within_a_millimetre() {
        let truth = Isometry3::new(Vector3::new(0.02, -0.03, 0.5), Vector3::new(0.0, 3.0, 0.2));
        let (b, mut px, intr) = view(&truth);
        for (k, p) in px.iter_mut().enumerate() {
            // ±0.2 px, deterministic.
            p.x += 0.2 * ((k * 7 % 11) as f64 / 5.0 - 1.0);
            p.y += 0.2 * ((k * 5 % 13) as f64 / 6.0 - 1.0);
        }
        let (got, rms) = board_pose(&b, &px, &intr).unwrap();
        assert!(rms < 0.3, "{rms}");
        assert!((got.translation.vector - truth.translation.vector).norm() < 1e-3);
        assert!(got.rotation.angle_to(&truth.rotation).to_degrees() < 0.3);
    }

    #[test]
    fn too_few_or_collinear_points_are_refused() {
        let b = Board::default();
        let intr = PinholeCamera::default();
        let e = board_pose(&b, &[Point2::new(1.0, 1.0)], &intr).unwrap_err();
        assert!(matches!(e, PnpError::Count { got: 1, want: 54 }), "{e}");
        let line: Vec<_> = (0..54)
            .map(|k| Point2::new(k as f64, 2.0 * k as f64))
            .collect();
        assert!(board_pose(&b, &line, &intr).is_err());
    }
}
