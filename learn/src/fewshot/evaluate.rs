//! How good a model is on labeled frames it was not tuned on: the held-out check `adapt` records
//! in the new version's manifest, and what the benchmarks measure.

use super::augment;
use super::settings::AdaptError;
use super::shots::Shot;
use crate::model::dataset::Sample;
use crate::model::import::import;
use crate::model::net::AnchorNet;
use crate::model::train::{metrics, predict_with_faces, Metrics};
use agile_shared::manifest::ModelManifest;
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use agile_vision::face_memory::{describe_at, Descriptor};
use candle_core::{DType, Device};
use candle_nn::VarBuilder;

/// Metrics of the ONNX model `onnx` (read back into candle: the network ONNX Runtime runs) on
/// `samples`, Front/Back decided by the network.
pub fn evaluate_samples(onnx: &[u8], samples: &[Sample]) -> Result<Metrics, AdaptError> {
    evaluate_with_memory(onnx, samples, &[])
}

/// [`evaluate_samples`] with Front/Back decided as the edge decides it: by the face memory the
/// model carries, where it reads sample `i`'s part (`descriptors[i]`, from the full-resolution
/// frame), by the network elsewhere.
pub fn evaluate_with_memory(
    onnx: &[u8],
    samples: &[Sample],
    descriptors: &[Option<Descriptor>],
) -> Result<Metrics, AdaptError> {
    let dev = Device::Cpu;
    let m = import(onnx, &dev)?;
    let faces: Vec<Option<Face>> = match &m.face_memory {
        Some(memory) => descriptors
            .iter()
            .map(|d| d.as_ref().and_then(|d| memory.classify(d)))
            .collect(),
        None => Vec::new(),
    };
    let net = AnchorNet::new(m.net, VarBuilder::from_varmap(&m.vars, DType::F32, &dev))?;
    let refs: Vec<&Sample> = samples.iter().collect();
    let preds = predict_with_faces(&net, &refs, &faces, &dev)?;
    Ok(metrics(&refs, &preds, 0.0))
}

/// Metrics of `onnx` on labeled shots (a held-out set, as imported from COCO), Front/Back
/// decided as the edge decides it ([`evaluate_with_memory`]; each part segmented at its label).
pub fn evaluate_shots(
    onnx: &[u8],
    shots: &[Shot],
    camera: &MountedCamera,
) -> Result<Metrics, AdaptError> {
    let (samples, descriptors): (Vec<Sample>, Vec<Option<Descriptor>>) = shots
        .iter()
        .filter_map(|s| {
            let d = describe_at(&s.color.data, &s.depth.data, camera, s.anchor_px);
            augment::sample(s, camera).map(|x| (x, d))
        })
        .unzip();
    if samples.is_empty() {
        return Err(AdaptError::NoSamples);
    }
    evaluate_with_memory(onnx, &samples, &descriptors)
}

/// Writes the held-out metrics of the adapted model (`heldout_*`) and of its base
/// (`base_heldout_*`) into the adapted model's manifest, each face's median among them where
/// the frames show that face.
pub fn record_held_out(manifest: &mut ModelManifest, base: &Metrics, adapted: &Metrics) {
    for (prefix, m) in [("heldout", adapted), ("base_heldout", base)] {
        let mut put = |k: &str, v: f64| manifest.metrics.insert(format!("{prefix}_{k}"), v);
        put("frames", m.frames as f64);
        put("class_accuracy", m.class_accuracy);
        put("median_px", m.median_px);
        put("p95_px", m.p95_px);
        put("misses", m.misses as f64);
        // A face the held-out frames do not show has no median; JSON has no NaN.
        for (k, v) in [
            ("front_median_px", m.front_median_px),
            ("back_median_px", m.back_median_px),
        ] {
            if v.is_finite() {
                put(k, v);
            }
        }
    }
}
