//! The table's plane in the arm's base frame from one depth frame through a calibrated camera:
//! every fourth pixel deprojected, the plane `z = a·x + b·y + c` fitted by least squares on the
//! points near it in three rounds (±10, ±5, ±3 mm), starting level at the median height, so
//! whatever stands on or above the table (the board, a part) drops out.

use crate::camera::{BaseTable, MountedCamera};
use nalgebra::{Matrix3, Point2, Vector3};

/// Pixels sampled: every `STRIDE`-th along each axis.
const STRIDE: usize = 4;
/// Inlier bands of the rounds (m).
const BANDS_M: [f64; 3] = [0.010, 0.005, 0.003];
/// At least this fraction of the samples must lie on the plane.
const MIN_INLIER_FRACTION: f64 = 0.3;

/// A fitted table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableFit {
    /// The plane.
    pub table: BaseTable,
    /// RMS distance of the inliers from it (m).
    pub rms_m: f64,
    /// Fraction of the valid samples on it.
    pub inlier_fraction: f64,
}

/// Why no table came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// The depth frame is not the camera's size.
    #[error("depth of {got} samples for a {w}×{h} camera")]
    Size {
        /// Samples given.
        got: usize,
        /// Camera width.
        w: u32,
        /// Camera height.
        h: u32,
    },
    /// Too little of the frame is one plane.
    #[error("only {fraction:.0} % of the depth lies on one plane (need {need:.0} %): is the table clear and in view?", fraction = 100.0 * .0, need = 100.0 * MIN_INLIER_FRACTION)]
    NoPlane(f64),
}

/// Fits the table seen in `depth` (camera depth units) through `cam`.
pub fn fit_table(depth: &[u16], cam: &MountedCamera) -> Result<TableFit, TableError> {
    let intr = &cam.intrinsics;
    let (w, h) = (intr.width as usize, intr.height as usize);
    if depth.len() != w * h {
        return Err(TableError::Size {
            got: depth.len(),
            w: intr.width,
            h: intr.height,
        });
    }
    let pts: Vec<Vector3<f64>> = (0..h)
        .step_by(STRIDE)
        .flat_map(|v| (0..w).step_by(STRIDE).map(move |u| (u, v)))
        .filter_map(|(u, v)| {
            intr.depth_m(depth[v * w + u]).map(|z| {
                cam.deproject_world(&Point2::new(u as f64 + 0.5, v as f64 + 0.5), z)
                    .coords
            })
        })
        .collect();
    if pts.len() < 100 {
        return Err(TableError::NoPlane(0.0));
    }
    let mut zs: Vec<f64> = pts.iter().map(|p| p.z).collect();
    zs.sort_by(f64::total_cmp);
    let mut plane = BaseTable {
        z0_m: zs[zs.len() / 2],
        ..BaseTable::default()
    };
    let mut inliers = Vec::new();
    for band in BANDS_M {
        inliers = pts
            .iter()
            .filter(|p| (p.z - plane.z_at(p.x, p.y)).abs() <= band)
            .collect::<Vec<_>>();
        let fraction = inliers.len() as f64 / pts.len() as f64;
        if fraction < MIN_INLIER_FRACTION {
            return Err(TableError::NoPlane(fraction));
        }
        // Normal equations of z = a x + b y + c.
        let (mut m, mut r) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        for p in &inliers {
            let row = Vector3::new(p.x, p.y, 1.0);
            m += row * row.transpose();
            r += row * p.z;
        }
        let Some(sol) = m.try_inverse().map(|inv| inv * r) else {
            return Err(TableError::NoPlane(fraction));
        };
        plane = BaseTable {
            dz_dx: sol[0],
            dz_dy: sol[1],
            z0_m: sol[2],
        };
    }
    let rms_m = (inliers
        .iter()
        .map(|p| (p.z - plane.z_at(p.x, p.y)).powi(2))
        .sum::<f64>()
        / inliers.len() as f64)
        .sqrt();
    Ok(TableFit {
        table: plane,
        rms_m,
        inlier_fraction: inliers.len() as f64 / pts.len() as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeCamera;

    /// The depth a camera sees of the plane `table`, with a box standing 30 mm on it in the
    /// middle of the image.
    fn depth_of(cam: &MountedCamera, table: &BaseTable) -> Vec<u16> {
        let i = &cam.intrinsics;
        let n = Vector3::new(-table.dz_dx, -table.dz_dy, 1.0);
        let p0 = Vector3::new(0.0, 0.0, table.z0_m);
        let mut out = vec![0u16; (i.width * i.height) as usize];
        for v in 0..i.height {
            for u in 0..i.width {
                let (o, d) = cam.world_ray(&Point2::new(u as f64 + 0.5, v as f64 + 0.5));
                let mut t = n.dot(&(p0 - o.coords)) / n.dot(&d);
                let boxed = (200..440).contains(&u) && (160..320).contains(&v);
                if boxed {
                    t -= 0.030 / d.z.abs();
                }
                let z = cam.depth_of(&(o + d * t));
                out[(v * i.width + u) as usize] = (z / i.depth_unit_m).round() as u16;
            }
        }
        out
    }

    #[test]
    fn a_tilted_raised_table_is_recovered_past_what_stands_on_it() {
        let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.70));
        let truth = BaseTable {
            z0_m: 0.012,
            dz_dx: 0.004,
            dz_dy: -0.003,
        };
        let fit = fit_table(&depth_of(&cam, &truth), &cam).unwrap();
        // 1 mm depth units: the fit averages their rounding.
        assert!(
            (fit.table.z_at(0.45, 0.0) - truth.z_at(0.45, 0.0)).abs() < 2e-4,
            "{fit:?}"
        );
        assert!((fit.table.dz_dx - truth.dz_dx).abs() < 1e-3, "{fit:?}");
        assert!((fit.table.dz_dy - truth.dz_dy).abs() < 1e-3, "{fit:?}");
        assert!(
            fit.inlier_fraction > 0.7 && fit.inlier_fraction < 0.95,
            "{fit:?}"
        );
        assert!(fit.rms_m < 1e-3);
        // Heights for the segmentation are measured from the fitted table, not the base's z = 0.
        let depth = depth_of(&cam, &truth);
        let corner = 20 * 640 + 20;
        let level = crate::segment::height_map(&depth, &cam)[corner];
        let fitted = MountedCamera {
            table: fit.table,
            ..cam
        };
        let on_fit = crate::segment::height_map(&depth, &fitted)[corner];
        assert!(
            level > 0.008,
            "the raised table reads {level} m above the base's z = 0"
        );
        assert!(on_fit.abs() < 0.001, "{on_fit}");
    }

    #[test]
    fn a_frame_without_a_dominant_plane_or_of_the_wrong_size_is_refused() {
        let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.70));
        assert!(matches!(
            fit_table(&[0; 10], &cam),
            Err(TableError::Size { got: 10, .. })
        ));
        // Steps of 7 mm every 8 columns (wrapping at 90 mm): no plane holds 30 % of it.
        let i = &cam.intrinsics;
        let stairs: Vec<u16> = (0..i.width * i.height)
            .map(|k| 500 + ((k % i.width) / 8 * 7 % 90) as u16)
            .collect();
        assert!(
            matches!(fit_table(&stairs, &cam), Err(TableError::NoPlane(_))),
            "{:?}",
            fit_table(&stairs, &cam)
        );
    }
}
