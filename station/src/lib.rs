//! agile-station: the workstation library (anchor model training and export, the MCAP session
//! recorder; the Zenoh service, visualizer, registry and deployment as they land).

pub mod fleet;
pub mod model;
pub mod recorder;
pub mod serve;
