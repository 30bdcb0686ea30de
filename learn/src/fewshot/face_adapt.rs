//! Few-shot adaptation of the face head: its dense layer refitted to the shots' labels on the
//! pooled features of its frozen convolutions (computed once per sample), kept only when the
//! validation shots are not told apart worse than before.

use super::adapt::AdaptError;
use crate::model::dataset::Sample;
use crate::model::net::AnchorNet;
use crate::model::train;
use agile_shared::Face;
use candle_core::{Device, Tensor, Var};
use candle_nn::{Optimizer, VarMap};
use serde::Serialize;

/// Parameters of the face head's dense layer (see [`crate::model::net::NetConfig::face_ops`]).
const DENSE: [&str; 2] = ["face_fc.weight", "face_fc.bias"];

/// What adapting the face head did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaceAdaptReport {
    /// Full-batch optimiser steps run.
    pub steps: usize,
    /// Front/Back accuracy of the training samples before and after.
    pub train_before: f64,
    /// See `train_before`.
    pub train_after: f64,
    /// Front/Back accuracy of the validation shots before and after, with a split.
    pub val: Option<(f64, f64)>,
    /// Whether the refitted layer was kept (not when it told the validation shots apart worse).
    pub kept: bool,
}

fn labels(samples: &[&Sample], dev: &Device) -> candle_core::Result<Tensor> {
    let y: Vec<u32> = samples
        .iter()
        .map(|s| match s.class {
            Face::Front => 0,
            Face::Back => 1,
        })
        .collect();
    Tensor::from_vec(y, samples.len(), dev)
}

fn features(net: &AnchorNet, samples: &[&Sample], dev: &Device) -> Result<Tensor, AdaptError> {
    let mut out = Vec::new();
    for chunk in samples.chunks(32) {
        let x = train::input_tensor(chunk, dev)?;
        let f = net
            .face_features(&x)?
            .ok_or_else(|| AdaptError::Export("face head vanished".into()))?;
        out.push(f.detach());
    }
    Ok(Tensor::cat(&out, 0)?)
}

fn accuracy(net: &AnchorNet, f: &Tensor, y: &Tensor) -> Result<f64, AdaptError> {
    let logits = net
        .face_logits(f)?
        .ok_or_else(|| AdaptError::Export("face head vanished".into()))?;
    let right = logits
        .argmax(1)?
        .eq(y)?
        .to_dtype(candle_core::DType::F32)?
        .sum_all()?
        .to_scalar::<f32>()?;
    Ok(f64::from(right) / y.dim(0)?.max(1) as f64)
}

/// Refits the face head's dense layer of `net` (whose parameters live in `vars`) on `train`
/// for `steps` full-batch AdamW steps at `lr`; with validation samples, restores the old layer
/// when their accuracy drops. `None` when the network has no face head or `steps` is 0.
pub fn adapt_face(
    net: &AnchorNet,
    vars: &VarMap,
    train: &[&Sample],
    val: &[&Sample],
    steps: usize,
    lr: f64,
) -> Result<Option<FaceAdaptReport>, AdaptError> {
    if !net.has_face_head() || steps == 0 || train.is_empty() {
        return Ok(None);
    }
    let dev = Device::Cpu;
    let dense: Vec<Var> = {
        let data = vars
            .data()
            .lock()
            .map_err(|_| AdaptError::Export("variables lock poisoned".into()))?;
        DENSE
            .iter()
            .map(|n| {
                data.get(*n)
                    .cloned()
                    .ok_or_else(|| AdaptError::UnknownLayer((*n).into()))
            })
            .collect::<Result<_, _>>()?
    };
    let saved = dense
        .iter()
        .map(|v| v.as_tensor().copy())
        .collect::<candle_core::Result<Vec<_>>>()?;
    let (ft, yt) = (features(net, train, &dev)?, labels(train, &dev)?);
    let validation = if val.is_empty() {
        None
    } else {
        Some((features(net, val, &dev)?, labels(val, &dev)?))
    };
    let train_before = accuracy(net, &ft, &yt)?;
    let val_before = validation
        .as_ref()
        .map(|(f, y)| accuracy(net, f, y))
        .transpose()?;
    let mut opt = train::adamw(dense.clone(), lr)?;
    for _ in 0..steps {
        let logits = net
            .face_logits(&ft)?
            .ok_or_else(|| AdaptError::Export("face head vanished".into()))?;
        opt.backward_step(&candle_nn::loss::cross_entropy(&logits, &yt)?)?;
    }
    let train_after = accuracy(net, &ft, &yt)?;
    let val_after = validation
        .as_ref()
        .map(|(f, y)| accuracy(net, f, y))
        .transpose()?;
    let kept = match (val_before, val_after) {
        (Some(b), Some(a)) => a >= b,
        _ => true,
    };
    if !kept {
        for (v, t) in dense.iter().zip(&saved) {
            v.set(t)?;
        }
    }
    Ok(Some(FaceAdaptReport {
        steps,
        train_before,
        train_after,
        val: val_before.zip(val_after),
        kept,
    }))
}
