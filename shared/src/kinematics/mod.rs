//! UR5e kinematics: forward kinematics, closed-form inverse kinematics, the geometric Jacobian,
//! manipulability and singularity classification.
//!
//! Conventions: standard Denavit–Hartenberg parameters as published by Universal Robots for the
//! UR5e; the world frame here is the DH base frame (z up along joint 1, x such that at `q = 0` the
//! arm stretches along −x). The tool frame is the flange (DH frame 6). Angles in radians, lengths in
//! metres.

mod dh;
mod ik;
mod jacobian;

pub use dh::{DhParams, JointLimits, Joints, UR5E};
pub use ik::{wrap_pi, IkError, IkSolutions};
pub use jacobian::{Singularity, SingularityMargins};
