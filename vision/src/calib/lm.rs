//! Levenberg–Marquardt on a state updated by local steps (poses perturbed on the manifold, so
//! no rotation parametrisation meets its singularity), with a central-difference Jacobian:
//! the problems here have 6 or 12 unknowns and at most a few thousand residuals.

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

/// Step for the numeric Jacobian (rad or m).
const H: f64 = 1e-6;

/// `pose` moved by `d = [rx, ry, rz, tx, ty, tz]`: rotated by the rotation vector in its own
/// frame, translated in the outer frame.
pub(crate) fn perturb(pose: &Isometry3<f64>, d: &[f64]) -> Isometry3<f64> {
    let t = pose.translation.vector + Vector3::new(d[3], d[4], d[5]);
    Isometry3::from_parts(
        Translation3::from(t),
        pose.rotation * UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])),
    )
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// Minimises the squared norm of `residuals(state)` over `dims` local step coordinates,
/// `step(state, d)` applying a step; returns the state and its residuals. Non-finite residuals
/// count as infinitely bad, so a step into them is refused.
pub(crate) fn minimize<S: Clone>(
    mut state: S,
    dims: usize,
    iterations: usize,
    residuals: impl Fn(&S) -> Vec<f64>,
    step: impl Fn(&S, &[f64]) -> S,
) -> (S, Vec<f64>) {
    let finite_cost = |r: &[f64]| {
        let c = cost(r);
        if c.is_finite() {
            c
        } else {
            f64::INFINITY
        }
    };
    let mut r = residuals(&state);
    let mut c = finite_cost(&r);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let n = r.len();
        let mut j = DMatrix::<f64>::zeros(n, dims);
        let mut d = vec![0.0; dims];
        for k in 0..dims {
            d[k] = H;
            let plus = residuals(&step(&state, &d));
            d[k] = -H;
            let minus = residuals(&step(&state, &d));
            d[k] = 0.0;
            if plus.len() != n || minus.len() != n {
                return (state, r);
            }
            for i in 0..n {
                j[(i, k)] = (plus[i] - minus[i]) / (2.0 * H);
            }
        }
        let rv = DVector::from_column_slice(&r);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * rv;
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for k in 0..dims {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(delta) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = step(&state, delta.as_slice());
            let rc = residuals(&candidate);
            let cc = finite_cost(&rc);
            if cc < c {
                let small = delta.norm() < 1e-12 || (c - cc) < 1e-15 * c.max(1e-30);
                state = candidate;
                r = rc;
                c = cc;
                lambda = (lambda / 3.0).max(1e-12);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (state, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_is_recovered_from_points_it_moved() {
        let truth = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(2.9, 0.2, -0.1));
        let pts: Vec<_> = (0..8)
            .map(|k| nalgebra::Point3::new(k as f64 * 0.1, (k % 3) as f64 * 0.05, (k % 2) as f64))
            .collect();
        let moved: Vec<_> = pts.iter().map(|p| truth * p).collect();
        let (got, r) = minimize(
            Isometry3::identity(),
            6,
            50,
            |s: &Isometry3<f64>| {
                pts.iter()
                    .zip(&moved)
                    .flat_map(|(p, m)| (s * p - m).iter().copied().collect::<Vec<_>>())
                    .collect()
            },
            perturb,
        );
        assert!(cost(&r) < 1e-18, "{}", cost(&r));
        assert!((got.translation.vector - truth.translation.vector).norm() < 1e-9);
        assert!(got.rotation.angle_to(&truth.rotation) < 1e-9);
    }
}
