//! The servo layer: the safety gate every command passes (the 50 Hz loop arrives with the edge
//! agent issue).

pub mod safety;

pub use safety::{Fault, SafetyGate};
