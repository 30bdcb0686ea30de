//! The edge agent: the two streams (perception at 10 Hz, control at 50 Hz), the task they
//! execute, and the real-time runner that drives a [`crate::drivers::Rig`] with them. The
//! virtual-time scheduler for tests and the benchmark is [`crate::harness`] (feature `sim`).

pub mod control;
pub mod gated_arm;
pub mod homing;
pub mod perception_stream;
pub mod plan;
pub mod realtime;
pub mod recheck;
pub mod sync;
pub mod task;
pub mod task_event;
pub mod telemetry;

pub use control::{Channels, Controller};
pub use task::{Task, TaskEvent, TaskFault};
