//! ONNX export of a trained [`AnchorNet`](super::net::AnchorNet), written from Rust with prost:
//! the same op list the candle forward pass walks, with the parameters as initializers.

use super::net::{NetConfig, Op};
use super::onnx_proto::*;
use agile_vision::anchor::{
    FACE_CH, FACE_OUTPUT_NAME, GRID_H, GRID_W, INPUT_H, INPUT_NAME, INPUT_W, IN_CH, OUTPUT_NAME,
    OUT_CH,
};
use candle_nn::VarMap;

/// ONNX opset the graph uses (Resize with `nearest_mode` needs ≥ 11).
pub const OPSET: i64 = 17;
/// IR version matching opset 17.
pub const IR_VERSION: i64 = 8;

/// Why a model could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A parameter the op list needs is missing from the variables.
    #[error("parameter `{0}` missing from the trained variables")]
    Missing(String),
    /// A tensor could not be read back.
    #[error("reading parameter `{name}`: {source}")]
    Tensor {
        /// Parameter.
        name: String,
        /// candle's error.
        #[source]
        source: candle_core::Error,
    },
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        ints: v.to_vec(),
        r#type: attribute_type::INTS,
        ..Default::default()
    }
}

fn int(name: &str, v: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        i: v,
        r#type: attribute_type::INT,
        ..Default::default()
    }
}

fn string(name: &str, v: &str) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        s: v.as_bytes().to_vec(),
        r#type: attribute_type::STRING,
        ..Default::default()
    }
}

/// A float tensor initializer.
pub fn tensor_f32(name: &str, dims: &[i64], data: &[f32]) -> TensorProto {
    TensorProto {
        dims: dims.to_vec(),
        data_type: data_type::FLOAT,
        name: name.into(),
        raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

/// A float tensor's name and shape (`None`: the dynamic batch dimension).
pub fn value_info(name: &str, dims: &[Option<i64>]) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TypeProtoTensor {
                elem_type: data_type::FLOAT,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            value: Some(match d {
                                Some(v) => dimension::Value::DimValue(*v),
                                None => dimension::Value::DimParam("batch".into()),
                            }),
                        })
                        .collect(),
                }),
            }),
        }),
    }
}

/// One graph node with a single output.
pub fn node(
    op: &str,
    name: String,
    input: Vec<String>,
    output: String,
    attribute: Vec<AttributeProto>,
) -> NodeProto {
    NodeProto {
        input,
        output: vec![output],
        name,
        op_type: op.into(),
        attribute,
        domain: String::new(),
    }
}

/// A parameter read back for export: its dimensions and values.
type Param = (Vec<i64>, Vec<f32>);

/// A convolution (padding `k/2`) from `input` to `output`, with ReLU when `relu`; its parameters,
/// got through `read`, become initializers.
fn conv_nodes(
    read: &dyn Fn(String) -> Result<Param, ExportError>,
    nodes: &mut Vec<NodeProto>,
    inits: &mut Vec<TensorProto>,
    name: &str,
    (k, stride, relu): (usize, usize, bool),
    input: &str,
    output: &str,
) -> Result<(), ExportError> {
    let (wn, bn) = (format!("{name}.weight"), format!("{name}.bias"));
    let ((wd, w), (bd, b)) = (read(wn.clone())?, read(bn.clone())?);
    inits.push(tensor_f32(&wn, &wd, &w));
    inits.push(tensor_f32(&bn, &bd, &b));
    let (k, s, p) = (k as i64, stride as i64, (k / 2) as i64);
    let conv_out = if relu {
        format!("{name}_pre")
    } else {
        output.to_string()
    };
    nodes.push(node(
        "Conv",
        name.to_string(),
        vec![input.to_string(), wn, bn],
        conv_out.clone(),
        vec![
            ints("kernel_shape", &[k, k]),
            ints("strides", &[s, s]),
            ints("pads", &[p, p, p, p]),
            ints("dilations", &[1, 1]),
            int("group", 1),
        ],
    ));
    if relu {
        nodes.push(node(
            "Relu",
            format!("{name}_relu"),
            vec![conv_out],
            output.to_string(),
            vec![],
        ));
    }
    Ok(())
}

/// The graph being built: its nodes and initializers, and where parameters are read from.
struct Graph<'a> {
    read: &'a dyn Fn(String) -> Result<Param, ExportError>,
    nodes: &'a mut Vec<NodeProto>,
    inits: &'a mut Vec<TensorProto>,
}

impl Graph<'_> {
    /// The nodes of one op list, from graph value `input` to `output`; the values between are
    /// named `{prefix}{i}` after the op that makes them.
    fn ops(
        &mut self,
        ops: Vec<Op>,
        input: &str,
        output: &str,
        prefix: &str,
    ) -> Result<(), ExportError> {
        let mut cur = input.to_string();
        let mut saved: [String; 2] = [String::new(), String::new()];
        let last = ops.len().saturating_sub(1);
        for (i, op) in ops.into_iter().enumerate() {
            let out = if i == last {
                output.to_string()
            } else {
                format!("{prefix}{i}")
            };
            match op {
                Op::Conv {
                    name,
                    k,
                    stride,
                    relu,
                    ..
                } => conv_nodes(
                    self.read,
                    self.nodes,
                    self.inits,
                    name,
                    (k, stride, relu),
                    &cur,
                    &out,
                )?,
                Op::Save(s) => {
                    saved[s] = cur.clone();
                    continue;
                }
                Op::Up2 => self.nodes.push(node(
                    "Resize",
                    format!("{prefix}up{i}"),
                    // Resize(X, roi, scales): roi unused, named empty.
                    vec![cur.clone(), String::new(), "up_scales".into()],
                    out.clone(),
                    vec![
                        string("mode", "nearest"),
                        string("coordinate_transformation_mode", "asymmetric"),
                        string("nearest_mode", "floor"),
                    ],
                )),
                Op::Cat(s) => self.nodes.push(node(
                    "Concat",
                    format!("{prefix}cat{i}"),
                    vec![cur.clone(), saved[s].clone()],
                    out.clone(),
                    vec![int("axis", 1)],
                )),
                Op::GlobalPool => {
                    let (max, mean, cat) = (
                        format!("{out}_max"),
                        format!("{out}_mean"),
                        format!("{out}_cat"),
                    );
                    self.nodes.push(node(
                        "GlobalMaxPool",
                        max.clone(),
                        vec![cur.clone()],
                        max.clone(),
                        vec![],
                    ));
                    self.nodes.push(node(
                        "GlobalAveragePool",
                        mean.clone(),
                        vec![cur.clone()],
                        mean.clone(),
                        vec![],
                    ));
                    self.nodes.push(node(
                        "Concat",
                        cat.clone(),
                        vec![max, mean],
                        cat.clone(),
                        vec![int("axis", 1)],
                    ));
                    self.nodes.push(node(
                        "Flatten",
                        out.clone(),
                        vec![cat],
                        out.clone(),
                        vec![int("axis", 1)],
                    ));
                }
                Op::Dense { name, .. } => {
                    let (wn, bn) = (format!("{name}.weight"), format!("{name}.bias"));
                    let ((wd, w), (bd, b)) = ((self.read)(wn.clone())?, (self.read)(bn.clone())?);
                    self.inits.push(tensor_f32(&wn, &wd, &w));
                    self.inits.push(tensor_f32(&bn, &bd, &b));
                    self.nodes.push(node(
                        "Gemm",
                        name.to_string(),
                        vec![cur.clone(), wn, bn],
                        out.clone(),
                        vec![int("transB", 1)],
                    ));
                }
            }
            cur = out;
        }
        Ok(())
    }
}

/// Builds the ONNX model for `cfg` with the parameters in `vars`; `metadata` goes into the
/// model's `metadata_props` after `agile.net` (the network description import needs). A key is
/// set once: a later pair with the same key replaces the earlier value (ONNX refuses duplicate
/// keys), so passing `agile.net` again changes nothing but its value.
pub fn export(
    cfg: &NetConfig,
    vars: &VarMap,
    metadata: &[(&str, String)],
) -> Result<ModelProto, ExportError> {
    let data = vars
        .data()
        .lock()
        .map_err(|_| ExportError::Missing("variables lock poisoned".into()))?;
    let read = |name: String| -> Result<(Vec<i64>, Vec<f32>), ExportError> {
        let var = data
            .get(&name)
            .ok_or_else(|| ExportError::Missing(name.clone()))?;
        let t = var.as_tensor();
        let dims = t.dims().iter().map(|&d| d as i64).collect();
        let v = t
            .flatten_all()
            .and_then(|f| f.to_vec1::<f32>())
            .map_err(|source| ExportError::Tensor {
                name: name.clone(),
                source,
            })?;
        Ok((dims, v))
    };
    let mut nodes = Vec::new();
    let mut inits = vec![tensor_f32("up_scales", &[4], &[1.0, 1.0, 2.0, 2.0])];
    let mut graph = Graph {
        read: &read,
        nodes: &mut nodes,
        inits: &mut inits,
    };
    graph.ops(cfg.ops(), INPUT_NAME, OUTPUT_NAME, "t")?;
    let mut outputs = vec![value_info(
        OUTPUT_NAME,
        &[
            None,
            Some(OUT_CH as i64),
            Some(GRID_H as i64),
            Some(GRID_W as i64),
        ],
    )];
    let face_ops = cfg.face_ops();
    if !face_ops.is_empty() {
        graph.ops(face_ops, INPUT_NAME, FACE_OUTPUT_NAME, "face_t")?;
        outputs.push(value_info(FACE_OUTPUT_NAME, &[None, Some(FACE_CH as i64)]));
    }
    Ok(ModelProto {
        ir_version: IR_VERSION,
        producer_name: "agile-station".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: "vla.agile".into(),
        model_version: 1,
        doc_string: "Agile-VLA anchor model: Front/Back + anchor heatmaps with in-cell offsets \
                     (and Front/Back logits from a face head when it has one)"
            .into(),
        graph: Some(GraphProto {
            node: nodes,
            name: "anchor_net".into(),
            initializer: inits,
            doc_string: String::new(),
            input: vec![value_info(
                INPUT_NAME,
                &[
                    None,
                    Some(IN_CH as i64),
                    Some(INPUT_H as i64),
                    Some(INPUT_W as i64),
                ],
            )],
            output: outputs,
        }),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        metadata_props: metadata_props(
            std::iter::once(("agile.net", serde_json::to_string(cfg).unwrap_or_default()))
                .chain(metadata.iter().map(|(k, v)| (*k, v.clone()))),
        ),
    })
}

/// The entries in order of each key's first appearance, each key once with its last value.
fn metadata_props<'a>(
    pairs: impl Iterator<Item = (&'a str, String)>,
) -> Vec<StringStringEntryProto> {
    let mut out: Vec<StringStringEntryProto> = Vec::new();
    for (key, value) in pairs {
        match out.iter_mut().find(|e| e.key == key) {
            Some(e) => e.value = value,
            None => out.push(StringStringEntryProto {
                key: key.into(),
                value,
            }),
        }
    }
    out
}

/// Exports a freshly initialised (untrained) network: interface tests and deployment checks use
/// it where a model's numbers do not matter.
pub fn export_initialized(cfg: &NetConfig, seed: u64) -> Result<ModelProto, ExportError> {
    let vars = VarMap::new();
    super::net::init_params(cfg, &vars, seed, &candle_core::Device::Cpu).map_err(|source| {
        ExportError::Tensor {
            name: "<init>".into(),
            source,
        }
    })?;
    export(
        cfg,
        &vars,
        &[("agile.version", format!("untrained-{seed}"))],
    )
}
