//! Few-shot training of the heatmap head: the trainable layers after the frozen backbone, on
//! the backbone's features computed once per sample, with early stopping on the validation
//! shots' loss and the best epoch kept.

use super::settings::{AdaptError, AdaptSettings};
use crate::model::dataset::Sample;
use crate::model::train;
use candle_core::{Device, Tensor, Var};
use candle_nn::Optimizer;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// What training the heatmap head did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadRun {
    /// Epochs run.
    pub epochs_run: usize,
    /// The epoch kept (best validation loss, or the last without validation).
    pub best_epoch: usize,
}

/// Trains `trainable` (the head's parameters) through `head` on the frozen features `feats`
/// of `samples` (row `i` is sample `i`) with AdamW, `s.epochs` at most, shuffled by `rng`;
/// with validation (`val_loss` of the current head), stops after `s.patience` epochs without a
/// lower loss and puts the best epoch's parameters back. `on_epoch(epoch, epochs, train_loss)`
/// reports progress.
#[allow(clippy::too_many_arguments)] // the inputs of one training run, each named
pub fn train_head(
    trainable: &[Var],
    feats: &Tensor,
    samples: &[&Sample],
    head: &dyn Fn(&Tensor) -> Result<Tensor, candle_core::Error>,
    val_loss: Option<&dyn Fn() -> Result<f64, AdaptError>>,
    s: &AdaptSettings,
    rng: &mut ChaCha8Rng,
    on_epoch: &mut dyn FnMut(usize, usize, f64),
) -> Result<HeadRun, AdaptError> {
    let dev = Device::Cpu;
    let mut opt = train::adamw(trainable.to_vec(), s.lr)?;
    let mut idx: Vec<usize> = (0..samples.len()).collect();
    let mut best: Option<(f64, usize, Vec<Tensor>)> = None;
    let mut epochs_run = 0;
    for epoch in 1..=s.epochs {
        idx.shuffle(rng);
        let mut sum = 0.0;
        let mut batches = 0usize;
        for chunk in idx.chunks(s.batch.max(1)) {
            let ids = Tensor::from_vec(
                chunk.iter().map(|&i| i as u32).collect::<Vec<_>>(),
                chunk.len(),
                &dev,
            )?;
            let f = feats.index_select(&ids, 0)?;
            let batch: Vec<&Sample> = chunk.iter().map(|&i| samples[i]).collect();
            let t = train::targets(&batch, 1.0);
            let l = train::loss(&head(&f)?, &t)?;
            opt.backward_step(&l)?;
            sum += f64::from(l.to_scalar::<f32>()?);
            batches += 1;
        }
        epochs_run = epoch;
        on_epoch(epoch, s.epochs, sum / batches.max(1) as f64);
        let Some(val_loss) = val_loss else { continue };
        let vl = val_loss()?;
        if best.as_ref().is_none_or(|(b, _, _)| vl < *b) {
            let snap = trainable
                .iter()
                .map(|v| v.as_tensor().copy())
                .collect::<candle_core::Result<Vec<_>>>()?;
            best = Some((vl, epoch, snap));
        } else if best
            .as_ref()
            .is_some_and(|(_, e, _)| epoch - e >= s.patience.max(1))
        {
            break;
        }
    }
    let best_epoch = match &best {
        Some((_, e, snap)) => {
            for (v, t) in trainable.iter().zip(snap) {
                v.set(t)?;
            }
            *e
        }
        None => epochs_run,
    };
    Ok(HeadRun {
        epochs_run,
        best_epoch,
    })
}
