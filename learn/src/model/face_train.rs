//! Training the face head alone: its own parameters (prefix [`FACE_PREFIX`]) on Front/Back
//! labels with softmax cross-entropy, every other parameter of the network left as it is, so
//! that a trained anchor network gains a face head without its heatmaps moving.

use super::dataset::Sample;
use super::net::{AnchorNet, NetConfig, FACE_PREFIX};
use super::train::{adamw, cosine_lr, input_tensor, TrainError};
use agile_shared::anchor::{INPUT_H, INPUT_W, IN_CH};
use agile_shared::Face;
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// Settings of face-head training.
#[derive(Debug, Clone, Serialize)]
pub struct FaceTrainConfig {
    /// Passes over the training set.
    pub epochs: usize,
    /// Batch size.
    pub batch: usize,
    /// AdamW learning rate (cosine decay to 5 %).
    pub lr: f64,
    /// Seed of shuffling and colour augmentation.
    pub seed: u64,
    /// Per-sample random permutation of the colour channels and a gain on each. A part's colour
    /// says nothing about which face is up (backs are as often another colour as a darker
    /// front), so this was tried against the head learning the training parts' colours; on
    /// held-out parts it did not help (docs/perception.md), so it is off by default.
    pub colour_shuffle: bool,
}

impl Default for FaceTrainConfig {
    fn default() -> Self {
        Self {
            epochs: 8,
            batch: 32,
            lr: 2e-3,
            seed: 11,
            colour_shuffle: false,
        }
    }
}

/// Per-epoch numbers of face-head training.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FaceEpoch {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Front/Back accuracy of the head on the validation set (`None` without one).
    pub val_accuracy: Option<f64>,
}

fn label(s: &Sample) -> u32 {
    match s.class {
        Face::Front => 0,
        Face::Back => 1,
    }
}

/// A batch's input with each sample's colour channels permuted and scaled by a gain in
/// 0.6–1.4 (in 8-bit space, undoing and redoing the input normalisation); depth untouched.
fn shuffled_input(
    batch: &[&Sample],
    rng: &mut impl Rng,
    dev: &Device,
) -> candle_core::Result<Tensor> {
    let plane = INPUT_H * INPUT_W;
    let mut data = Vec::with_capacity(batch.len() * IN_CH * plane);
    for s in batch {
        let mut perm = [0usize, 1, 2];
        perm.shuffle(rng);
        for &c in &perm {
            let g: f32 = rng.gen_range(0.6..1.4);
            data.extend(
                s.input[c * plane..(c + 1) * plane]
                    .iter()
                    .map(|&x| (g * (0.25 * x + 0.5) - 0.5) / 0.25),
            );
        }
        data.extend_from_slice(&s.input[3 * plane..IN_CH * plane]);
    }
    Tensor::from_vec(data, (batch.len(), IN_CH, INPUT_H, INPUT_W), dev)
}

/// Front/Back accuracy of the face head over `samples`; `None` without a face head.
pub fn face_accuracy(
    net: &AnchorNet,
    samples: &[&Sample],
    dev: &Device,
) -> Result<Option<f64>, TrainError> {
    if samples.is_empty() {
        return Ok(None);
    }
    let mut right = 0usize;
    for chunk in samples.chunks(32) {
        let Some(logits) = net.forward_face(&input_tensor(chunk, dev)?)? else {
            return Ok(None);
        };
        let pred = logits.argmax(1)?.to_vec1::<u32>()?;
        right += pred
            .iter()
            .zip(chunk)
            .filter(|(p, s)| **p == label(s))
            .count();
    }
    Ok(Some(right as f64 / samples.len() as f64))
}

/// Trains the face head of `net_cfg` (which must have one) in `vars`, whose face parameters
/// must exist (initialised or imported); nothing else in `vars` changes. `on_step` is called
/// after each batch with its loss, `on_epoch` after each epoch.
pub fn train_face(
    cfg: &FaceTrainConfig,
    net_cfg: NetConfig,
    vars: &VarMap,
    train_set: &[Sample],
    val_set: &[Sample],
    on_step: &mut dyn FnMut(f64),
    on_epoch: &mut dyn FnMut(&FaceEpoch),
) -> Result<Vec<FaceEpoch>, TrainError> {
    if train_set.is_empty() {
        return Err(TrainError::Empty);
    }
    if net_cfg.face.is_none() {
        return Err(TrainError::NoFaceHead);
    }
    let dev = Device::Cpu;
    let net = AnchorNet::new(net_cfg, VarBuilder::from_varmap(vars, DType::F32, &dev))?;
    let trainable: Vec<Var> = {
        let data = vars
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("variables lock poisoned".into()))?;
        let mut named: Vec<(&String, &Var)> = data
            .iter()
            .filter(|(name, _)| name.starts_with(FACE_PREFIX))
            .collect();
        // A fixed order keeps the optimiser, and so training, deterministic.
        named.sort_by(|a, b| a.0.cmp(b.0));
        named.into_iter().map(|(_, v)| v.clone()).collect()
    };
    let mut opt = adamw(trainable, cfg.lr)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut order: Vec<usize> = (0..train_set.len()).collect();
    let batch = cfg.batch.max(1);
    let steps_per_epoch = train_set.len().div_ceil(batch);
    let total = (steps_per_epoch * cfg.epochs).max(1);
    let val: Vec<&Sample> = val_set.iter().collect();
    let mut reports = Vec::new();
    let mut step = 0usize;
    for epoch in 1..=cfg.epochs {
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for chunk in order.chunks(batch) {
            opt.set_learning_rate(cosine_lr(cfg.lr, step, total));
            let b: Vec<&Sample> = chunk.iter().map(|&i| &train_set[i]).collect();
            let x = if cfg.colour_shuffle {
                shuffled_input(&b, &mut rng, &dev)?
            } else {
                input_tensor(&b, &dev)?
            };
            let y = Tensor::from_vec(
                b.iter().map(|s| label(s)).collect::<Vec<u32>>(),
                b.len(),
                &dev,
            )?;
            let logits = net.forward_face(&x)?.ok_or(TrainError::NoFaceHead)?;
            let l = candle_nn::loss::cross_entropy(&logits, &y)?;
            opt.backward_step(&l)?;
            let lv = f64::from(l.to_scalar::<f32>()?);
            sum += lv;
            step += 1;
            on_step(lv);
        }
        let report = FaceEpoch {
            epoch,
            loss: sum / steps_per_epoch as f64,
            val_accuracy: face_accuracy(&net, &val, &dev)?,
        };
        on_epoch(&report);
        reports.push(report);
    }
    Ok(reports)
}
