//! The face memory: Front/Back told from the labeled shots of a part by the nearest shot, on
//! a few appearance statistics of the part's top face at full resolution.
//!
//! The anchor model decides Front/Back on a 160×120 input, where a part's printed marks are a
//! pixel or two wide, with features learnt on the parts it was trained on. A part of a new
//! family can differ between its faces in ways those features do not see (docs/fewshot.md:
//! rings, 67 % before any shot). Its shots show both faces at the camera's full resolution;
//! the memory keeps, for each shot, where the top face's colour and brightness lie and how much
//! they vary, and a frame is read as the face of its nearest shot. Few-shot adaptation writes
//! the memory into the adapted model (ONNX `metadata_props`, key [`METADATA_KEY`]) when, on
//! the shots themselves, it tells the faces apart better than the model does; the edge reads it
//! from there (`perception.face_memory`).

use crate::camera::MountedCamera;
use crate::onnx_proto::ModelProto;
use agile_shared::wire::Face;
use serde::{Deserialize, Serialize};

/// Key of the memory in an ONNX model's `metadata_props` (JSON of [`FaceMemory`]).
pub const METADATA_KEY: &str = "agile.face_memory";
/// Numbers in a descriptor.
pub const DESCRIPTOR_LEN: usize = 7;
/// Mask pixels this close (px, Chebyshev) to the mask's edge or the image's are left out: edge
/// pixels mix the part with the table or its side wall.
pub const ERODE_PX: usize = 2;
/// Fewer pixels than this left after erosion give no descriptor.
pub const MIN_PIXELS: usize = 30;
/// Least spread of each number a distance is scaled by: the median, over DID-127-sim training
/// parts' faces, of its spread over one face's frames — what the look and the pose alone move
/// it by (`face_memory_bench -- train`, first 40 parts). Without it a number the few shots
/// happen to agree on would outweigh the rest.
const SPREAD_FLOOR: [f64; DESCRIPTOR_LEN] =
    [0.0172, 0.0169, 0.0161, 0.0068, 0.0065, 0.0114, 0.0094];
/// A number adds at most this many spreads (squared) to a distance: a frame unlike every shot
/// along one number (a mark the shots did not show) is decided by the others.
const MAX_SPREADS: f64 = 3.0;

/// Appearance statistics of a part's top face: median chromaticity (r, g), the luminance's 2nd,
/// 10th, 90th and 98th percentiles as log ratios to its median, and the mean luminance gradient
/// over the median. Ratios, so a brighter or dimmer light moves them little.
pub type Descriptor = [f64; DESCRIPTOR_LEN];

/// One remembered shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Remembered {
    /// The face it was labeled with.
    pub face: Face,
    /// Its top face's statistics.
    pub descriptor: Descriptor,
}

/// The remembered shots of one part.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaceMemory {
    /// The shots, in the order they were given.
    pub shots: Vec<Remembered>,
}

/// Why a stored memory is refused.
#[derive(Debug, thiserror::Error)]
pub enum FaceMemoryError {
    /// Not the JSON of a memory (JSON has no NaN or infinity, so a memory read is finite).
    #[error("face memory ({METADATA_KEY}) is not valid: {0}")]
    Json(#[from] serde_json::Error),
}

/// The descriptor of the part whose pixels are `mask` (row-major indices into a `width`×`height`
/// image) in the colour image `rgb` (3 bytes a pixel); `None` when fewer than [`MIN_PIXELS`]
/// stay after eroding the mask by [`ERODE_PX`], or `rgb` is not that image's size.
pub fn describe(rgb: &[u8], width: usize, height: usize, mask: &[usize]) -> Option<Descriptor> {
    let n = width * height;
    if rgb.len() != 3 * n {
        return None;
    }
    let mut in_mask = vec![false; n];
    for &i in mask.iter().filter(|&&i| i < n) {
        in_mask[i] = true;
    }
    let e = ERODE_PX as i64;
    let inside = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < width
            && (y as usize) < height
            && in_mask[y as usize * width + x as usize]
    };
    let lum = |i: usize| {
        0.299 * f64::from(rgb[3 * i])
            + 0.587 * f64::from(rgb[3 * i + 1])
            + 0.114 * f64::from(rgb[3 * i + 2])
    };
    let (mut ls, mut rs, mut gs, mut grad) = (Vec::new(), Vec::new(), Vec::new(), 0.0);
    for &i in mask.iter().filter(|&&i| i < n) {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        if !(-e..=e).all(|dy| (-e..=e).all(|dx| inside(x + dx, y + dy))) {
            continue;
        }
        ls.push(lum(i));
        let c = [rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]].map(f64::from);
        let sum = c[0] + c[1] + c[2] + 1.0;
        rs.push(c[0] / sum);
        gs.push(c[1] / sum);
        // Erosion keeps every pixel at least ERODE_PX ≥ 1 inside the image: the neighbours exist.
        grad += (lum(i + 1) - lum(i - 1)).hypot(lum(i + width) - lum(i - width));
    }
    if ls.len() < MIN_PIXELS {
        return None;
    }
    let count = ls.len() as f64;
    let med = quantile(&mut ls, 0.5).max(1.0);
    let mut d = [0.0; DESCRIPTOR_LEN];
    d[0] = quantile(&mut rs, 0.5);
    d[1] = quantile(&mut gs, 0.5);
    for (k, p) in [0.02, 0.10, 0.90, 0.98].into_iter().enumerate() {
        d[2 + k] = (quantile(&mut ls, p).max(1.0) / med).ln();
    }
    d[6] = grad / count / med;
    Some(d)
}

/// The descriptor of the part standing above the table near `px`, segmented from `depth` as
/// the edge segments it (`crate::segment::top`), in the registered colour frame `rgb`.
pub fn describe_at(
    rgb: &[u8],
    depth: &[u16],
    cam: &MountedCamera,
    px: [f64; 2],
) -> Option<Descriptor> {
    let top = crate::segment::top(depth, cam, px)?;
    describe(
        rgb,
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
        &top.mask,
    )
}

/// The memory an ONNX model carries in its `metadata_props`, if any.
pub fn carried(model: &ModelProto) -> Result<Option<FaceMemory>, FaceMemoryError> {
    model
        .metadata_props
        .iter()
        .find(|p| p.key == METADATA_KEY)
        .map(|p| FaceMemory::from_json(&p.value))
        .transpose()
}

/// The `p` quantile of `v` (nearest rank), sorting it; `v` is not empty.
fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

impl FaceMemory {
    /// A memory of `shots`.
    pub fn new(shots: Vec<Remembered>) -> Self {
        Self { shots }
    }

    /// Reads a memory from its JSON.
    pub fn from_json(json: &str) -> Result<Self, FaceMemoryError> {
        Ok(serde_json::from_str(json)?)
    }

    /// Its JSON, as [`FaceMemory::from_json`] reads it.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers and enum names cannot fail; an empty object is never read
        // as a memory that decides anything.
        serde_json::to_string(self).unwrap_or_else(|_| "{\"shots\":[]}".into())
    }

    /// Whether it holds shots of both faces (only then does it decide anything).
    pub fn knows_both_faces(&self) -> bool {
        let has = |f: Face| self.shots.iter().any(|s| s.face == f);
        has(Face::Front) && has(Face::Back)
    }

    /// The face of the shot nearest `d`, distances scaled per number by the shots' spread (at
    /// least `SPREAD_FLOOR`) and each number's share capped at `MAX_SPREADS`; `None`
    /// unless the memory knows both faces.
    pub fn classify(&self, d: &Descriptor) -> Option<Face> {
        self.classify_without(d, usize::MAX)
    }

    /// [`FaceMemory::classify`] with shot `skip` left out.
    fn classify_without(&self, d: &Descriptor, skip: usize) -> Option<Face> {
        let kept: Vec<&Remembered> = self
            .shots
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != skip)
            .map(|(_, s)| s)
            .collect();
        let has = |f: Face| kept.iter().any(|s| s.face == f);
        if !(has(Face::Front) && has(Face::Back)) {
            return None;
        }
        let count = kept.len() as f64;
        let mut scale = [0.0; DESCRIPTOR_LEN];
        for (k, s) in scale.iter_mut().enumerate() {
            let mean = kept.iter().map(|r| r.descriptor[k]).sum::<f64>() / count;
            let var = kept
                .iter()
                .map(|r| (r.descriptor[k] - mean).powi(2))
                .sum::<f64>()
                / count;
            *s = var.sqrt().max(SPREAD_FLOOR[k]);
        }
        let dist = |r: &Remembered| -> f64 {
            (0..DESCRIPTOR_LEN)
                .map(|k| {
                    ((r.descriptor[k] - d[k]) / scale[k])
                        .powi(2)
                        .min(MAX_SPREADS * MAX_SPREADS)
                })
                .sum()
        };
        kept.iter()
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
            .map(|r| r.face)
    }

    /// Leave-one-out on the shots: for each shot whose face keeps another shot in the memory
    /// without it, whether the rest read it right. What adaptation weighs the memory by.
    pub fn leave_one_out(&self) -> Vec<(usize, bool)> {
        (0..self.shots.len())
            .filter_map(|i| {
                let s = &self.shots[i];
                let others = self
                    .shots
                    .iter()
                    .enumerate()
                    .any(|(j, r)| j != i && r.face == s.face);
                if !others {
                    return None;
                }
                self.classify_without(&s.descriptor, i)
                    .map(|f| (i, f == s.face))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 40;
    const H: usize = 30;

    /// A 40×30 image: a 20×16 part at (10, 7) of `colour`, with a dark bar of `marks` pixels'
    /// width across it when `marks` > 0; the table grey.
    fn image(colour: [u8; 3], marks: usize) -> (Vec<u8>, Vec<usize>) {
        let mut rgb = vec![120u8; 3 * W * H];
        let mut mask = Vec::new();
        for y in 7..23 {
            for x in 10..30 {
                let i = y * W + x;
                mask.push(i);
                let c = if (18..18 + marks).contains(&x) {
                    [20, 20, 20]
                } else {
                    colour
                };
                rgb[3 * i..3 * i + 3].copy_from_slice(&c);
            }
        }
        (rgb, mask)
    }

    fn remembered(face: Face, colour: [u8; 3], marks: usize) -> Remembered {
        let (rgb, mask) = image(colour, marks);
        Remembered {
            face,
            descriptor: describe(&rgb, W, H, &mask).expect("a described part"),
        }
    }

    #[test]
    fn describe_reads_ratios_that_a_dimmer_light_leaves_alone() {
        let (rgb, mask) = image([200, 100, 50], 0);
        let d = describe(&rgb, W, H, &mask).unwrap();
        assert!(
            (d[0] - 200.0 / 351.0).abs() < 1e-12,
            "r chromaticity {}",
            d[0]
        );
        assert!((d[1] - 100.0 / 351.0).abs() < 1e-12);
        // A uniform face: every percentile is the median, no gradient inside the eroded mask.
        assert!(d[2..].iter().all(|v| v.abs() < 1e-12), "{d:?}");
        let dim: Vec<u8> = rgb.iter().map(|&c| c / 2).collect();
        let e = describe(&dim, W, H, &mask).unwrap();
        assert!(d[2..]
            .iter()
            .zip(&e[2..])
            .all(|(a, b)| (a - b).abs() < 1e-12));
        // A dark bar (an eighth of the eroded face) shows in the low percentiles and the
        // gradient, not in the high ones.
        let (marked, _) = image([200, 100, 50], 2);
        let m = describe(&marked, W, H, &mask).unwrap();
        assert!(m[2] < -1.5 && m[3] < -1.5 && m[6] > 0.1, "{m:?}");
        assert!(m[4].abs() < 1e-12 && m[5].abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn describe_refuses_a_mask_too_small_once_eroded_or_a_wrong_sized_image() {
        let (rgb, _) = image([200, 100, 50], 0);
        // 6×6 pixels erode to 2×2.
        let small: Vec<usize> = (10..16)
            .flat_map(|y| (10..16).map(move |x| y * W + x))
            .collect();
        assert_eq!(describe(&rgb, W, H, &small), None);
        assert_eq!(describe(&rgb[3..], W, H, &small), None);
        // Indices outside the image are ignored, not read.
        assert_eq!(describe(&rgb, W, H, &[W * H + 5]), None);
    }

    #[test]
    fn the_nearest_shot_decides_only_when_both_faces_are_remembered() {
        let front = remembered(Face::Front, [180, 90, 40], 2);
        let back = remembered(Face::Back, [150, 75, 33], 0);
        let one = FaceMemory::new(vec![front.clone()]);
        assert!(!one.knows_both_faces());
        assert_eq!(one.classify(&back.descriptor), None);
        let both = FaceMemory::new(vec![
            front.clone(),
            back.clone(),
            remembered(Face::Front, [170, 85, 38], 3),
        ]);
        assert!(both.knows_both_faces());
        // A plain face of the back's colour under another light, a marked one of the front's.
        let (plain, mask) = image([90, 45, 20], 0);
        let (marked, _) = image([190, 95, 42], 2);
        assert_eq!(
            both.classify(&describe(&plain, W, H, &mask).unwrap()),
            Some(Face::Back)
        );
        assert_eq!(
            both.classify(&describe(&marked, W, H, &mask).unwrap()),
            Some(Face::Front)
        );
        // Leave-one-out reads the fronts (each has another); the lone back has none to go by.
        assert_eq!(both.leave_one_out(), vec![(0, true), (2, true)]);
    }

    #[test]
    fn a_stored_memory_reads_back_and_a_corrupt_one_is_refused() {
        let m = FaceMemory::new(vec![
            remembered(Face::Front, [180, 90, 40], 2),
            remembered(Face::Back, [150, 75, 33], 0),
        ]);
        assert_eq!(FaceMemory::from_json(&m.to_json()).unwrap(), m);
        assert!(matches!(
            FaceMemory::from_json("{\"shots\": 3}"),
            Err(FaceMemoryError::Json(_))
        ));
        // A number out of f64's range (what a NaN or infinity would have to be written as).
        let bad = m.to_json().replacen("0.", "1e999", 1);
        assert!(matches!(
            FaceMemory::from_json(&bad),
            Err(FaceMemoryError::Json(_))
        ));
    }
}
