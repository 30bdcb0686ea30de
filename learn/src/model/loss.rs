//! The training loss — CenterNet's penalty-reduced focal loss on the Front/Back heatmaps plus L1
//! on the in-cell offsets at the true cell, both per image — as one fused op with an analytic
//! gradient. Written out in candle ops it is some thirty element-wise ops whose backward also
//! computes gradients for every constant target tensor; on a 2-core CPU that made the loss's
//! backward the largest part of a few-shot training step. The tests hold it to the composed
//! form, value and gradient.

use super::dataset::Sample;
use super::im2col::contiguous_f32;
use agile_shared::Face;
use agile_vision::anchor::{GRID_H, GRID_W, OUT_CH};
use candle_core::{CpuStorage, CustomOp1, Device, Layout, Shape, Tensor};
use std::sync::Arc;

/// Predicted probabilities are clamped to `[P_MIN, 1 − P_MIN]` before the logarithms (no
/// gradient flows through a clamped value).
const P_MIN: f32 = 1e-4;

/// The targets of a batch: per image, the Gaussian-splatted heatmap of its class channel, the
/// true cell, the offsets at that cell.
#[derive(Debug, Clone)]
pub struct Targets(Arc<TargetData>);

#[derive(Debug)]
struct TargetData {
    n: usize,
    /// `[n, 2, H, W]`: Gaussian around the true cell in the true class's channel.
    gauss: Vec<f32>,
    /// `[n, 2, H, W]`: 1 at the true cell in the true class's channel.
    pos: Vec<f32>,
    /// `[n, 2, H, W]`: the true in-cell offsets at the true cell.
    offset: Vec<f32>,
    /// `[n, H, W]`: 1 at the true cell.
    mask: Vec<f32>,
}

/// The heatmap, offset and mask targets of a batch (Gaussian σ in cells).
pub fn targets(samples: &[&Sample], sigma: f32) -> Targets {
    let plane = GRID_H * GRID_W;
    let n = samples.len();
    let mut gauss = vec![0f32; n * 2 * plane];
    let mut pos = vec![0f32; n * 2 * plane];
    let mut offset = vec![0f32; n * 2 * plane];
    let mut mask = vec![0f32; n * plane];
    let s2 = 2.0 * sigma * sigma;
    for (b, s) in samples.iter().enumerate() {
        let c = match s.class {
            Face::Front => 0,
            Face::Back => 1,
        };
        let (cy, cx) = s.cell;
        let base = (b * 2 + c) * plane;
        for y in 0..GRID_H {
            for x in 0..GRID_W {
                let d2 = (x as f32 - cx as f32).powi(2) + (y as f32 - cy as f32).powi(2);
                gauss[base + y * GRID_W + x] = (-d2 / s2).exp();
            }
        }
        let i = cy * GRID_W + cx;
        pos[base + i] = 1.0;
        offset[b * 2 * plane + i] = s.offset.0;
        offset[(b * 2 + 1) * plane + i] = s.offset.1;
        mask[b * plane + i] = 1.0;
    }
    Targets(Arc::new(TargetData {
        n,
        gauss,
        pos,
        offset,
        mask,
    }))
}

/// The loss of a batch of network outputs `[n, 4, H, W]` (two heatmap logits, two offsets).
pub fn loss(out: &Tensor, t: &Targets) -> candle_core::Result<Tensor> {
    let (n, c, h, w) = out.dims4()?;
    if (n, c, h, w) != (t.0.n, OUT_CH, GRID_H, GRID_W) {
        return Err(candle_core::Error::Msg(format!(
            "loss of a {n}×{c}×{h}×{w} output against targets for {}×{OUT_CH}×{GRID_H}×{GRID_W}",
            t.0.n
        )));
    }
    out.contiguous()?.apply_op1(FocalOffsetLoss(t.0.clone()))
}

struct FocalOffsetLoss(Arc<TargetData>);

/// Per element of a heat channel: its loss term and the term's derivative by the logit.
fn focal_term(z: f32, g: f32, pos: f32) -> (f64, f32) {
    let s = 1.0 / (1.0 + (-z).exp());
    let p = s.clamp(P_MIN, 1.0 - P_MIN);
    let q = 1.0 - p;
    let (lp, lq) = (p.ln(), q.ln());
    let neg_w = (1.0 - g).powi(4) * (1.0 - pos);
    let value = pos * q * q * lp + neg_w * p * p * lq;
    let dvalue_dp = pos * (-2.0 * q * lp + q * q / p) + neg_w * (2.0 * p * lq - p * p / q);
    let dp_dz = if s > P_MIN && s < 1.0 - P_MIN {
        s * (1.0 - s)
    } else {
        0.0
    };
    (f64::from(value), dvalue_dp * dp_dz)
}

impl FocalOffsetLoss {
    /// Calls `f(index, value, derivative)` for every element of the output `x`; the loss is the
    /// sum of the values.
    fn for_each(&self, x: &[f32], mut f: impl FnMut(usize, f64, f32)) {
        let t = &self.0;
        let plane = GRID_H * GRID_W;
        let inv_n = 1.0 / t.n as f32;
        for b in 0..t.n {
            for c in 0..2 {
                let o = (b * OUT_CH + c) * plane;
                let tg = (b * 2 + c) * plane;
                for i in 0..plane {
                    let (v, d) = focal_term(x[o + i], t.gauss[tg + i], t.pos[tg + i]);
                    f(o + i, -v * f64::from(inv_n), -d * inv_n);
                }
            }
            for c in 0..2 {
                let o = (b * OUT_CH + 2 + c) * plane;
                let tg = (b * 2 + c) * plane;
                for i in 0..plane {
                    let m = t.mask[b * plane + i];
                    let e = x[o + i] - t.offset[tg + i];
                    let sign = if e >= 0.0 { 1.0 } else { -1.0 };
                    f(o + i, f64::from(e.abs() * m * inv_n), sign * m * inv_n);
                }
            }
        }
    }
}

impl CustomOp1 for FocalOffsetLoss {
    fn name(&self) -> &'static str {
        "focal_offset_loss"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l)?;
        let mut sum = 0f64;
        self.for_each(x, |_, v, _| sum += v);
        Ok((CpuStorage::F32(vec![sum as f32]), Shape::from(())))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let x = arg.flatten_all()?.to_vec1::<f32>()?;
        let mut d = vec![0f32; x.len()];
        self.for_each(&x, |i, _, g| d[i] = g);
        let d = Tensor::from_vec(d, arg.shape(), &Device::Cpu)?;
        Ok(Some(d.broadcast_mul(grad)?))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use candle_core::{DType, Var};
    use rand::{Rng, SeedableRng};

    /// The loss written out in candle ops (what training used before the fused op).
    fn composed(out: &Tensor, t: &Targets) -> Tensor {
        let d = &t.0;
        let dev = Device::Cpu;
        let (n, h, w) = (d.n, GRID_H, GRID_W);
        let gauss = Tensor::from_vec(d.gauss.clone(), (n, 2, h, w), &dev).unwrap();
        let pos = Tensor::from_vec(d.pos.clone(), (n, 2, h, w), &dev).unwrap();
        let offset = Tensor::from_vec(d.offset.clone(), (n, 2, h, w), &dev).unwrap();
        let mask = Tensor::from_vec(d.mask.clone(), (n, 1, h, w), &dev).unwrap();
        let nf = n as f64;
        let heat = out.narrow(1, 0, 2).unwrap();
        let off = out.narrow(1, 2, 2).unwrap();
        let p = candle_nn::ops::sigmoid(&heat)
            .unwrap()
            .clamp(P_MIN, 1.0 - P_MIN)
            .unwrap();
        let q = p.affine(-1.0, 1.0).unwrap();
        let pos_term = (q.sqr().unwrap() * p.log().unwrap() * &pos)
            .unwrap()
            .sum_all()
            .unwrap();
        let neg_w = gauss
            .affine(-1.0, 1.0)
            .unwrap()
            .sqr()
            .unwrap()
            .sqr()
            .unwrap();
        let not_pos = pos.affine(-1.0, 1.0).unwrap();
        let neg_term = (neg_w * p.sqr().unwrap() * q.log().unwrap() * not_pos)
            .unwrap()
            .sum_all()
            .unwrap();
        let focal = ((pos_term + neg_term).unwrap() * (-1.0 / nf)).unwrap();
        let l1 = ((off - &offset)
            .unwrap()
            .abs()
            .unwrap()
            .broadcast_mul(&mask)
            .unwrap()
            .sum_all()
            .unwrap()
            * (1.0 / nf))
            .unwrap();
        (focal + l1).unwrap()
    }

    fn batch(n: usize, seed: u64) -> (Vec<Sample>, Vec<f32>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let samples = (0..n)
            .map(|i| Sample {
                input: Vec::new(),
                class: if i % 2 == 0 { Face::Front } else { Face::Back },
                cell: (rng.gen_range(0..GRID_H), rng.gen_range(0..GRID_W)),
                offset: (rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)),
                anchor_px: [0.0, 0.0],
                part: 0,
            })
            .collect();
        // Logits wide enough that some probabilities clamp — but not within 0.05 of where the
        // clamp starts (|z| = ln(1/P_MIN − 1) ≈ 9.21), where the gradient jumps and the two
        // forms' last-bit differences in the sigmoid pick different sides.
        let edge = (1.0 / P_MIN - 1.0).ln();
        let x = (0..n * OUT_CH * GRID_H * GRID_W)
            .map(|_| loop {
                let z: f32 = rng.gen_range(-11.0..11.0);
                if (z.abs() - edge).abs() > 0.05 {
                    break z;
                }
            })
            .collect();
        (samples, x)
    }

    #[test]
    fn the_fused_loss_equals_the_composed_loss_in_value_and_gradient() {
        for (n, seed) in [(1, 1), (3, 2), (8, 3)] {
            let (samples, x) = batch(n, seed);
            let refs: Vec<&Sample> = samples.iter().collect();
            let t = targets(&refs, 1.5);
            let shape = (n, OUT_CH, GRID_H, GRID_W);
            let a = Var::from_tensor(&Tensor::from_vec(x.clone(), shape, &Device::Cpu).unwrap())
                .unwrap();
            let b = Var::from_tensor(&Tensor::from_vec(x, shape, &Device::Cpu).unwrap()).unwrap();
            let la = loss(a.as_tensor(), &t).unwrap();
            let lb = composed(b.as_tensor(), &t);
            let (va, vb) = (
                la.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap(),
                lb.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap(),
            );
            assert!(
                (va - vb).abs() <= 1e-4 * vb.abs().max(1.0),
                "n={n}: fused {va}, composed {vb}"
            );
            let ga = la
                .backward()
                .unwrap()
                .get(a.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let gb = lb
                .backward()
                .unwrap()
                .get(b.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let scale = gb.iter().fold(0f32, |m, g| m.max(g.abs()));
            let worst = ga
                .iter()
                .zip(&gb)
                .fold(0f32, |m, (p, q)| m.max((p - q).abs()));
            assert!(scale > 0.0);
            assert!(
                worst <= 1e-4 * scale,
                "n={n}: gradients differ by {worst} (largest {scale})"
            );
        }
    }

    #[test]
    fn the_loss_refuses_targets_of_another_batch_size() {
        let (samples, x) = batch(2, 4);
        let refs: Vec<&Sample> = samples.iter().take(1).collect();
        let out = Tensor::from_vec(x, (2, OUT_CH, GRID_H, GRID_W), &Device::Cpu).unwrap();
        let e = loss(&out, &targets(&refs, 1.0)).unwrap_err().to_string();
        assert!(e.contains("against targets for 1"), "{e}");
    }
}
