#![doc = include_str!("../README.md")]

pub mod anchor;
pub mod calib;
pub mod camera;
pub mod contract;
pub mod face_memory;
pub mod image;
pub mod onnx_proto;
pub mod rim;
pub mod segment;
pub mod table_plane;

pub use camera::{BaseTable, MountedCamera, PinholeCamera};
pub use contract::CheckAnchorContract;
