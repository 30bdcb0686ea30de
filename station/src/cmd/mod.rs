//! The `agile-station` subcommands, one file each.

pub mod adapt;
pub mod capture;
pub mod certs;
pub mod deploy;
pub mod fewshot;
pub mod label;
pub mod operate;
pub mod registry;
pub mod replay;
pub mod router;
pub mod serve;
pub mod sessions;
pub mod status;
pub mod task;
pub mod train;
