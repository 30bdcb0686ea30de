//! Closed-form inverse kinematics for UR-style arms (three parallel middle axes, spherical-free
//! wrist with offsets), after K. P. Hawkins, "Analytic Inverse Kinematics for the Universal Robots
//! UR-5/UR-10 Arms" (Georgia Tech, 2013). Up to eight solutions: shoulder left/right × wrist up/down ×
//! elbow up/down.

use super::dh::{DhParams, Joints};
use nalgebra::{Isometry3, Matrix4};
use std::f64::consts::{FRAC_PI_2, PI};

/// Why a pose has no usable joint solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The pose is outside the arm's reachable workspace.
    #[error("pose unreachable: {reason}")]
    Unreachable {
        /// Which geometric condition failed.
        reason: &'static str,
    },
    /// Solutions exist but none lies inside the joint limits.
    #[error("pose reachable, but all {count} solutions violate joint limits")]
    OutsideJointLimits {
        /// How many raw solutions were found.
        count: usize,
    },
    /// The target pose contains NaN or infinite values.
    #[error("pose is not finite")]
    NonFinite,
}

/// Slack allowed on cosines that round-off pushes just past ±1.
const COS_SLACK: f64 = 1e-10;
/// Below this |sin θ5| the wrist is singular and θ6 is free.
const WRIST_FREE: f64 = 1e-10;

fn acos_checked(x: f64) -> Option<f64> {
    if x.abs() > 1.0 + COS_SLACK {
        None
    } else {
        Some(x.clamp(-1.0, 1.0).acos())
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut r = a % (2.0 * PI);
    if r > PI {
        r -= 2.0 * PI;
    } else if r <= -PI {
        r += 2.0 * PI;
    }
    r
}

fn inv_rigid(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).transpose();
    let t = m.fixed_view::<3, 1>(0, 3).into_owned();
    let ti = -(r * t);
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&ti);
    out
}

/// Up to eight IK solutions, held inline so the control loop's IK does not allocate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    sols: [Joints; 8],
    len: usize,
}

impl IkSolutions {
    fn push(&mut self, q: Joints) {
        if self.len < 8 {
            self.sols[self.len] = q;
            self.len += 1;
        }
    }

    /// The solutions.
    pub fn as_slice(&self) -> &[Joints] {
        &self.sols[..self.len]
    }

    /// Number of solutions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Iterates over the solutions.
    pub fn iter(&self) -> std::slice::Iter<'_, Joints> {
        self.as_slice().iter()
    }
}

impl<'a> IntoIterator for &'a IkSolutions {
    type Item = &'a Joints;
    type IntoIter = std::slice::Iter<'a, Joints>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl DhParams {
    /// All closed-form solutions for a flange pose, each joint wrapped to (−π, π].
    ///
    /// `q6_free` is used for θ6 when the wrist is exactly singular (θ5 = 0 or π), where θ6 and θ4
    /// are not separately determined.
    pub fn ik_all(&self, pose: &Isometry3<f64>, q6_free: f64) -> Result<IkSolutions, IkError> {
        let t = pose.to_homogeneous();
        if t.iter().any(|v| !v.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let (d4, d6) = (self.d[3], self.d[5]);
        let (a2, a3) = (self.a[1], self.a[2]);

        // Wrist point: origin of frame 5, d6 back along the flange z axis.
        let p05 = t * nalgebra::Vector4::new(0.0, 0.0, -d6, 1.0);
        let r_xy = p05.x.hypot(p05.y);
        if r_xy < d4.abs() {
            return Err(IkError::Unreachable {
                reason: "wrist point inside the shoulder cylinder (|p05_xy| < d4)",
            });
        }
        let psi = p05.y.atan2(p05.x);
        let phi = (d4 / r_xy).clamp(-1.0, 1.0).acos();
        let p06 = (t[(0, 3)], t[(1, 3)]);

        let mut sols = IkSolutions {
            sols: [[0.0; 6]; 8],
            len: 0,
        };
        let mut reason = "wrist orientation out of reach (|cos θ5| > 1)";
        for th1 in [psi + phi + FRAC_PI_2, psi - phi + FRAC_PI_2] {
            let (s1, c1) = th1.sin_cos();
            let Some(th5a) = acos_checked((p06.0 * s1 - p06.1 * c1 - d4) / d6) else {
                continue;
            };
            for th5 in [th5a, -th5a] {
                let s5 = th5.sin();
                let th6 = if s5.abs() < WRIST_FREE {
                    q6_free
                } else {
                    let y = (-t[(0, 1)] * s1 + t[(1, 1)] * c1) / s5;
                    let x = (t[(0, 0)] * s1 - t[(1, 0)] * c1) / s5;
                    y.atan2(x)
                };
                let t01 = self.link(0, th1);
                let t45 = self.link(4, th5);
                let t56 = self.link(5, th6);
                let t14 = inv_rigid(&t01) * t * inv_rigid(&t56) * inv_rigid(&t45);
                // Frame 4's origin in frame 1: the planar two-link arm in frame 1's x–y plane.
                let (px, py) = (t14[(0, 3)], t14[(1, 3)]);
                let c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                let Some(th3a) = acos_checked(c3) else {
                    reason = "wrist point beyond the upper-arm + forearm reach";
                    continue;
                };
                for th3 in [th3a, -th3a] {
                    let (s3, c3) = th3.sin_cos();
                    let th2 = py.atan2(px) - (a3 * s3).atan2(a2 + a3 * c3);
                    let t12 = self.link(1, th2);
                    let t23 = self.link(2, th3);
                    let t34 = inv_rigid(&t23) * inv_rigid(&t12) * t14;
                    let th4 = t34[(1, 0)].atan2(t34[(0, 0)]);
                    sols.push([th1, th2, th3, th4, th5, th6].map(wrap_pi));
                }
            }
        }
        if sols.is_empty() {
            return Err(IkError::Unreachable { reason });
        }
        Ok(sols)
    }

    /// The solution nearest `seed` (sum of squared joint differences) that lies inside the joint
    /// limits, choosing for each joint the 2π-equivalent closest to the seed.
    pub fn ik_nearest(&self, pose: &Isometry3<f64>, seed: &Joints) -> Result<Joints, IkError> {
        let sols = self.ik_all(pose, seed[5])?;
        let count = sols.len();
        let mut best: Option<(f64, Joints)> = None;
        for s in &sols {
            let Some(q) = self.nearest_equivalent(s, seed) else {
                continue;
            };
            let cost: f64 = q.iter().zip(seed).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                best = Some((cost, q));
            }
        }
        best.map(|(_, q)| q)
            .ok_or(IkError::OutsideJointLimits { count })
    }

    /// Per joint, the `2πk` shift of `q` nearest `seed` within limits; `None` if some joint has none.
    fn nearest_equivalent(&self, q: &Joints, seed: &Joints) -> Option<Joints> {
        let mut out = *q;
        for i in 0..6 {
            let mut best: Option<f64> = None;
            for k in -2..=2 {
                let v = q[i] + 2.0 * PI * f64::from(k);
                if v < self.limits.min_rad[i] || v > self.limits.max_rad[i] {
                    continue;
                }
                if best.is_none_or(|b| (v - seed[i]).abs() < (b - seed[i]).abs()) {
                    best = Some(v);
                }
            }
            out[i] = best?;
        }
        Some(out)
    }
}
