//! Reads an exported anchor model back into candle variables: training continues from it, and
//! few-shot adaptation starts from a registry model.

use super::net::{NetConfig, Op};
use super::onnx_proto::{data_type, ModelProto};
use candle_core::{Device, Tensor, Var};
use candle_nn::VarMap;
use prost::Message;

/// Why a model file could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// Not a protobuf ModelProto.
    #[error("not an ONNX model: {0}")]
    Decode(#[from] prost::DecodeError),
    /// No graph inside.
    #[error("the model has no graph")]
    NoGraph,
    /// The network description is missing or unreadable.
    #[error("metadata `agile.net` missing or invalid: {0}")]
    NetConfig(String),
    /// A parameter the network needs is absent or malformed.
    #[error("parameter `{name}`: {problem}")]
    Param {
        /// Parameter.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// candle refused a tensor.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// The face memory the model carries is unreadable.
    #[error(transparent)]
    FaceMemory(#[from] agile_vision::face_memory::FaceMemoryError),
}

/// An imported model.
pub struct Imported {
    /// Network description.
    pub net: NetConfig,
    /// Parameters.
    pub vars: VarMap,
    /// The `agile.version` metadata, if present.
    pub version: Option<String>,
    /// The shots' face memory, when few-shot adaptation left one in the model.
    pub face_memory: Option<agile_vision::face_memory::FaceMemory>,
}

/// Decodes an ONNX file written by our exporter into its network description and variables.
pub fn import(bytes: &[u8], dev: &Device) -> Result<Imported, ImportError> {
    let model = ModelProto::decode(bytes)?;
    let graph = model.graph.as_ref().ok_or(ImportError::NoGraph)?;
    let net: NetConfig = model
        .metadata_props
        .iter()
        .find(|p| p.key == "agile.net")
        .ok_or_else(|| ImportError::NetConfig("absent".into()))
        .and_then(|p| {
            serde_json::from_str(&p.value).map_err(|e| ImportError::NetConfig(e.to_string()))
        })?;
    let vars = VarMap::new();
    {
        let mut data = vars
            .data()
            .lock()
            .map_err(|_| ImportError::NetConfig("variables lock poisoned".into()))?;
        for op in net.ops().into_iter().chain(net.face_ops()) {
            let (name, weight_dims) = match op {
                Op::Conv {
                    name, cin, cout, k, ..
                } => (name, vec![cout, cin, k, k]),
                Op::Dense { name, cin, cout } => (name, vec![cout, cin]),
                _ => continue,
            };
            let cout = weight_dims[0];
            for (suffix, dims) in [("weight", weight_dims), ("bias", vec![cout])] {
                let pname = format!("{name}.{suffix}");
                let t = graph
                    .initializer
                    .iter()
                    .find(|t| t.name == pname)
                    .ok_or_else(|| ImportError::Param {
                        name: pname.clone(),
                        problem: "missing".into(),
                    })?;
                let got: Vec<usize> = t.dims.iter().map(|&d| d.max(0) as usize).collect();
                if t.data_type != data_type::FLOAT
                    || got != dims
                    || t.raw_data.len() != dims.iter().product::<usize>() * 4
                {
                    return Err(ImportError::Param {
                        name: pname,
                        problem: format!(
                            "expected f32 {dims:?}, found type {} dims {got:?}",
                            t.data_type
                        ),
                    });
                }
                let v: Vec<f32> = t
                    .raw_data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                let tensor = Tensor::from_vec(v, dims.as_slice(), dev)?;
                data.insert(pname, Var::from_tensor(&tensor)?);
            }
        }
    }
    let version = model
        .metadata_props
        .iter()
        .find(|p| p.key == "agile.version")
        .map(|p| p.value.clone());
    let face_memory = agile_vision::face_memory::carried(&model)?;
    Ok(Imported {
        net,
        vars,
        version,
        face_memory,
    })
}
