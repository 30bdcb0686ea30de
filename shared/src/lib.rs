#![doc = include_str!("../README.md")]

pub mod anchor;
pub mod camera;
pub mod config;
pub mod error_chain;
pub mod face_memory;
pub mod keyexpr;
pub mod kinematics;
pub mod manifest;
pub mod onnx_proto;
pub mod segment;
pub mod signing;
pub mod tool;
pub mod wire;

pub use camera::{MountedCamera, PinholeCamera};
pub use keyexpr::{RobotId, Topic};
pub use wire::Face;
