//! Zenoh I/O of the edge (tokio, never on the control thread): the session, the telemetry and
//! command link, the model deployment and frame queryables, and the wire form of task events.

pub mod client;
pub mod events;
pub mod frame_query;
pub mod journal;
mod late_log;
pub mod link;
pub mod model_query;
pub mod session;

pub use link::{serve, LinkSettings, SentCounts};
pub use session::{open, zenoh_config, NetError};
