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

fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    let data = s.as_slice::<f32>()?;
    let (a, b) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("im2col needs a contiguous f32 tensor".into()))?;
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
