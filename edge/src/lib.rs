//! agile-edge: the edge agent's library — the hardware seam (drivers), perception, anchoring,
//! primitives, the spline servo loop, the real-time agent, model hot-swap and its Zenoh link.
//!
//! The data flow, in module order: [`drivers`] (camera, arm, gripper) → [`perception`] →
//! [`anchoring`] → [`primitives`] → [`spline`] → [`servo`] → back to [`drivers`]; [`agent`] runs
//! the two streams over a rig, [`bringup`] starts one, [`net`] serves it, [`deploy`] swaps its
//! model. [`harness`] (feature `sim`) is the simulated cell and virtual time.

pub mod agent;
pub mod anchoring;
pub mod bringup;
pub mod calibrate;
pub mod deploy;
pub mod drivers;
#[cfg(feature = "sim")]
pub mod harness;
pub mod net;
pub mod perception;
pub mod primitives;
pub mod servo;
pub mod spline;
