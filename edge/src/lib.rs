//! agile-edge: the edge agent's library — perception, anchoring, primitives, the spline servo
//! loop, the real-time agent, model hot-swap and its Zenoh link.

pub mod agent;
pub mod anchoring;
pub mod deploy;
pub mod net;
pub mod perception;
pub mod primitives;
pub mod servo;
pub mod sim_edge;
pub mod spline;
