//! agile-station: the workstation library — the MCAP session
//! recorder, the Zenoh service and fleet status, the signed model registry and remote
//! deployment, the Rerun visualizer, the shots labeling page.

pub mod certs;
pub mod deploy;
pub mod fleet;
pub mod fleet_bench;
pub mod label;
pub mod loadgen;
pub mod recorder;
pub mod registry;
pub mod regression;
pub mod serve;
pub mod shadow;
pub mod task;
pub mod utc;
pub mod viz;
