//! im2col / col2im as candle custom ops, so a convolution is one matmul with fast gradients
//! (candle's CPU conv2d backward runs a slow transposed convolution).

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// Geometry of one convolution's patch extraction.
#[derive(Debug, Clone, Copy)]
pub struct Im2Col {
    /// Kernel size.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding on every side.
    pub pad: usize,
    /// Input `(n, c, h, w)`.
    pub dims: (usize, usize, usize, usize),
}

impl Im2Col {
    fn out_hw(&self) -> (usize, usize) {
        let (_, _, h, w) = self.dims;
        (
            (h + 2 * self.pad - self.k) / self.stride + 1,
            (w + 2 * self.pad - self.k) / self.stride + 1,
        )
    }

    /// Visits every run of one patch row that lies inside the input:
    /// `f(col_start, input_start, len)`, the input read every `stride` elements from
    /// `input_start`. Padding is never visited (its columns stay zero).
    fn for_each_run(&self, mut f: impl FnMut(usize, usize, usize)) {
        let (n, c, h, w) = self.dims;
        let (ho, wo) = self.out_hw();
        let (k, s, p) = (self.k, self.stride, self.pad);
        let mut row = 0usize;
        for b in 0..n {
            for ci in 0..c {
                let plane = (b * c + ci) * h * w;
                for ky in 0..k {
                    for kx in 0..k {
                        // ix = ox·s + kx − p must lie in [0, w).
                        let ox0 = (p.saturating_sub(kx)).div_ceil(s);
                        let ox1 = if w + p > kx {
                            ((w + p - kx - 1) / s + 1).min(wo)
                        } else {
                            0
                        };
                        for oy in 0..ho {
                            let iy = oy * s + ky;
                            if iy >= p && iy - p < h && ox1 > ox0 {
                                let ix0 = ox0 * s + kx - p;
                                f(row + ox0, plane + (iy - p) * w + ix0, ox1 - ox0);
                            }
                            row += wo;
                        }
                    }
                }
            }
        }
    }
}

/// The data of a contiguous f32 CPU tensor (what the custom ops of this crate take).
pub(crate) fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    let data = s.as_slice::<f32>()?;
    let (a, b) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("this op needs a contiguous f32 tensor".into()))?;
    Ok(&data[a..b])
}

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "im2col"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l)?;
        let (n, c, _, _) = self.dims;
        let (ho, wo) = self.out_hw();
        let mut out = vec![0f32; n * c * self.k * self.k * ho * wo];
        let s = self.stride;
        self.for_each_run(|o, i, len| {
            let dst = &mut out[o..o + len];
            if s == 1 {
                dst.copy_from_slice(&x[i..i + len]);
            } else {
                for (j, d) in dst.iter_mut().enumerate() {
                    *d = x[i + j * s];
                }
            }
        });
        Ok((
            CpuStorage::F32(out),
            Shape::from((n, c * self.k * self.k, ho * wo)),
        ))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Col2Im(*self))?))
    }
}

/// The adjoint of [`Im2Col`]: sums patch gradients back onto the input.
struct Col2Im(Im2Col);

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "col2im"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = contiguous_f32(s, l)?;
        let (n, c, h, w) = self.0.dims;
        let mut out = vec![0f32; n * c * h * w];
        let s = self.0.stride;
        self.0.for_each_run(|o, i, len| {
            for (j, gv) in g[o..o + len].iter().enumerate() {
                out[i + j * s] += gv;
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((n, c, h, w))))
    }
}

/// Convolution `[n, c, h, w] * [co, c, k, k] + [co]` with padding `k/2`.
pub fn conv2d(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    k: usize,
    stride: usize,
) -> Result<Tensor> {
    let dims = x.dims4()?;
    if k == 1 && stride == 1 {
        // A 1×1 convolution's columns are the input itself.
        let (n, c, h, w) = dims;
        let co = weight.dim(0)?;
        let y = weight
            .reshape((co, c))?
            .broadcast_matmul(&x.reshape((n, c, h * w))?)?
            .reshape((n, co, h, w))?;
        return y.broadcast_add(&bias.reshape((1, co, 1, 1))?);
    }
    let op = Im2Col {
        k,
        stride,
        pad: k / 2,
        dims,
    };
    let (ho, wo) = op.out_hw();
    let co = weight.dim(0)?;
    let col = x.contiguous()?.apply_op1(op)?;
    let wm = weight.reshape((co, dims.1 * k * k))?;
    let y = wm.broadcast_matmul(&col)?.reshape((dims.0, co, ho, wo))?;
    y.broadcast_add(&bias.reshape((1, co, 1, 1))?)
}

/// The patch columns of a frozen activation, `[n, c, h, w]` → `[n, c·k·k, ho·wo]`, detached: when
/// the first layer being trained reads an activation that never changes (a frozen backbone's),
/// its columns are extracted once instead of every step (see [`conv2d_on_cols`]).
pub fn frozen_cols(x: &Tensor, k: usize, stride: usize) -> Result<Tensor> {
    let op = Im2Col {
        k,
        stride,
        pad: k / 2,
        dims: x.dims4()?,
    };
    x.contiguous()?.apply_op1_no_bwd(&op)
}

/// The output size `(ho, wo)` of a `k`×`k` convolution with padding `k/2` and `stride` on an
/// `h`×`w` input.
pub fn out_hw(h: usize, w: usize, k: usize, stride: usize) -> (usize, usize) {
    Im2Col {
        k,
        stride,
        pad: k / 2,
        dims: (1, 1, h, w),
    }
    .out_hw()
}

/// `weight · cols[b]` for every `b`, as an op on the weight alone: its backward gives the
/// weight's gradient and nothing else. (candle's matmul backward also computes the gradient of
/// the columns, which for a frozen input is wasted work the size of the whole batch.)
struct FrozenColsMatmul {
    /// `[n, c·k·k, ho·wo]`, contiguous.
    cols: Tensor,
}

impl CustomOp1 for FrozenColsMatmul {
    fn name(&self) -> &'static str {
        "frozen_cols_matmul"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let w = contiguous_f32(s, l)?;
        let (co, kk) = l.shape().dims2()?;
        let wm = Tensor::from_slice(w, (co, kk), &candle_core::Device::Cpu)?;
        let y = wm.broadcast_matmul(&self.cols)?;
        let shape = y.shape().clone();
        Ok((CpuStorage::F32(y.flatten_all()?.to_vec1::<f32>()?), shape))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        // dW = Σ_b grad[b] · cols[b]ᵀ
        let g = grad.contiguous()?.matmul(&self.cols.t()?)?;
        Ok(Some(g.sum(0)?))
    }
}

/// The convolution of [`conv2d`] on columns from [`frozen_cols`]: the same numbers, with
/// gradients for `weight` and `bias` only.
pub fn conv2d_on_cols(
    cols: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    (ho, wo): (usize, usize),
) -> Result<Tensor> {
    let n = cols.dim(0)?;
    let co = weight.dim(0)?;
    let wm = weight.reshape((co, cols.dim(1)?))?;
    let y = wm.apply_op1(FrozenColsMatmul {
        cols: cols.contiguous()?,
    })?;
    y.reshape((n, co, ho, wo))?
        .broadcast_add(&bias.reshape((1, co, 1, 1))?)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use candle_core::{Device, Var};
    use rand::{Rng, SeedableRng};

    fn random(shape: &[usize], seed: u64) -> Tensor {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    #[test]
    fn im2col_convolution_equals_candles_convolution_and_its_gradients_the_difference_quotients() {
        for (k, stride, h, w) in [(3, 1, 9, 12), (3, 2, 9, 12), (3, 2, 8, 7), (1, 1, 9, 12)] {
            let case = format!("k={k} stride={stride} {h}×{w}");
            let params = [
                random(&[2, 3, h, w], 1),
                random(&[5, 3, k, k], 2),
                random(&[5], 3),
            ];
            let vars: Vec<Var> = params
                .iter()
                .map(|t| Var::from_tensor(t).unwrap())
                .collect();
            let ours = conv2d(&vars[0], &vars[1], &vars[2], k, stride).unwrap();
            let theirs = params[0]
                .conv2d(&params[1], k / 2, stride, 1, 1)
                .unwrap()
                .broadcast_add(&params[2].reshape((1, 5, 1, 1)).unwrap())
                .unwrap();
            assert_eq!(ours.dims(), theirs.dims(), "{case}");
            assert!(max_diff(&ours, &theirs) < 1e-5, "{case}");
            // Gradients against difference quotients: the loss is linear in each of input,
            // weight and bias, so a quotient is exact but for rounding. (candle's own conv2d
            // backward is no reference: for stride 2 on an even width it fails on the input.)
            let weights = random(ours.dims(), 4);
            let loss = |y: &Tensor| (y * &weights).unwrap().sum_all().unwrap();
            let grads = loss(&ours).backward().unwrap();
            let at = |which: usize, v: Vec<f32>| {
                let mut p: Vec<Tensor> = params.to_vec();
                p[which] = Tensor::from_vec(v, params[which].dims(), &Device::Cpu).unwrap();
                let y = conv2d(&p[0], &p[1], &p[2], k, stride).unwrap();
                f64::from(loss(&y).to_scalar::<f32>().unwrap())
            };
            for (which, name) in ["input", "weight", "bias"].iter().enumerate() {
                let g = grads.get(&vars[which]).unwrap().flatten_all().unwrap();
                let g = g.to_vec1::<f32>().unwrap();
                let v0 = params[which]
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
                let l0 = at(which, v0.clone());
                for i in (0..v0.len()).step_by(5) {
                    let mut vi = v0.clone();
                    vi[i] += 0.25;
                    let fd = (at(which, vi) - l0) / 0.25;
                    assert!(
                        (fd - f64::from(g[i])).abs() < 5e-3,
                        "{case}: {name} gradient {i}: backward {}, difference quotient {fd}",
                        g[i]
                    );
                }
            }
        }
    }

    #[test]
    fn convolution_on_frozen_columns_gives_the_same_output_and_weight_gradients() {
        for (k, stride) in [(3, 1), (3, 2)] {
            let x = random(&[3, 4, 10, 8], 4);
            let w = Var::from_tensor(&random(&[6, 4, k, k], 5)).unwrap();
            let b = Var::from_tensor(&random(&[6], 6)).unwrap();
            let reference = conv2d(&x, &w, &b, k, stride).unwrap();
            let cols = frozen_cols(&x, k, stride).unwrap();
            let hw = out_hw(10, 8, k, stride);
            let ours = conv2d_on_cols(&cols, &w, &b, hw).unwrap();
            assert!(max_diff(&ours, &reference) < 1e-5);
            // A loss that weighs every output differently, so every gradient entry is tested.
            let weights = random(reference.dims(), 7);
            let grads = |y: &Tensor| {
                (y * &weights)
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .backward()
                    .unwrap()
            };
            let (gr, go) = (grads(&reference), grads(&ours));
            for v in [&w, &b] {
                let d = max_diff(gr.get(v).unwrap(), go.get(v).unwrap());
                assert!(d < 1e-4, "k={k} stride={stride}: gradient differs by {d}");
            }
        }
    }
}
