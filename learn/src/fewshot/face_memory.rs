//! The face memory of the shots (`agile_vision::face_memory`): each shot's part segmented from
//! its depth as the edge segments it, described, and the memory kept only when, on the shots
//! themselves, it tells the faces apart better than the base model reads them.
//!
//! The comparison is leave-one-out for the memory (each shot read by the others) against the
//! base model's reading of the same shots (it saw none of them), over the shots whose face has
//! another shot to go by. A tie keeps the model: the memory must earn its place.

use super::augment;
use super::shots::Shot;
use crate::model::net::AnchorNet;
use crate::model::train::{self, TrainError};
use agile_vision::camera::MountedCamera;
use agile_vision::face_memory::{describe_at, FaceMemory, Remembered};
use candle_core::Device;
use serde::Serialize;

/// What building the memory found.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MemoryReport {
    /// Shots whose top face was segmented and described.
    pub described: usize,
    /// Of them, labeled Front.
    pub front: usize,
    /// Shots the comparison is over (their face has another shot).
    pub compared: usize,
    /// Of those, read right by the other shots.
    pub memory_right: usize,
    /// Of those, read right by the base model.
    pub model_right: usize,
    /// Whether the memory goes into the adapted model.
    pub kept: bool,
}

impl MemoryReport {
    /// One line for the `adapt` summary.
    pub fn summary(&self) -> String {
        let faces = format!(
            "{} shots ({} Front, {} Back)",
            self.described,
            self.front,
            self.described - self.front
        );
        if self.compared == 0 {
            return format!("face memory: {faces}, too few of one face to weigh: not kept");
        }
        format!(
            "face memory: {faces}, reads {}/{} shots by the others against the model's {}/{}: {}",
            self.memory_right,
            self.compared,
            self.model_right,
            self.compared,
            if self.kept { "kept" } else { "not kept" }
        )
    }
}

/// Builds the memory of `shots` and weighs it against `net` (the base model, before any
/// adaptation): the memory to write into the adapted model, if it is kept, and the report.
pub fn build(
    net: &AnchorNet,
    shots: &[Shot],
    camera: &MountedCamera,
) -> Result<(Option<FaceMemory>, MemoryReport), TrainError> {
    // Each described shot with its index, so the model reads the same ones.
    let described: Vec<(usize, Remembered)> = shots
        .iter()
        .enumerate()
        .filter_map(|(i, shot)| {
            let d = describe_at(&shot.color.data, &shot.depth.data, camera, shot.anchor_px)?;
            Some((
                i,
                Remembered {
                    face: shot.class,
                    descriptor: d,
                },
            ))
        })
        .collect();
    let memory = FaceMemory::new(described.iter().map(|(_, r)| r.clone()).collect());
    let mut report = MemoryReport {
        described: memory.shots.len(),
        front: memory
            .shots
            .iter()
            .filter(|s| s.face == agile_shared::Face::Front)
            .count(),
        ..Default::default()
    };
    let loo = memory.leave_one_out();
    if loo.is_empty() {
        return Ok((None, report));
    }
    let samples: Vec<_> = loo
        .iter()
        .filter_map(|(k, _)| {
            let shot = &shots[described[*k].0];
            augment::sample(shot, camera).map(|s| (*k, s))
        })
        .collect();
    let refs: Vec<&crate::model::dataset::Sample> = samples.iter().map(|(_, s)| s).collect();
    let preds = train::predict(net, &refs, &Device::Cpu)?;
    let model_right: usize = samples
        .iter()
        .zip(&preds)
        .filter(|((k, _), p)| p.class == memory.shots[*k].face)
        .count();
    // Over the shots both read (a shot whose label is off the model's grid has no sample).
    let read: Vec<usize> = samples.iter().map(|(k, _)| *k).collect();
    report.compared = read.len();
    report.memory_right = loo
        .iter()
        .filter(|(k, right)| *right && read.contains(k))
        .count();
    report.model_right = model_right;
    report.kept = report.compared > 0 && report.memory_right > report.model_right;
    Ok((report.kept.then_some(memory), report))
}
