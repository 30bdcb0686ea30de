//! Training the anchor network on simulator frames: CenterNet-style penalty-reduced focal loss on
//! the class heatmaps and L1 on the in-cell offsets at the true cell, AdamW, deterministic from a
//! seed.

use super::dataset::Sample;
use super::net::{AnchorNet, NetConfig};
use agile_shared::Face;
use agile_vision::anchor::{
    self, DecodedAnchor, FACE_CH, GRID_H, GRID_W, INPUT_H, INPUT_W, IN_CH, OUT_CH,
};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;

/// Training settings.
#[derive(Debug, Clone, Serialize)]
pub struct TrainConfig {
    /// Network widths.
    pub net: NetConfig,
    /// Passes over the training set.
    pub epochs: usize,
    /// Batch size.
    pub batch: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// Gaussian σ of the heatmap targets (cells).
    pub sigma_cells: f32,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            net: NetConfig::default(),
            epochs: 20,
            batch: 16,
            lr: 2e-3,
            sigma_cells: 1.0,
            seed: 7,
        }
    }
}

/// Per-epoch numbers.
#[derive(Debug, Clone, Serialize)]
pub struct EpochReport {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Validation metrics, when a validation set is given.
    pub val: Option<Metrics>,
}

/// Anchor accuracy over a set of frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Frames.
    pub frames: usize,
    /// Front/Back accuracy.
    pub class_accuracy: f64,
    /// Median anchor error (camera px), over frames with the right class.
    pub median_px: f64,
    /// 95th percentile anchor error.
    pub p95_px: f64,
    /// Median anchor error over the Front frames read Front (NaN without any): the centroid.
    pub front_median_px: f64,
    /// Median anchor error over the Back frames read Back (NaN without any): the rim point, where
    /// a network that finds the rim may still pick another point of it than the label's.
    pub back_median_px: f64,
    /// Frames whose confidence was below the threshold.
    pub misses: usize,
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// candle failed.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// No samples.
    #[error("the training set is empty")]
    Empty,
    /// Face-head training on a network description without a face head.
    #[error("the network has no face head to train (its description has `face: null`)")]
    NoFaceHead,
    /// Decoding output failed.
    #[error("decoding model output: {0}")]
    Decode(#[from] anchor::DecodeError),
}

/// A batch of inputs as a tensor.
pub fn input_tensor(samples: &[&Sample], dev: &Device) -> candle_core::Result<Tensor> {
    let mut data = Vec::with_capacity(samples.len() * IN_CH * INPUT_H * INPUT_W);
    for s in samples {
        data.extend_from_slice(&s.input);
    }
    Tensor::from_vec(data, (samples.len(), IN_CH, INPUT_H, INPUT_W), dev)
}

pub(crate) use super::loss::{loss, targets};

/// Decodes a batch of outputs.
pub fn decode_batch(out: &Tensor) -> Result<Vec<DecodedAnchor>, TrainError> {
    decode_batch_with_face(out, None)
}

/// Decodes a batch of heatmaps and, from a network with a face head, its logits `[N, 2]`
/// ([`anchor::decode_with_face`]).
pub fn decode_batch_with_face(
    out: &Tensor,
    face: Option<&Tensor>,
) -> Result<Vec<DecodedAnchor>, TrainError> {
    decode_batch_with_faces(out, face, &[])
}

/// [`decode_batch_with_face`], the face of sample `b` decided as `faces[b]` says where it says
/// one (the anchor then that face's map's strongest cell); `faces` may be shorter.
fn decode_batch_with_faces(
    out: &Tensor,
    face: Option<&Tensor>,
    faces: &[Option<Face>],
) -> Result<Vec<DecodedAnchor>, TrainError> {
    let n = out.dim(0)?;
    let flat = out.flatten_all()?.to_vec1::<f32>()?;
    let logits = face
        .map(|f| f.flatten_all().and_then(|f| f.to_vec1::<f32>()))
        .transpose()?;
    let per = OUT_CH * GRID_H * GRID_W;
    (0..n)
        .map(|b| {
            let forced = faces.get(b).copied().flatten().map(|f| match f {
                Face::Front => [1.0, 0.0],
                Face::Back => [0.0, 1.0],
            });
            let l = match &forced {
                Some(l) => Some(&l[..]),
                None => logits
                    .as_ref()
                    .map(|l| l.get(b * FACE_CH..(b + 1) * FACE_CH).unwrap_or_default()),
            };
            Ok(anchor::decode_with_face(&flat[b * per..(b + 1) * per], l)?)
        })
        .collect()
}

/// Accuracy of predictions against samples.
pub fn metrics(samples: &[&Sample], preds: &[DecodedAnchor], min_confidence: f64) -> Metrics {
    // Errors per true face, over the frames read right.
    let mut errs: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let (mut right, mut misses) = (0usize, 0usize);
    for (s, p) in samples.iter().zip(preds) {
        if p.confidence < min_confidence {
            misses += 1;
            continue;
        }
        if p.class == s.class {
            right += 1;
            let e = (p.anchor_px[0] - s.anchor_px[0]).hypot(p.anchor_px[1] - s.anchor_px[1]);
            errs[usize::from(s.class == Face::Back)].push(e);
        }
    }
    let q = |errs: &mut Vec<f64>, f: f64| {
        errs.sort_by(f64::total_cmp);
        if errs.is_empty() {
            f64::NAN
        } else {
            errs[((errs.len() - 1) as f64 * f).round() as usize]
        }
    };
    let mut all: Vec<f64> = errs.concat();
    let [mut front, mut back] = errs;
    Metrics {
        frames: samples.len(),
        class_accuracy: right as f64 / (samples.len() - misses).max(1) as f64,
        median_px: q(&mut all, 0.5),
        p95_px: q(&mut all, 0.95),
        front_median_px: q(&mut front, 0.5),
        back_median_px: q(&mut back, 0.5),
        misses,
    }
}

/// Runs the network over samples in batches.
pub fn predict(
    net: &AnchorNet,
    samples: &[&Sample],
    dev: &Device,
) -> Result<Vec<DecodedAnchor>, TrainError> {
    predict_with_faces(net, samples, &[], dev)
}

/// [`predict`], with the face of sample `i` decided as `faces[i]` says where it says one (the
/// face memory's reading; the anchor is then that face's map's strongest cell), by the network
/// elsewhere; `faces` may be shorter than `samples`.
pub fn predict_with_faces(
    net: &AnchorNet,
    samples: &[&Sample],
    faces: &[Option<Face>],
    dev: &Device,
) -> Result<Vec<DecodedAnchor>, TrainError> {
    let mut out = Vec::with_capacity(samples.len());
    for (c, chunk) in samples.chunks(32).enumerate() {
        let x = input_tensor(chunk, dev)?;
        let face = net.forward_face(&x)?;
        let forced = faces.get(c * 32..).unwrap_or_default();
        out.extend(decode_batch_with_faces(
            &net.forward(&x)?,
            face.as_ref(),
            forced,
        )?);
    }
    Ok(out)
}

/// AdamW as every training here runs it (weight decay 1e-4).
pub(crate) fn adamw(vars: Vec<Var>, lr: f64) -> candle_core::Result<AdamW> {
    AdamW::new(
        vars,
        ParamsAdamW {
            lr,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )
}

/// The learning rate at `step` of `total`: cosine decay from `lr` to 5 % of it.
pub(crate) fn cosine_lr(lr: f64, step: usize, total: usize) -> f64 {
    let frac = step as f64 / total.max(1) as f64;
    lr * (0.05 + 0.95 * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos()))
}

/// Trains a network, starting from `init` (for example an imported model) or, when `None`, from
/// a seeded initialisation; `on_step` is called after each batch with the loss, `on_epoch` after
/// each epoch.
pub fn train(
    cfg: &TrainConfig,
    init: Option<VarMap>,
    train_set: &[Sample],
    val_set: &[Sample],
    on_step: &mut dyn FnMut(f64),
    on_epoch: &mut dyn FnMut(&EpochReport),
) -> Result<(VarMap, AnchorNet, Vec<EpochReport>), TrainError> {
    if train_set.is_empty() {
        return Err(TrainError::Empty);
    }
    let dev = Device::Cpu;
    let varmap = match init {
        Some(v) => v,
        None => {
            let v = VarMap::new();
            super::net::init_params(&cfg.net, &v, cfg.seed, &dev)?;
            v
        }
    };
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let net = AnchorNet::new(cfg.net, vb)?;
    let mut opt = adamw(varmap.all_vars(), cfg.lr)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut order: Vec<usize> = (0..train_set.len()).collect();
    let steps_per_epoch = train_set.len().div_ceil(cfg.batch);
    let total = (steps_per_epoch * cfg.epochs).max(1);
    let mut reports = Vec::new();
    let val: Vec<&Sample> = val_set.iter().collect();
    let mut step = 0usize;
    for epoch in 1..=cfg.epochs {
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for chunk in order.chunks(cfg.batch) {
            opt.set_learning_rate(cosine_lr(cfg.lr, step, total));
            let batch: Vec<&Sample> = chunk.iter().map(|&i| &train_set[i]).collect();
            let x = input_tensor(&batch, &dev)?;
            let t = targets(&batch, cfg.sigma_cells);
            let l = loss(&net.forward(&x)?, &t)?;
            opt.backward_step(&l)?;
            let lv = f64::from(l.to_scalar::<f32>()?);
            sum += lv;
            step += 1;
            on_step(lv);
        }
        let report = EpochReport {
            epoch,
            loss: sum / steps_per_epoch as f64,
            val: if val.is_empty() {
                None
            } else {
                Some(metrics(&val, &predict(&net, &val, &dev)?, 0.0))
            },
        };
        on_epoch(&report);
        reports.push(report);
    }
    Ok((varmap, net, reports))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(class: Face, anchor_px: [f64; 2]) -> Sample {
        Sample {
            input: Vec::new(),
            class,
            anchor_px,
            cell: (0, 0),
            offset: (0.0, 0.0),
            part: 0,
        }
    }

    fn read(class: Face, anchor_px: [f64; 2]) -> DecodedAnchor {
        DecodedAnchor {
            class,
            anchor_px,
            confidence: 0.9,
        }
    }

    #[test]
    fn metrics_give_each_face_its_own_median_over_frames_read_right() {
        let s = [
            sample(Face::Front, [100.0, 100.0]),
            sample(Face::Front, [100.0, 100.0]),
            sample(Face::Front, [100.0, 100.0]),
            sample(Face::Back, [200.0, 200.0]),
            sample(Face::Back, [200.0, 200.0]),
            sample(Face::Back, [200.0, 200.0]),
        ];
        let p = [
            read(Face::Front, [101.0, 100.0]),
            read(Face::Front, [102.0, 100.0]),
            // Read Back: counts against accuracy, not in either median.
            read(Face::Back, [100.0, 100.0]),
            read(Face::Back, [200.0, 230.0]),
            read(Face::Back, [200.0, 240.0]),
            read(Face::Back, [200.0, 250.0]),
        ];
        let refs: Vec<&Sample> = s.iter().collect();
        let m = metrics(&refs, &p, 0.0);
        assert_eq!(m.frames, 6);
        assert!((m.class_accuracy - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(m.front_median_px, 2.0);
        assert_eq!(m.back_median_px, 40.0);
        // All five right: 1, 2, 30, 40, 50.
        assert_eq!(m.median_px, 30.0);
    }

    #[test]
    fn metrics_without_frames_of_a_face_give_no_median_for_it() {
        let s = [sample(Face::Front, [10.0, 10.0])];
        let p = [read(Face::Front, [13.0, 14.0])];
        let m = metrics(&[&s[0]], &p, 0.0);
        assert_eq!(m.front_median_px, 5.0);
        assert!(m.back_median_px.is_nan());
    }
}
