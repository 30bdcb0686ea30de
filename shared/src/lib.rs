#![doc = include_str!("../README.md")]

#[cfg(feature = "cli")]
pub mod cli;
pub mod config;
pub mod error_chain;
pub mod keyexpr;
pub mod kinematics;
pub mod manifest;
pub mod modbus_rtu;
pub mod mutate;
pub mod robotiq;
pub mod rtde;
pub mod signing;
pub mod tool;
pub mod wire;

pub use keyexpr::{RobotId, Topic};
pub use wire::Face;
