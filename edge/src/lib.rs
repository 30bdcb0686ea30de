//! agile-edge: the edge agent's library (perception today; anchoring, primitives, the servo loop
//! and drivers as they land).

pub mod agent;
pub mod anchoring;
pub mod net;
pub mod perception;
pub mod primitives;
pub mod servo;
pub mod spline;
