//! The `agile-edge` subcommands, one file each.

#[cfg(feature = "adapt")]
pub mod adapt;
pub mod calibrate;
pub mod camera_arg;
pub mod health;
pub mod perceive;
pub mod run;
