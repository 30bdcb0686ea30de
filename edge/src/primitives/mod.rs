//! Action primitives: Primitive I (stable pick-and-place) and Primitive II (pivot flip).

pub mod feasibility;
pub mod guard;
pub mod hold;
pub mod motion;
pub mod pick_place;
pub mod pivot_flip;
pub mod profile;
pub mod reach;
pub mod sequence;

pub use guard::{Contact, Guard};
pub use pick_place::PickPlace;
pub use pivot_flip::PivotFlip;
pub use profile::{ProfileError, Trapezoid};
pub use reach::{check_reach, check_reach_from, Unreachable};
pub use sequence::{
    ArmModel, Command, GripperCmd, GripperReading, PrimitiveFault, Runner, Status, Tick,
};
