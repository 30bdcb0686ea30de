//! Training the face head alone: its own parameters (prefix [`FACE_PREFIX`]) on Front/Back
//! labels with softmax cross-entropy, every other parameter of the network left as it is, so
//! that a trained anchor network gains a face head without its heatmaps moving.

use super::dataset::Sample;
use super::net::{AnchorNet, NetConfig, FACE_PREFIX};
use super::train::{adamw, cosine_lr, input_tensor, TrainError};
use agile_shared::Face;
use agile_vision::anchor::{INPUT_H, INPUT_W, IN_CH};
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
    /// Per-sample random mirroring of the frame, left–right and/or top–bottom (both is a half
    /// turn, exact for an overhead camera). Which face is up does not change under a mirror,
    /// so each training part is seen in four arrangements instead of one.
    pub mirror: bool,
}

impl Default for FaceTrainConfig {
    fn default() -> Self {
        Self {
            epochs: 8,
            batch: 32,
            lr: 2e-3,
            seed: 11,
            colour_shuffle: false,
            mirror: false,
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

/// A batch's input with the augmentations `cfg` turns on, drawn per sample: colour channels
/// permuted and scaled by a gain in 0.6–1.4 (in 8-bit space, undoing and redoing the input
/// normalisation; depth untouched), and the frame mirrored left–right and/or top–bottom.
fn augmented_input(
    batch: &[&Sample],
    cfg: &FaceTrainConfig,
    rng: &mut impl Rng,
    dev: &Device,
) -> candle_core::Result<Tensor> {
    let plane = INPUT_H * INPUT_W;
    let mut data = Vec::with_capacity(batch.len() * IN_CH * plane);
    for s in batch {
        let mut perm = [0usize, 1, 2];
        let mut gain = [1.0f32; 3];
        if cfg.colour_shuffle {
            perm.shuffle(rng);
            for g in &mut gain {
                *g = rng.gen_range(0.6..1.4);
            }
        }
        let (flip_x, flip_y) = if cfg.mirror {
            (rng.gen_bool(0.5), rng.gen_bool(0.5))
        } else {
            (false, false)
        };
        for c in 0..IN_CH {
            let (src, g) = if c < 3 { (perm[c], gain[c]) } else { (c, 1.0) };
            let src = &s.input[src * plane..(src + 1) * plane];
            for y in 0..INPUT_H {
                let sy = if flip_y { INPUT_H - 1 - y } else { y };
                let row = &src[sy * INPUT_W..(sy + 1) * INPUT_W];
                let scale = |x: f32| {
                    if c < 3 && g != 1.0 {
                        (g * (0.25 * x + 0.5) - 0.5) / 0.25
                    } else {
                        x
                    }
                };
                if flip_x {
                    data.extend(row.iter().rev().map(|&x| scale(x)));
                } else {
                    data.extend(row.iter().map(|&x| scale(x)));
                }
            }
        }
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
            let x = if cfg.colour_shuffle || cfg.mirror {
                augmented_input(&b, cfg, &mut rng, &dev)?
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic
    use super::*;

    fn sample() -> Sample {
        // Every value distinct, so any rearrangement shows.
        let n = IN_CH * INPUT_H * INPUT_W;
        Sample {
            input: (0..n).map(|i| i as f32 * 1e-3).collect(),
            class: Face::Back,
            anchor_px: [0.0, 0.0],
            cell: (0, 0),
            offset: (0.0, 0.0),
            part: 0,
        }
    }

    #[test]
    fn mirroring_draws_each_of_the_four_arrangements_and_nothing_else() {
        let s = sample();
        let cfg = FaceTrainConfig {
            mirror: true,
            ..Default::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let batch = vec![&s; 32];
        let x = augmented_input(&batch, &cfg, &mut rng, &Device::Cpu).unwrap();
        let rows = x.flatten_from(1).unwrap().to_vec2::<f32>().unwrap();
        let arrangements: Vec<Vec<f32>> =
            [(false, false), (true, false), (false, true), (true, true)]
                .iter()
                .map(|&(fx, fy)| agile_vision::anchor::mirror_input(&s.input, fx, fy))
                .collect();
        let mut seen = [0usize; 4];
        for r in &rows {
            let k = arrangements
                .iter()
                .position(|a| a == r)
                .expect("a sample that is no mirror of the input");
            seen[k] += 1;
        }
        assert!(seen.iter().all(|&n| n > 0), "{seen:?}");
        // Off, the input passes unchanged.
        let plain = FaceTrainConfig::default();
        let x = augmented_input(&batch[..1], &plain, &mut rng, &Device::Cpu).unwrap();
        assert_eq!(x.flatten_all().unwrap().to_vec1::<f32>().unwrap(), s.input);
    }
}
