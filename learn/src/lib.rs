//! agile-learn: the anchor model's learning side — the network, training on simulator data, ONNX
//! export and import written from Rust, and few-shot adaptation on labeled shots of a new part.
//!
//! Pure computation on files and tensors: no network, no registry, no signing. The workstation
//! (`agile-station`) wraps it with its registry and deployment; the edge links it only behind its
//! `adapt` feature, so the default edge binary carries no trainer.

pub mod base;
pub mod fewshot;
pub mod memory;
pub mod model;
