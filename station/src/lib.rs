//! agile-station: the workstation library (anchor model training and export today; recorder,
//! visualizer, registry and deployment as they land).

pub mod model;
