//! Action primitives: Primitive I (stable pick-and-place) and Primitive II (pivot flip).

pub mod profile;

pub use profile::{ProfileError, Trapezoid};
