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

    /// Visits every (patch row, input index) pair: `f(col_index, Some(input_index))` or `None` for
    /// padding.
    fn for_each(&self, mut f: impl FnMut(usize, Option<usize>)) {
        let (n, c, h, w) = self.dims;
        let (ho, wo) = self.out_hw();
        let (k, s, p) = (self.k, self.stride, self.pad as isize);
        let mut o = 0usize;
        for b in 0..n {
            for ci in 0..c {
                let plane = (b * c + ci) * h * w;
                for ky in 0..k {
                    for kx in 0..k {
                        for oy in 0..ho {
                            let iy = (oy * s + ky) as isize - p;
                            for ox in 0..wo {
                                let ix = (ox * s + kx) as isize - p;
                                let inside =
                                    iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w;
                                f(o, inside.then(|| plane + iy as usize * w + ix as usize));
                                o += 1;
                            }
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
        self.for_each(|o, i| {
            if let Some(i) = i {
                out[o] = x[i];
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
        self.0.for_each(|o, i| {
            if let Some(i) = i {
                out[i] += g[o];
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
    fn im2col_convolution_equals_candles_convolution() {
        for (k, stride) in [(3, 1), (3, 2), (1, 1)] {
            let x = random(&[2, 3, 9, 12], 1);
            let w = random(&[5, 3, k, k], 2);
            let b = random(&[5], 3);
            let ours = conv2d(&x, &w, &b, k, stride).unwrap();
            let theirs = x
                .conv2d(&w, k / 2, stride, 1, 1)
                .unwrap()
                .broadcast_add(&b.reshape((1, 5, 1, 1)).unwrap())
                .unwrap();
            assert_eq!(ours.dims(), theirs.dims(), "k={k} stride={stride}");
            assert!(max_diff(&ours, &theirs) < 1e-5, "k={k} stride={stride}");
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
