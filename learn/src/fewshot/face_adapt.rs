//! Few-shot adaptation of the face head, kept only when the validation shots are not told apart
//! worse than before: by default its dense layer refitted to the shots' labels on the pooled
//! features of its frozen convolutions (computed once per sample); optionally the whole head,
//! convolutions too, trained on the shots ([`train_face_head`]).

use super::settings::AdaptError;
use crate::model::dataset::Sample;
use crate::model::face_train::{face_accuracy, train_face, FaceTrainConfig};
use crate::model::net::{AnchorNet, NetConfig, FACE_PREFIX};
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
    /// Optimiser steps run (full-batch for the dense refit, one per batch for the whole head).
    pub steps: usize,
    /// Epochs of whole-head training; `None` for the dense refit.
    pub epochs: Option<usize>,
    /// Samples trained on (shots, their variants, rehearsal frames).
    pub samples: usize,
    /// Front/Back accuracy of the training samples before and after (for the whole head: the
    /// samples from the shots, not the rehearsal frames).
    pub train_before: f64,
    /// See `train_before`.
    pub train_after: f64,
    /// Front/Back accuracy of the validation shots before and after, with a split.
    pub val: Option<(f64, f64)>,
    /// Whether the adapted head was kept (not when it told the validation shots apart worse).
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
    let saved = snapshot(&dense)?;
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
    let kept = keep_or_restore(val_before, val_after, &dense, &saved)?;
    Ok(Some(FaceAdaptReport {
        steps,
        epochs: None,
        samples: train.len(),
        train_before,
        train_after,
        val: val_before.zip(val_after),
        kept,
    }))
}

fn snapshot(vars: &[Var]) -> candle_core::Result<Vec<Tensor>> {
    vars.iter().map(|v| v.as_tensor().copy()).collect()
}

/// Whether to keep what was learnt: not when the validation accuracy dropped, in which case
/// `vars` get their `saved` values back.
fn keep_or_restore(
    before: Option<f64>,
    after: Option<f64>,
    vars: &[Var],
    saved: &[Tensor],
) -> candle_core::Result<bool> {
    let kept = match (before, after) {
        (Some(b), Some(a)) => a >= b,
        _ => true,
    };
    if !kept {
        for (v, t) in vars.iter().zip(saved) {
            v.set(t)?;
        }
    }
    Ok(kept)
}

/// Trains the whole face head of `net` (configuration `net_cfg`, parameters in `vars`) on
/// `train` for `cfg.epochs` epochs, then, with validation samples, restores the base head when
/// they are told apart worse than before. `shots` (the training samples from the shots, without
/// rehearsal frames) give the report's training accuracy. `None` without a face head or epochs.
pub fn train_face_head(
    net: &AnchorNet,
    net_cfg: NetConfig,
    vars: &VarMap,
    cfg: &FaceTrainConfig,
    train: &[Sample],
    shots: &[&Sample],
    val: &[Sample],
) -> Result<Option<FaceAdaptReport>, AdaptError> {
    if !net.has_face_head() || cfg.epochs == 0 || train.is_empty() {
        return Ok(None);
    }
    let dev = Device::Cpu;
    let head: Vec<Var> = {
        let data = vars
            .data()
            .lock()
            .map_err(|_| AdaptError::Export("variables lock poisoned".into()))?;
        data.iter()
            .filter(|(name, _)| name.starts_with(FACE_PREFIX))
            .map(|(_, v)| v.clone())
            .collect()
    };
    let saved = snapshot(&head)?;
    let val_refs: Vec<&Sample> = val.iter().collect();
    let acc =
        |set: &[&Sample]| -> Result<Option<f64>, AdaptError> { Ok(face_accuracy(net, set, &dev)?) };
    let (train_before, val_before) = (acc(shots)?, acc(&val_refs)?);
    let mut steps = 0usize;
    // The face parameters are the same variables `net` reads: it sees the trained head.
    train_face(
        cfg,
        net_cfg,
        vars,
        train,
        &[],
        &mut |_| steps += 1,
        &mut |_| {},
    )?;
    let (train_after, val_after) = (acc(shots)?, acc(&val_refs)?);
    let kept = keep_or_restore(val_before, val_after, &head, &saved)?;
    Ok(Some(FaceAdaptReport {
        steps,
        epochs: Some(cfg.epochs),
        samples: train.len(),
        train_before: train_before.unwrap_or(0.0),
        train_after: train_after.unwrap_or(0.0),
        val: val_before.zip(val_after),
        kept,
    }))
}
