#![doc = include_str!("../README.md")]

pub mod arm;
pub mod catalog;
pub mod contact;
pub mod controller;
pub mod geometry;
pub mod gripper;
pub mod judge;
pub mod part_files;
pub mod pose;
pub mod render;
pub mod scene;
pub mod workpiece;
pub mod world;

/// Standard gravity (m/s²).
pub const G_M_S2: f64 = 9.806_65;
