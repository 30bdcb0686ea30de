//! The anchor network: a small encoder–decoder CNN, described once as a list of operations that
//! both the candle forward pass and the ONNX exporter walk, so the two cannot drift apart.

use agile_vision::anchor::{FACE_CH, IN_CH, OUT_CH};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

/// Channel widths of the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Encoder widths at strides 2, 4 and 8 of the input.
    pub widths: [usize; 3],
    /// Width of the decoder's last stage and the head.
    pub head: usize,
    /// The face head, when the model has one (models exported before it existed have none).
    #[serde(default)]
    pub face: Option<FaceConfig>,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self {
            widths: [8, 16, 32],
            head: 8,
            face: None,
        }
    }
}

/// The face head: a small convolutional branch of its own from the input to Front/Back logits
/// through global max and mean pooling. Deciding the face from the whole part, not at the
/// anchor's cell, is what it is for: the heatmaps decide it from one cell's neighbourhood, and
/// held-out Front/Back stayed at 87 % that way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaceConfig {
    /// Widths at strides 2, 4 and 8 of the input.
    pub widths: [usize; 3],
}

impl Default for FaceConfig {
    fn default() -> Self {
        Self {
            widths: [12, 24, 48],
        }
    }
}

/// Parameter prefix shared by every face-head parameter (what face-only training selects).
pub const FACE_PREFIX: &str = "face";

/// One step of the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Op {
    /// 2-D convolution (padding `k/2`), optionally followed by ReLU.
    Conv {
        /// Parameter prefix (`<name>.weight`, `<name>.bias`).
        name: &'static str,
        /// Input channels.
        cin: usize,
        /// Output channels.
        cout: usize,
        /// Kernel size.
        k: usize,
        /// Stride.
        stride: usize,
        /// Apply ReLU after.
        relu: bool,
    },
    /// Remember the current activation in a skip slot.
    Save(usize),
    /// Nearest-neighbour upsampling ×2.
    Up2,
    /// Concatenate a saved activation along channels (current first).
    Cat(usize),
    /// Global max and mean over the spatial dimensions, concatenated: `[N, C, H, W]` →
    /// `[N, 2C]`.
    GlobalPool,
    /// Fully connected layer `[N, cin]` → `[N, cout]`.
    Dense {
        /// Parameter prefix (`<name>.weight` `[cout, cin]`, `<name>.bias`).
        name: &'static str,
        /// Inputs.
        cin: usize,
        /// Outputs.
        cout: usize,
    },
}

impl NetConfig {
    /// The operations, input to output.
    pub fn ops(&self) -> Vec<Op> {
        let [a, b, c] = self.widths;
        let h = self.head;
        let conv = |name, cin, cout, k, stride, relu| Op::Conv {
            name,
            cin,
            cout,
            k,
            stride,
            relu,
        };
        vec![
            conv("e1", IN_CH, a, 3, 2, true),
            conv("e2", a, a, 3, 1, true),
            Op::Save(0),
            conv("e3", a, b, 3, 2, true),
            conv("e4", b, b, 3, 1, true),
            Op::Save(1),
            conv("e5", b, c, 3, 2, true),
            conv("e6", c, c, 3, 1, true),
            conv("e7", c, c, 3, 1, true),
            Op::Up2,
            Op::Cat(1),
            conv("d1", c + b, b, 3, 1, true),
            Op::Up2,
            Op::Cat(0),
            conv("d2", b + a, h, 3, 1, true),
            conv("h1", h, h, 3, 1, true),
            conv("out", h, OUT_CH, 1, 1, false),
        ]
    }

    /// The face head's operations, input to logits (none without a face head).
    pub fn face_ops(&self) -> Vec<Op> {
        let Some(face) = self.face else {
            return Vec::new();
        };
        let [a, b, c] = face.widths;
        let conv = |name, cin, cout, stride| Op::Conv {
            name,
            cin,
            cout,
            k: 3,
            stride,
            relu: true,
        };
        vec![
            conv("face1", IN_CH, a, 2),
            conv("face2", a, b, 2),
            conv("face3", b, b, 1),
            conv("face4", b, c, 2),
            conv("face5", c, c, 1),
            Op::GlobalPool,
            Op::Dense {
                name: "face_fc",
                cin: 2 * c,
                cout: FACE_CH,
            },
        ]
    }
}

/// Fills `vars` with Kaiming-normal weights and zero biases drawn from `seed` (candle's CPU
/// initialisers cannot be seeded, so training would not repeat otherwise): every parameter of
/// the network and, when configured, its face head.
pub fn init_params(
    cfg: &NetConfig,
    vars: &candle_nn::VarMap,
    seed: u64,
    dev: &candle_core::Device,
) -> Result<()> {
    let ops: Vec<Op> = cfg.ops().into_iter().chain(cfg.face_ops()).collect();
    init_ops(&ops, vars, seed, dev)
}

/// Initialises the face head's parameters only, leaving the rest of `vars` as it is: a face
/// head added to a trained anchor network.
pub fn init_face_params(
    cfg: &NetConfig,
    vars: &candle_nn::VarMap,
    seed: u64,
    dev: &candle_core::Device,
) -> Result<()> {
    init_ops(&cfg.face_ops(), vars, seed, dev)
}

fn init_ops(
    ops: &[Op],
    vars: &candle_nn::VarMap,
    seed: u64,
    dev: &candle_core::Device,
) -> Result<()> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut data = vars
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("variables lock poisoned".into()))?;
    for op in ops.iter().cloned() {
        if let Op::Dense { name, cin, cout } = op {
            let std = (1.0 / cin as f64).sqrt() * 0.1;
            let w: Vec<f32> = (0..cout * cin)
                .map(|_| (std * agile_sim::render::standard_normal(&mut rng)) as f32)
                .collect();
            let wt = Tensor::from_vec(w, (cout, cin), dev)?;
            data.insert(
                format!("{name}.weight"),
                candle_core::Var::from_tensor(&wt)?,
            );
            let bt = Tensor::zeros(cout, candle_core::DType::F32, dev)?;
            data.insert(format!("{name}.bias"), candle_core::Var::from_tensor(&bt)?);
        }
        if let Op::Conv {
            name, cin, cout, k, ..
        } = op
        {
            let head = name == "out";
            let fan_in = (cin * k * k) as f64;
            // The output layer starts small, so its biases set the initial prediction.
            let std = (2.0 / fan_in).sqrt() * if head { 0.05 } else { 1.0 };
            let w: Vec<f32> = (0..cout * cin * k * k)
                .map(|_| (std * agile_sim::render::standard_normal(&mut rng)) as f32)
                .collect();
            let wt = Tensor::from_vec(w, (cout, cin, k, k), dev)?;
            data.insert(
                format!("{name}.weight"),
                candle_core::Var::from_tensor(&wt)?,
            );
            // Heatmap logits start at the prior p = 0.01 (as CenterNet does): with p = 0.5 on all
            // 9,600 cells the negative term would swamp the loss and collapse the network.
            let bias: Vec<f32> = (0..cout)
                .map(|c| match (head, c) {
                    (true, 0 | 1) => -4.6,
                    (true, _) => 0.5,
                    _ => 0.0,
                })
                .collect();
            let bt = Tensor::from_vec(bias, cout, dev)?;
            data.insert(format!("{name}.bias"), candle_core::Var::from_tensor(&bt)?);
        }
    }
    Ok(())
}

/// One convolution's parameters.
struct ConvParams {
    weight: Tensor,
    bias: Tensor,
    k: usize,
    stride: usize,
}

/// The parameters of a list of operations, in order: convolutions and dense layers.
fn load_params(ops: &[Op], vb: &VarBuilder) -> Result<Vec<ConvParams>> {
    let mut params = Vec::new();
    for op in ops {
        match *op {
            Op::Conv {
                name,
                cin,
                cout,
                k,
                stride,
                ..
            } => {
                let vb = vb.pp(name);
                params.push(ConvParams {
                    weight: vb.get((cout, cin, k, k), "weight")?,
                    bias: vb.get(cout, "bias")?,
                    k,
                    stride,
                });
            }
            Op::Dense { name, cin, cout } => {
                let vb = vb.pp(name);
                params.push(ConvParams {
                    weight: vb.get((cout, cin), "weight")?,
                    bias: vb.get(cout, "bias")?,
                    k: 1,
                    stride: 1,
                });
            }
            _ => {}
        }
    }
    Ok(params)
}

/// The network with candle parameters.
pub struct AnchorNet {
    cfg: NetConfig,
    convs: Vec<ConvParams>,
    /// The face head's convolutions then its dense layer (empty without a face head).
    face: Vec<ConvParams>,
}

impl AnchorNet {
    /// Creates (or loads, depending on `vb`) the parameters.
    pub fn new(cfg: NetConfig, vb: VarBuilder) -> Result<Self> {
        let convs = load_params(&cfg.ops(), &vb)?;
        let face = load_params(&cfg.face_ops(), &vb)?;
        Ok(Self { cfg, convs, face })
    }

    /// Whether the network has a face head.
    pub fn has_face_head(&self) -> bool {
        !self.face.is_empty()
    }

    /// The face head: `[N, 4, 120, 160]` → `[N, 2]` Front/Back logits; `None` without one.
    pub fn forward_face(&self, x: &Tensor) -> Result<Option<Tensor>> {
        let n = self.cfg.face_ops().len();
        self.run_face_ops(x, 0..n)
    }

    /// The face head's pooled features `[N, 2C]`, what its dense layer sees; `None` without a
    /// face head. Few-shot adaptation computes them once and trains the dense layer on them.
    pub fn face_features(&self, x: &Tensor) -> Result<Option<Tensor>> {
        let n = self.cfg.face_ops().len();
        self.run_face_ops(x, 0..n.saturating_sub(1))
    }

    /// The face head's dense layer on pooled features ([`AnchorNet::face_features`]).
    pub fn face_logits(&self, features: &Tensor) -> Result<Option<Tensor>> {
        let n = self.cfg.face_ops().len();
        self.run_face_ops(features, n.saturating_sub(1)..n)
    }

    fn run_face_ops(&self, x: &Tensor, range: std::ops::Range<usize>) -> Result<Option<Tensor>> {
        if self.face.is_empty() {
            return Ok(None);
        }
        let ops = self.cfg.face_ops();
        walk(&ops, &self.face, x, range).map(Some)
    }

    /// The configuration.
    pub fn config(&self) -> NetConfig {
        self.cfg
    }

    /// Forward pass: `[N, 4, 120, 160]` → `[N, 4, 60, 80]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_ops(x, 0..self.cfg.ops().len())
    }

    /// Index in [`NetConfig::ops`] of the convolution `name`.
    pub fn op_index(&self, name: &str) -> Option<usize> {
        self.cfg
            .ops()
            .iter()
            .position(|op| matches!(op, Op::Conv { name: n, .. } if *n == name))
    }

    /// The columns ([`super::im2col::frozen_cols`]) of a frozen activation `x` for the
    /// convolution at op `conv`, to run the rest with [`AnchorNet::forward_on_cols`]; `None` when
    /// op `conv` is not a convolution.
    pub fn frozen_cols(&self, x: &Tensor, conv: usize) -> Result<Option<Tensor>> {
        match self.cfg.ops().get(conv) {
            Some(Op::Conv { k, stride, .. }) => {
                Ok(Some(super::im2col::frozen_cols(x, *k, *stride)?))
            }
            _ => Ok(None),
        }
    }

    /// Runs the convolution at op `range.start` on `cols` (its input's columns, from
    /// [`AnchorNet::frozen_cols`] of an activation `in_hw` high and wide), then the rest of
    /// `range`: what [`AnchorNet::forward_ops`] computes, without extracting the columns again
    /// or a gradient for them.
    pub fn forward_on_cols(
        &self,
        cols: &Tensor,
        in_hw: (usize, usize),
        range: std::ops::Range<usize>,
    ) -> Result<Tensor> {
        let ops = self.cfg.ops();
        let Some(Op::Conv { relu, .. }) = ops.get(range.start) else {
            return Err(candle_core::Error::Msg(format!(
                "op {} is not a convolution",
                range.start
            )));
        };
        let before = ops[..range.start]
            .iter()
            .filter(|op| matches!(op, Op::Conv { .. }))
            .count();
        let p = self
            .convs
            .get(before)
            .ok_or_else(|| candle_core::Error::Msg("conv list shorter than ops".into()))?;
        let hw = super::im2col::out_hw(in_hw.0, in_hw.1, p.k, p.stride);
        let y = super::im2col::conv2d_on_cols(cols, &p.weight, &p.bias, hw)?;
        let y = if *relu { y.relu()? } else { y };
        self.forward_ops(&y, range.start + 1..range.end)
    }

    /// Runs the operations `range` only, on `x` (the activation before `range.start`): a frozen
    /// backbone runs once and its output feeds a head being trained. A skip saved before the
    /// range cannot be used inside it (an error).
    pub fn forward_ops(&self, x: &Tensor, range: std::ops::Range<usize>) -> Result<Tensor> {
        walk(&self.cfg.ops(), &self.convs, x, range)
    }
}

/// Runs `ops[range]` on `x`, the activation before `range.start`; `params` holds the parameters
/// of every convolution and dense layer of `ops`, in order. A skip saved before the range cannot
/// be used inside it (an error).
fn walk(
    ops: &[Op],
    params: &[ConvParams],
    x: &Tensor,
    range: std::ops::Range<usize>,
) -> Result<Tensor> {
    let has_params = |op: &&Op| matches!(op, Op::Conv { .. } | Op::Dense { .. });
    let before = ops
        .get(..range.start)
        .map_or(0, |o| o.iter().filter(has_params).count());
    let mut x = x.clone();
    let mut saved: [Option<Tensor>; 2] = [None, None];
    let mut params = params.iter().skip(before);
    let mut next = || {
        params
            .next()
            .ok_or_else(|| candle_core::Error::Msg("parameter list shorter than ops".into()))
    };
    for op in ops.get(range).unwrap_or_default().iter().cloned() {
        x = match op {
            Op::Conv { relu, .. } => {
                let p = next()?;
                let y = super::im2col::conv2d(&x, &p.weight, &p.bias, p.k, p.stride)?;
                if relu {
                    y.relu()?
                } else {
                    y
                }
            }
            Op::Save(s) => {
                saved[s] = Some(x.clone());
                x
            }
            Op::Up2 => {
                let (_, _, h, w) = x.dims4()?;
                x.upsample_nearest2d(h * 2, w * 2)?
            }
            Op::Cat(s) => {
                let skip = saved[s].as_ref().ok_or_else(|| {
                    candle_core::Error::Msg(format!("skip {s} used before saved"))
                })?;
                Tensor::cat(&[&x, skip], 1)?
            }
            Op::GlobalPool => {
                let max = x.flatten_from(2)?.max(2)?;
                let mean = x.mean((2, 3))?;
                Tensor::cat(&[&max, &mean], 1)?
            }
            Op::Dense { .. } => {
                let p = next()?;
                x.matmul(&p.weight.t()?)?.broadcast_add(&p.bias)?
            }
        };
    }
    Ok(x)
}
