//! agile-station: the workstation library — anchor model training and export, the MCAP session
//! recorder, the Zenoh service and fleet status, the signed model registry and remote
//! deployment, the Rerun visualizer.

pub mod deploy;
pub mod fewshot;
pub mod fleet;
pub mod model;
pub mod recorder;
pub mod registry;
pub mod serve;
pub mod viz;
