//! The edge agent: the two streams (perception at 10 Hz, control at 50 Hz), the task they
//! execute, the hardware they drive, and the schedulers that run them — in virtual time for
//! tests and the benchmark.

pub mod backend;
pub mod control;
pub mod gated_arm;
pub mod homing;
pub mod perception_stream;
pub mod plan;
pub mod realtime;
pub mod recheck;
pub mod sim;
pub mod sync;
pub mod task;
pub mod task_event;
pub mod virtual_time;

pub use control::{Channels, Controller};
pub use task::{Task, TaskEvent, TaskFault};
