//! A model's reading of a frame, proposed to the person labeling it: the face and anchor the
//! network gives (its face head and heatmaps, as imported into candle — the graph ONNX Runtime
//! runs on the edge, without the edge's depth refinements of the anchor), with its confidence.

use super::settings::AdaptError;
use crate::model::dataset::Sample;
use crate::model::import::import;
use crate::model::net::AnchorNet;
use crate::model::train::predict;
use agile_shared::Face;
use agile_sim::render::{DepthImage, RgbImage};
use agile_vision::anchor::{self, DecodedAnchor};
use candle_core::{DType, Device};
use candle_nn::VarBuilder;

/// A loaded model that proposes labels.
pub struct Proposer {
    net: AnchorNet,
    dev: Device,
}

/// Why a frame got no proposal.
#[derive(Debug, thiserror::Error)]
pub enum ProposeError {
    /// The frame is not one the model reads.
    #[error("the frame: {0}")]
    Frame(#[from] anchor::PreprocessError),
    /// The network failed.
    #[error(transparent)]
    Model(#[from] AdaptError),
}

impl Proposer {
    /// Loads the ONNX model `onnx` (bytes of an `.onnx` file this project exported).
    pub fn new(onnx: &[u8]) -> Result<Self, AdaptError> {
        let dev = Device::Cpu;
        let m = import(onnx, &dev)?;
        let net = AnchorNet::new(m.net, VarBuilder::from_varmap(&m.vars, DType::F32, &dev))?;
        Ok(Self { net, dev })
    }

    /// The model's face and anchor on a colour + depth frame (`depth_unit_m` per depth unit).
    pub fn propose(
        &self,
        color: &RgbImage,
        depth: &DepthImage,
        depth_unit_m: f64,
    ) -> Result<DecodedAnchor, ProposeError> {
        let input = anchor::preprocess(
            &color.data,
            &depth.data,
            color.width as usize,
            color.height as usize,
            depth_unit_m,
        )?;
        // Only the input is read when predicting; the rest is a training target.
        let sample = Sample {
            input,
            class: Face::Front,
            anchor_px: [0.0, 0.0],
            cell: (0, 0),
            offset: (0.0, 0.0),
            part: 0,
        };
        let mut out = predict(&self.net, &[&sample], &self.dev).map_err(AdaptError::from)?;
        out.pop()
            .ok_or_else(|| ProposeError::Model(AdaptError::NoSamples))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_model_proposes_the_rendered_parts_face_and_anchor() {
        let onnx = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/anchor-base.onnx"
        ))
        .unwrap();
        let p = Proposer::new(&onnx).unwrap();
        let parts = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED).unwrap();
        let r = agile_sim::scene::cell_renderer();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(4);
        let (mut right, mut near) = (0, 0);
        for (k, part) in parts
            .iter()
            .filter(|p| p.split == agile_sim::catalog::Split::HeldOut)
            .take(6)
            .enumerate()
        {
            let face = if k % 2 == 0 { Face::Front } else { Face::Back };
            let pose = agile_sim::scene::random_pose(&mut rng, Some(face));
            let f = r.render(
                &part.part,
                &pose,
                &agile_sim::render::Look::default(),
                &mut rng,
            );
            let got = p
                .propose(&f.color, &f.depth, r.camera().intrinsics.depth_unit_m)
                .unwrap();
            right += usize::from(got.class == f.truth.face);
            let d = (got.anchor_px[0] - f.truth.anchor_px[0])
                .hypot(got.anchor_px[1] - f.truth.anchor_px[1]);
            near += usize::from(d < 8.0);
            assert!((0.0..=1.0).contains(&got.confidence));
        }
        assert!(
            right >= 5 && near >= 4,
            "face right {right}/6, anchor within 8 px {near}/6"
        );
    }
}
