//! The servo layer: the safety gate every command passes (the 50 Hz loop arrives with the edge
//! agent issue).

pub mod handoff;
pub mod safety;
pub mod steal;
pub mod time_scaling;
pub mod timing;

pub use handoff::{DropOldest, Latest};
pub use safety::{Fault, SafetyGate};
