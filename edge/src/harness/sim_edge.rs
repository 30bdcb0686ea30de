//! The edge agent brought up against the simulated cell: a DID-127-sim part on the table, the
//! simulated drivers, and the simulated operator for later tasks.

use crate::bringup::{self, Edge, StartError};
use crate::drivers::sim::realtime_cell;
use agile_shared::config::EdgeConfig;

/// Starts the agent on a simulated cell as `cfg` says.
pub fn start(cfg: &EdgeConfig) -> Result<Edge, StartError> {
    let (mut rig, operator) = realtime_cell(cfg.task.home_q_rad, cfg.backend.sim_seed)?;
    rig.camera
        .set_clock_offset_ms(cfg.backend.sim_camera_clock_offset_ms);
    bringup::start(cfg, rig, Some(Box::new(operator)), None)
}
