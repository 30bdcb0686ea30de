//! Perception: RGB-D frame → anchor model (ONNX Runtime) → decoded anchor → geometry.
//!
//! A frame with no part, or a detection below the confidence threshold, gives "no anchor", never
//! a guess.

mod colour_edge;
pub mod geometry;
pub mod model;
pub mod provider;
pub mod runtime;

pub use model::{AnchorModel, ModelError, ModelOutput, SessionSettings, MAX_FACE_VIEWS};

pub use agile_shared::config::FrontAnchor;
use agile_shared::wire::AnchorDetection;
use agile_shared::Face;
use agile_vision::anchor::{self, DecodedAnchor, PreprocessError};
use agile_vision::camera::MountedCamera;
use std::time::Instant;

/// Why a frame could not be perceived.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// The frame is malformed.
    #[error("bad frame: {0}")]
    Frame(#[from] PreprocessError),
    /// The model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The output could not be decoded.
    #[error("decoding model output: {0}")]
    Decode(#[from] anchor::DecodeError),
}

/// What one frame gave.
#[derive(Debug, Clone)]
pub struct Perceived {
    /// The detection, or `None` ("no anchor").
    pub detection: Option<AnchorDetection>,
    /// What anchoring needs (world frame), with the detection.
    pub observation: Option<crate::anchoring::AnchorObservation>,
    /// The model's strongest anchor before thresholding and geometry checks.
    pub raw: DecodedAnchor,
    /// Why there is no detection, when there is none.
    pub rejected: Option<&'static str>,
    /// Inference time (µs) over every view, preprocessing excluded.
    pub t_inf_us: u64,
    /// The face the model's face memory read, when it decided one (the detection's class then
    /// is this, whatever `raw` says).
    pub memory_face: Option<Face>,
}

/// The perception stage of the edge.
pub struct Perception {
    model: AnchorModel,
    camera: MountedCamera,
    min_confidence: f64,
    rim_anchor: geometry::RimAnchor,
    front_anchor: FrontAnchor,
    outline_colour: bool,
    face_views: usize,
    face_memory: bool,
}

impl Perception {
    /// Wraps a loaded model for a calibrated camera.
    pub fn new(model: AnchorModel, camera: MountedCamera, min_confidence: f64) -> Self {
        Self {
            model,
            camera,
            min_confidence,
            rim_anchor: geometry::RimAnchor::default(),
            front_anchor: FrontAnchor::default(),
            outline_colour: true,
            face_views: 1,
            face_memory: true,
        }
    }

    /// The stage as `[perception]` configures it: threshold, Back anchors and face views.
    pub fn configured(
        model: AnchorModel,
        camera: MountedCamera,
        cfg: &agile_shared::config::PerceptionConfig,
    ) -> Self {
        Self::new(model, camera, cfg.min_confidence)
            .with_rim_anchor(cfg.rim_anchor)
            .with_front_anchor(cfg.front_anchor)
            .with_outline_colour(cfg.outline_colour)
            .with_face_views(cfg.face_views)
            .with_face_memory(cfg.face_memory)
    }

    /// The same stage taking Back anchors from `rim` (the default is the depth outline's).
    pub fn with_rim_anchor(mut self, rim: geometry::RimAnchor) -> Self {
        self.rim_anchor = rim;
        self
    }

    /// The same stage taking Front anchors from `front` (the segmented centroid by default,
    /// `perception.front_anchor`).
    pub fn with_front_anchor(mut self, front: FrontAnchor) -> Self {
        self.front_anchor = front;
        self
    }

    /// The same stage drawing the Back anchor's outline from colour near the depth mask's edge
    /// (`true`, the default) or from depth alone (`perception.outline_colour`).
    pub fn with_outline_colour(mut self, colour: bool) -> Self {
        self.outline_colour = colour;
        self
    }

    /// The same stage deciding Front/Back on `views` mirrored views of each frame
    /// (`AnchorModel::run_views`; 1 is the frame alone).
    pub fn with_face_views(mut self, views: usize) -> Self {
        self.face_views = views.clamp(1, model::MAX_FACE_VIEWS);
        self
    }

    /// The same stage deciding Front/Back by the model's face memory when it carries one
    /// (`true`, the default), or by the model alone (`perception.face_memory`).
    pub fn with_face_memory(mut self, use_it: bool) -> Self {
        self.face_memory = use_it;
        self
    }

    /// The camera calibration frames are read with.
    pub fn camera(&self) -> &MountedCamera {
        &self.camera
    }

    /// The model running.
    pub fn model(&self) -> &AnchorModel {
        &self.model
    }

    /// Replaces the model (a hot swap happens between frames).
    pub fn set_model(&mut self, model: AnchorModel) -> AnchorModel {
        std::mem::replace(&mut self.model, model)
    }

    /// Runs one frame.
    pub fn perceive(&mut self, rgb: &[u8], depth: &[u16]) -> Result<Perceived, PerceptionError> {
        let intr = &self.camera.intrinsics;
        let input = anchor::preprocess(
            rgb,
            depth,
            intr.width as usize,
            intr.height as usize,
            intr.depth_unit_m,
        )?;
        let t0 = Instant::now();
        let out = self.model.run_views(&input, self.face_views)?;
        let t_inf_us = t0.elapsed().as_micros() as u64;
        let raw = anchor::decode_with_face(&out.maps, out.face_logits.as_ref().map(|f| &f[..]))?;
        let mut out = Perceived {
            detection: None,
            observation: None,
            raw,
            rejected: None,
            t_inf_us,
            memory_face: None,
        };
        if raw.confidence < self.min_confidence {
            out.rejected = Some("confidence below threshold");
            return Ok(out);
        }
        let measure = |class: Face| {
            geometry::measure(
                depth,
                self.outline_colour.then_some(rgb),
                &self.camera,
                raw.anchor_px,
                (class == Face::Back).then_some(self.rim_anchor),
            )
        };
        let Some(mut g) = measure(raw.class) else {
            out.rejected = Some("no part above the table near the anchor");
            return Ok(out);
        };
        // The shots' memory reads the part's top at full resolution, where the model sees it
        // at a quarter; when it reads the other face, the part is measured for that one.
        let mut class = raw.class;
        out.memory_face = self
            .model
            .face_memory()
            .filter(|_| self.face_memory)
            .and_then(|m| {
                let d = agile_vision::face_memory::describe(
                    rgb,
                    intr.width as usize,
                    intr.height as usize,
                    &g.mask,
                )?;
                m.classify(&d)
            });
        if let Some(face) = out.memory_face.filter(|&f| f != class) {
            // The face changes only the rim step, so where the first measure found the part
            // this one does too; were it not to, the model's face and measure would stand.
            if let Some(other) = measure(face) {
                (class, g) = (face, other);
            }
        }
        // A Front anchor from the segmented centroid: on the plane of the part's top, where the
        // protocol's centroid lies, and seen where it projects.
        let centroid_px = (class == Face::Front && self.front_anchor == FrontAnchor::Centroid)
            .then(|| self.camera.project_world(&g.centroid))
            .flatten();
        let (world_point, anchor_px) = match centroid_px {
            Some(px) => (Some(g.centroid), [px.x, px.y]),
            None => (g.world_point, g.anchor_px),
        };
        if let Some(anchor) = world_point {
            // The pivot: the footprint's far side along the inward direction.
            let pivot = g.tangent.and_then(|t| {
                // An anchor at the centroid (the × Center ablation) has no inward side: the far
                // side is the one away from the robot's base, as for a rim nearest the base.
                let n = crate::anchoring::inward(&t, &anchor, &g.centroid).or_else(|| {
                    let origin = nalgebra::Point3::new(0.0, 0.0, anchor.z);
                    crate::anchoring::inward(&t, &origin, &anchor)
                })?;
                let r = g.reach(&anchor, &n);
                r.is_finite().then(|| {
                    let p = anchor + n * r;
                    nalgebra::Point3::new(p.x, p.y, 0.0)
                })
            });
            // Primitive I closes across the yaw, at a Front part's anchor or (moving a part
            // before a flip) a Back part's centroid; the pads are plates PAD_HALF_WIDTH wide.
            let across = nalgebra::Vector3::new(-g.yaw_rad.sin(), g.yaw_rad.cos(), 0.0);
            let at = if class == Face::Front {
                anchor
            } else {
                g.centroid
            };
            let grip_mid = g.span_mid(&at, &across, agile_shared::tool::PAD_HALF_WIDTH_M);
            out.observation = Some(crate::anchoring::AnchorObservation {
                class,
                anchor,
                centroid: g.centroid,
                yaw_rad: g.yaw_rad,
                elongation: g.elongation,
                tangent: g.tangent,
                normal: g.normal,
                pivot,
                grip_mid,
            });
        }
        out.detection = Some(AnchorDetection {
            class,
            anchor_px,
            confidence: raw.confidence,
            world_point_m: world_point.map(|p| [p.x, p.y, p.z]),
            tangent: g.tangent.map(|t| [t.x, t.y, t.z]),
            yaw_rad: Some(g.yaw_rad),
        });
        Ok(out)
    }
}
