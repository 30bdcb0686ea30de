//! The simulated cell's harness (feature `sim`): the edge brought up on the simulated drivers
//! ([`sim_edge`]), and the virtual-time scheduler that runs the same controller and perception
//! stage faster than real time, deterministically, with the judge's verdict
//! ([`virtual_time`]), the benchmark's measures of an episode ([`metrics`]) and of a model frame
//! by frame ([`frame_eval`]). A robot's edge binary is built without it.

pub mod frame_eval;
pub mod metrics;
pub mod sim_edge;
pub mod virtual_time;
