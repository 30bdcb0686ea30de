//! The anchor model's interface as a manifest declares it: the tensor specs a model must have
//! and the check the registry and the deployer run before they accept one.

use agile_shared::manifest::{DType, ModelManifest, TensorSpec};

/// The anchor model's interface: one `[-1, 4, 120, 160]` f32 input, one `[-1, 4, 60, 80]` f32
/// output (see [`crate::anchor`]).
pub fn anchor_contract() -> (TensorSpec, TensorSpec) {
    use crate::anchor::{GRID_H, GRID_W, INPUT_H, INPUT_NAME, INPUT_W, IN_CH, OUTPUT_NAME, OUT_CH};
    (
        TensorSpec {
            name: INPUT_NAME.into(),
            shape: vec![-1, IN_CH as i64, INPUT_H as i64, INPUT_W as i64],
            dtype: DType::F32,
        },
        TensorSpec {
            name: OUTPUT_NAME.into(),
            shape: vec![-1, OUT_CH as i64, GRID_H as i64, GRID_W as i64],
            dtype: DType::F32,
        },
    )
}

/// The face head's output, the optional second output of an anchor model: `[-1, 2]` f32
/// Front/Back logits.
pub fn face_contract() -> TensorSpec {
    use crate::anchor::{FACE_CH, FACE_OUTPUT_NAME};
    TensorSpec {
        name: FACE_OUTPUT_NAME.into(),
        shape: vec![-1, FACE_CH as i64],
        dtype: DType::F32,
    }
}

/// The anchor contract as a check on a manifest (the registry and the deployer refuse models
/// that fail it).
pub trait CheckAnchorContract {
    /// Checks that the manifest declares the anchor interface ([`anchor_contract`], optionally
    /// followed by the face head's output, [`face_contract`]); the error names what differs.
    fn check_anchor_contract(&self) -> Result<(), String>;
}

impl CheckAnchorContract for ModelManifest {
    fn check_anchor_contract(&self) -> Result<(), String> {
        let (want_in, want_out) = anchor_contract();
        let face = face_contract();
        let spec = |t: &TensorSpec| format!("`{}` {:?} {:?}", t.name, t.shape, t.dtype);
        match self.inputs.as_slice() {
            [one] if *one == want_in => {}
            [one] => return Err(format!("input {}, expected {}", spec(one), spec(&want_in))),
            many => {
                return Err(format!(
                    "{} inputs declared, expected one named `{}`",
                    many.len(),
                    want_in.name
                ))
            }
        }
        match self.outputs.as_slice() {
            [maps] | [maps, _] if *maps != want_out => Err(format!(
                "output {}, expected {}",
                spec(maps),
                spec(&want_out)
            )),
            [_] => Ok(()),
            [_, f] if *f == face => Ok(()),
            [_, f] => Err(format!(
                "second output {}, expected the face head's {}",
                spec(f),
                spec(&face)
            )),
            many => Err(format!(
                "{} outputs declared, expected `{}` and optionally `{}`",
                many.len(),
                want_out.name,
                face.name
            )),
        }
    }
}
