//! DH parameters, joint limits and forward kinematics.

use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Six joint angles in radians, base to wrist 3.
pub type Joints = [f64; 6];

/// Standard DH parameters of a six-axis UR-style arm (metres, radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhParams {
    /// Link offsets `d_i` along the previous z axis.
    pub d: [f64; 6],
    /// Link lengths `a_i` along the new x axis.
    pub a: [f64; 6],
    /// Link twists `alpha_i` about the new x axis.
    pub alpha: [f64; 6],
    /// Joint position limits.
    pub limits: JointLimits,
}

/// Per-joint position, speed and acceleration limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit per joint (rad).
    pub min_rad: [f64; 6],
    /// Upper position limit per joint (rad).
    pub max_rad: [f64; 6],
    /// Maximum joint speed (rad/s).
    pub max_speed_rad_s: [f64; 6],
    /// Maximum joint acceleration used by our planners (rad/s²).
    pub max_accel_rad_s2: [f64; 6],
    /// Rated joint torque (N·m): base/shoulder/elbow size 3, wrists size 1.
    pub max_torque_nm: [f64; 6],
}

impl JointLimits {
    /// Whether every joint of `q` lies inside its position limits.
    pub fn contains(&self, q: &Joints) -> bool {
        q.iter()
            .enumerate()
            .all(|(i, &v)| v >= self.min_rad[i] && v <= self.max_rad[i])
    }
}

/// The UR5e: official DH parameters (Universal Robots, "DH parameters for calculations of kinematics
/// and dynamics"), ±360° joint ranges except the elbow (±180°, as UR's own ROS description sets it to
/// keep the forearm out of self-collision), 180°/s on every joint, rated torques 150/150/150/28/28/28 N·m.
pub const UR5E: DhParams = DhParams {
    d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
    a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
    alpha: [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0],
    limits: JointLimits {
        min_rad: [-2.0 * PI, -2.0 * PI, -PI, -2.0 * PI, -2.0 * PI, -2.0 * PI],
        max_rad: [2.0 * PI, 2.0 * PI, PI, 2.0 * PI, 2.0 * PI, 2.0 * PI],
        max_speed_rad_s: [PI, PI, PI, PI, PI, PI],
        // UR does not publish acceleration limits; 8 rad/s² is well inside what the controller
        // accepts for servoJ and is what our planners assume.
        max_accel_rad_s2: [8.0; 6],
        max_torque_nm: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
    },
};

impl DhParams {
    /// Homogeneous transform of link `i` (from frame i−1 to frame i) at joint angle `theta`.
    pub fn link(&self, i: usize, theta: f64) -> Matrix4<f64> {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = self.alpha[i].sin_cos();
        let (a, d) = (self.a[i], self.d[i]);
        Matrix4::new(
            ct,
            -st * ca,
            st * sa,
            a * ct,
            st,
            ct * ca,
            -ct * sa,
            a * st,
            0.0,
            sa,
            ca,
            d,
            0.0,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Transforms of every frame 1..=6 in the base frame.
    pub fn frames(&self, q: &Joints) -> [Matrix4<f64>; 6] {
        let mut out = [Matrix4::identity(); 6];
        let mut t = Matrix4::identity();
        for i in 0..6 {
            t *= self.link(i, q[i]);
            out[i] = t;
        }
        out
    }

    /// Forward kinematics as a homogeneous matrix (flange in base).
    pub fn fk_matrix(&self, q: &Joints) -> Matrix4<f64> {
        self.frames(q)[5]
    }

    /// Forward kinematics: the flange pose in the base frame.
    pub fn fk(&self, q: &Joints) -> Isometry3<f64> {
        matrix_to_isometry(&self.fk_matrix(q))
    }
}

/// Converts a rigid homogeneous matrix to an isometry.
///
/// The rotation goes to a quaternion directly (Shepperd's method, exact for any angle) and the
/// quaternion is normalised, which absorbs the ~1e-16 drift of a product of DH matrices.
/// `Rotation3::from_matrix` must not be used here: it refines from the identity and stays there
/// for rotations of exactly half a turn — a tool pointing straight down at some wrist angles —
/// which once put the computed TCP 2 × 0.174 m above the real one.
pub fn matrix_to_isometry(m: &Matrix4<f64>) -> Isometry3<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::new_normalize(q.into_inner()),
    )
}

/// Origin of a homogeneous frame.
pub(crate) fn origin(m: &Matrix4<f64>) -> Point3<f64> {
    Point3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])
}

/// z axis of a homogeneous frame.
pub(crate) fn z_axis(m: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(m[(0, 2)], m[(1, 2)], m[(2, 2)])
}
