//! The anchor model as an ONNX Runtime session: loading with checks, one-image inference (with
//! the face head asked again on mirrored views), a self-test.

use super::provider;
use super::runtime::{self, RuntimeError};
use agile_shared::config::ExecutionProvider;
use agile_vision::anchor::{
    self, FACE_CH, FACE_OUTPUT_NAME, GRID_H, GRID_W, INPUT_H, INPUT_NAME, INPUT_W, IN_CH,
    OUTPUT_NAME, OUT_CH,
};
use agile_vision::face_memory::{carried, FaceMemory, FaceMemoryError};
use agile_vision::onnx_proto::{decode, encode, keep_outputs};
use ort::session::{HasSelectedOutputs, OutputSelector, RunOptions, Session};
use ort::value::Tensor;

/// Why a model cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// ONNX Runtime is not available.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The file could not be read.
    #[error("reading model {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// ONNX Runtime refused the bytes (corrupt, not ONNX, unsupported op).
    #[error("ONNX Runtime refused the model: {0}")]
    Load(String),
    /// The graph's inputs or outputs are not the anchor contract.
    #[error("model interface mismatch: {0}")]
    Interface(String),
    /// Inference failed.
    #[error("inference failed: {0}")]
    Run(String),
    /// The input has the wrong length.
    #[error("input has {got} values, expected {expected} ({IN_CH}×{INPUT_H}×{INPUT_W})")]
    InputLength {
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// The input contains NaN or infinity.
    #[error("input tensor contains non-finite values")]
    NonFiniteInput,
    /// The model produced NaN or infinity.
    #[error("model output contains non-finite values")]
    NonFiniteOutput,
    /// The face memory in the model's metadata is not readable.
    #[error(transparent)]
    FaceMemory(#[from] FaceMemoryError),
}

pub use agile_shared::config::MAX_FACE_VIEWS;

pub use super::provider::SessionSettings;

/// A loaded, interface-checked anchor model.
pub struct AnchorModel {
    /// (Boxed, as the face head's: a model travels by value through deployment's results.)
    session: Box<Session>,
    /// How the mirrored views run the face head, for a model that has one.
    face: Option<FaceRunner>,
    /// The face memory few-shot adaptation wrote into the model, if it did (boxed: a model
    /// travels by value through deployment's results).
    memory: Option<Box<FaceMemory>>,
    /// The execution provider the sessions run on (after any fallback).
    runs_on: ExecutionProvider,
}

/// How the face head runs alone on a mirrored view.
enum FaceRunner {
    /// A second session on the graph pruned to `face_logits`: the head's own branch, a fraction
    /// of the network's compute (ONNX Runtime runs every node of a graph whatever is fetched).
    /// (Boxed: a session is large, and a model travels by value through deployment's results.)
    Pruned(Box<Session>),
    /// The whole graph, fetching `face_logits` only: where the pruned graph did not load or did
    /// not reproduce the whole graph's logits.
    Whole(RunOptions<HasSelectedOutputs>),
}

/// One image's model output.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOutput {
    /// `anchor_maps`, `[4, 60, 80]` flattened.
    pub maps: Vec<f32>,
    /// `face_logits` (Front, Back), from a model with a face head.
    pub face_logits: Option<[f32; FACE_CH]>,
}

fn load_err(e: impl std::fmt::Display) -> ModelError {
    ModelError::Load(e.to_string())
}

impl AnchorModel {
    /// Loads a model file.
    pub fn load(path: &std::path::Path, settings: SessionSettings) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes, settings)
    }

    /// Loads a model from bytes (a deployment payload) and checks its interface.
    pub fn from_bytes(bytes: &[u8], settings: SessionSettings) -> Result<Self, ModelError> {
        let env = runtime::environment()?;
        let built = provider::build(env, bytes, &settings)?;
        for why in &built.fell_back {
            tracing::warn!("execution provider fallback: {why}");
        }
        let runs_on = built.runs_on;
        if !built.fell_back.is_empty() || runs_on != ExecutionProvider::Cpu {
            tracing::info!(
                "anchor model runs on {} (asked for {})",
                provider::config_name(runs_on),
                provider::config_name(settings.provider)
            );
        }
        let mut session = built.session;
        // The face head's session goes straight to the provider the whole graph runs on.
        let on = SessionSettings {
            provider: runs_on,
            ..settings
        };
        let face = if check_interface(&session)? {
            Some(face_runner(env, &mut session, bytes, &on)?)
        } else {
            None
        };
        let memory = face_memory(bytes)?.map(Box::new);
        Ok(Self {
            session: Box::new(session),
            face,
            memory,
            runs_on,
        })
    }

    /// The execution provider this model runs on: the one configured, or what it fell back to.
    pub fn runs_on(&self) -> ExecutionProvider {
        self.runs_on
    }

    /// The face memory of the shots the model was adapted on, when adaptation kept one
    /// (`agile_vision::face_memory`).
    pub fn face_memory(&self) -> Option<&FaceMemory> {
        self.memory.as_deref()
    }

    /// Whether the model decides Front/Back with a face head.
    pub fn has_face_head(&self) -> bool {
        self.face.is_some()
    }

    /// Whether the mirrored views run on the pruned face head (rather than the whole graph).
    pub fn face_head_pruned(&self) -> bool {
        matches!(self.face, Some(FaceRunner::Pruned(_)))
    }

    /// Runs one image (`[4, 120, 160]` flattened).
    pub fn run(&mut self, input: &[f32]) -> Result<ModelOutput, ModelError> {
        let tensor = input_tensor(input)?;
        let outputs = self
            .session
            .run(ort::inputs![INPUT_NAME => tensor])
            .map_err(|e| ModelError::Run(e.to_string()))?;
        let (_, data) = outputs[OUTPUT_NAME]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::Run(e.to_string()))?;
        if data.len() != OUT_CH * GRID_H * GRID_W {
            return Err(ModelError::Interface(format!(
                "output has {} values, expected {}",
                data.len(),
                OUT_CH * GRID_H * GRID_W
            )));
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFiniteOutput);
        }
        let maps = data.to_vec();
        let face_logits = if self.face.is_some() {
            Some(face_values(&outputs)?)
        } else {
            None
        };
        Ok(ModelOutput { maps, face_logits })
    }

    /// The face head's logits alone for one image; `None` for a model without the head.
    fn run_face(&mut self, input: &[f32]) -> Result<Option<[f32; FACE_CH]>, ModelError> {
        let tensor = input_tensor(input)?;
        let outputs = match &mut self.face {
            None => return Ok(None),
            Some(FaceRunner::Pruned(face)) => face.run(ort::inputs![INPUT_NAME => tensor]),
            Some(FaceRunner::Whole(options)) => self
                .session
                .run_with_options(ort::inputs![INPUT_NAME => tensor], options),
        }
        .map_err(|e| ModelError::Run(e.to_string()))?;
        face_values(&outputs).map(Some)
    }

    /// Runs one image, and for a model with a face head asks the head again on the image's
    /// mirrors, averaging the logits: `views` is 1 (the image alone), 2 (and its half turn) up to
    /// 4 (and both single mirrors). The maps are the image's own. Which face is up does not
    /// change under a mirror of the overhead view, and the head was trained on mirrored frames,
    /// so the views are a small ensemble for the price of `views` inferences.
    pub fn run_views(&mut self, input: &[f32], views: usize) -> Result<ModelOutput, ModelError> {
        /// Asked in this order: the half turn first, as it moves every pixel.
        const MIRRORS: [(bool, bool); 3] = [(true, true), (true, false), (false, true)];
        let mut out = self.run(input)?;
        let extra = views.clamp(1, MAX_FACE_VIEWS) - 1;
        if let (Some(sum), true) = (out.face_logits.as_mut(), extra > 0) {
            for &(fx, fy) in &MIRRORS[..extra] {
                let view = anchor::mirror_input(input, fx, fy);
                if let Some(l) = self.run_face(&view)? {
                    sum.iter_mut().zip(l).for_each(|(s, l)| *s += l);
                }
            }
            let n = (extra + 1) as f32;
            sum.iter_mut().for_each(|s| *s /= n);
        }
        Ok(out)
    }

    /// Runs a neutral input (grey image on a flat table) and requires finite output: the check a
    /// deployment does before swapping a model in.
    pub fn self_test(&mut self) -> Result<(), ModelError> {
        let input = vec![0f32; IN_CH * INPUT_H * INPUT_W];
        self.run(&input).map(|_| ())
    }
}

fn new_session(
    env: &ort::environment::Environment,
    bytes: &[u8],
    settings: &SessionSettings,
) -> Result<Session, ModelError> {
    Ok(provider::build(env, bytes, settings)?.session)
}

/// The face head alone as a second session, checked on two probe images against the whole
/// graph's logits; the whole graph (fetching the logits only) where that fails.
/// The face memory in the model's `metadata_props`, if any; a model ONNX Runtime loaded but
/// whose protobuf this crate cannot read has none (the runtime's reader is the authority).
fn face_memory(bytes: &[u8]) -> Result<Option<FaceMemory>, ModelError> {
    let Ok(model) = decode(bytes) else {
        return Ok(None);
    };
    Ok(carried(&model)?)
}

fn face_runner(
    env: &ort::environment::Environment,
    whole: &mut Session,
    bytes: &[u8],
    settings: &SessionSettings,
) -> Result<FaceRunner, ModelError> {
    let pruned = decode(bytes)
        .map_err(|e| e.to_string())
        .and_then(|m| {
            keep_outputs(&m, &[FACE_OUTPUT_NAME])
                .ok_or_else(|| "no face_logits output to keep".to_string())
        })
        .and_then(|m| new_session(env, &encode(&m), settings).map_err(|e| e.to_string()));
    let mut face = match pruned {
        Ok(face) => face,
        Err(e) => {
            tracing::warn!("face head not separable ({e}); mirrored views run the whole graph");
            return whole_graph_runner();
        }
    };
    let n = IN_CH * INPUT_H * INPUT_W;
    // A blank frame and a ramp: two unlike inputs, so a pruned graph that computes something
    // else shows it.
    let probes = [
        vec![0f32; n],
        (0..n).map(|i| (i % 97) as f32 / 24.0 - 2.0).collect(),
    ];
    for probe in &probes {
        let run = |s: &mut Session| -> Result<[f32; FACE_CH], ModelError> {
            let outputs = s
                .run(ort::inputs![INPUT_NAME => input_tensor(probe)?])
                .map_err(|e| ModelError::Run(e.to_string()))?;
            face_values(&outputs)
        };
        // A whole graph that fails on a probe is the self-test's to report, not loading's.
        let Ok(w) = run(whole) else {
            return whole_graph_runner();
        };
        let p = run(&mut face);
        let same = p.is_ok_and(|p| {
            w.iter()
                .zip(p)
                .all(|(a, b)| (a - b).abs() <= 1e-5 * (1.0 + a.abs()))
        });
        if !same {
            tracing::warn!("the pruned face head disagrees with the whole graph; mirrored views run the whole graph");
            return whole_graph_runner();
        }
    }
    Ok(FaceRunner::Pruned(Box::new(face)))
}

/// The face head run as part of the whole graph, fetching its logits only.
fn whole_graph_runner() -> Result<FaceRunner, ModelError> {
    let options = RunOptions::new()
        .map_err(load_err)?
        .with_outputs(OutputSelector::no_default().with(FACE_OUTPUT_NAME));
    Ok(FaceRunner::Whole(options))
}

/// One image as the model's input tensor, checked for length and finiteness.
fn input_tensor(input: &[f32]) -> Result<Tensor<f32>, ModelError> {
    let expected = IN_CH * INPUT_H * INPUT_W;
    if input.len() != expected {
        return Err(ModelError::InputLength {
            got: input.len(),
            expected,
        });
    }
    if input.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFiniteInput);
    }
    let shape = [1i64, IN_CH as i64, INPUT_H as i64, INPUT_W as i64];
    Tensor::from_array((shape, input.to_vec())).map_err(|e| ModelError::Run(e.to_string()))
}

/// The `face_logits` of a run, checked for count and finiteness.
fn face_values(outputs: &ort::session::SessionOutputs) -> Result<[f32; FACE_CH], ModelError> {
    let (_, f) = outputs[FACE_OUTPUT_NAME]
        .try_extract_tensor::<f32>()
        .map_err(|e| ModelError::Run(e.to_string()))?;
    let f: [f32; FACE_CH] = f.try_into().map_err(|_| {
        ModelError::Interface(format!(
            "{FACE_OUTPUT_NAME} has {} values, expected {FACE_CH}",
            f.len()
        ))
    })?;
    if f.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFiniteOutput);
    }
    Ok(f)
}

/// Checks the graph against the anchor contract; returns whether it has the face head's output
/// as well.
fn check_interface(session: &Session) -> Result<bool, ModelError> {
    let want_in = [-1i64, IN_CH as i64, INPUT_H as i64, INPUT_W as i64];
    let want_out = [-1i64, OUT_CH as i64, GRID_H as i64, GRID_W as i64];
    let want_face = [-1i64, FACE_CH as i64];
    let names = |outlets: &[ort::value::Outlet]| -> Vec<String> {
        outlets.iter().map(|o| o.name().to_string()).collect()
    };
    let inputs = session.inputs();
    if inputs.len() != 1 || inputs[0].name() != INPUT_NAME {
        return Err(ModelError::Interface(format!(
            "expected one input named `{INPUT_NAME}`, found {:?}",
            names(inputs)
        )));
    }
    check_outlet("input", &inputs[0], &want_in)?;
    let outputs = session.outputs();
    let face = match outputs {
        [maps] if maps.name() == OUTPUT_NAME => None,
        [maps, face] if maps.name() == OUTPUT_NAME && face.name() == FACE_OUTPUT_NAME => Some(face),
        _ => {
            return Err(ModelError::Interface(format!(
            "expected one output named `{OUTPUT_NAME}`, or it and `{FACE_OUTPUT_NAME}`, found {:?}",
            names(outputs)
        )))
        }
    };
    check_outlet("output", &outputs[0], &want_out)?;
    if let Some(face) = face {
        check_outlet("output", face, &want_face)?;
    }
    Ok(face.is_some())
}

/// Checks one input or output: f32, and `want`'s shape (the batch dimension may be dynamic or 1).
fn check_outlet(what: &str, outlet: &ort::value::Outlet, want: &[i64]) -> Result<(), ModelError> {
    let name = outlet.name();
    let dtype = outlet.dtype();
    if dtype.tensor_type() != Some(ort::value::TensorElementType::Float32) {
        return Err(ModelError::Interface(format!(
            "{what} `{name}` is {dtype:?}, expected f32"
        )));
    }
    let shape: Vec<i64> = dtype
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
        .unwrap_or_default();
    let ok =
        shape.len() == want.len() && shape[1..] == want[1..] && (shape[0] == -1 || shape[0] == 1);
    if !ok {
        return Err(ModelError::Interface(format!(
            "{what} `{name}` has shape {shape:?}, expected {want:?}"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code may panic

    use super::*;

    /// The shipped model (it has a face head).
    fn shipped() -> AnchorModel {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx");
        AnchorModel::load(&path, SessionSettings::default()).unwrap()
    }

    #[test]
    fn the_whole_graph_fallback_gives_the_pruned_heads_views() {
        let mut m = shipped();
        assert!(m.face_head_pruned());
        let n = IN_CH * INPUT_H * INPUT_W;
        // Not symmetric, so every mirror is another input.
        let image: Vec<f32> = (0..n)
            .map(|i| ((i * 7919) % 1000) as f32 / 400.0 - 1.2)
            .collect();
        let pruned = m.run_views(&image, MAX_FACE_VIEWS).unwrap();
        m.face = Some(whole_graph_runner().unwrap());
        assert!(!m.face_head_pruned());
        let whole = m.run_views(&image, MAX_FACE_VIEWS).unwrap();
        assert_eq!(whole.maps, pruned.maps);
        let (w, p) = (whole.face_logits.unwrap(), pruned.face_logits.unwrap());
        for (a, b) in w.iter().zip(p) {
            assert!(
                (a - b).abs() <= 1e-5 * (1.0 + a.abs()),
                "{w:?} against {p:?}"
            );
        }
        // And the views do change the logits: the mirrors were run, not skipped.
        let alone = m.run(&image).unwrap().face_logits.unwrap();
        assert_ne!(alone, w);
    }
}
