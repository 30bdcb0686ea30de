//! The anchor model's tensor contract, shared by the trainer (candle) and the edge (ONNX Runtime)
//! so both preprocess and decode the same way.
//!
//! Input `rgbd`: `[1, 4, 120, 160]` f32, NCHW. The 640×480 camera frame is area-averaged in 4×4
//! blocks. Channels 0–2: colour `(c/255 − 0.5)/0.25`. Channel 3: height above the frame's dominant
//! plane (the table: a plane fitted to the valid depth, levelled at its median,
//! [`crate::table_plane`]), `(z_table − z)/1 cm` at the block's centre, clipped to −1..8; blocks
//! with no valid depth are 0.
//!
//! Output `anchor_maps`: `[1, 4, 60, 80]` f32 on a grid of 8×8 camera pixels per cell. Channel 0:
//! Front-anchor logit, 1: Back-anchor logit, 2–3: the anchor's position inside its cell (x, y in
//! 0..1). The anchor is the cell with the largest logit over both class channels; its class is
//! that channel, its confidence the logit's sigmoid.

use crate::table_plane::{Sample, TablePlane};
use agile_shared::wire::Face;
use serde::{Deserialize, Serialize};

/// Camera pixels per model input pixel.
pub const DOWNSAMPLE: usize = 4;
/// Model input pixels per output cell.
pub const STRIDE: usize = 2;
/// Camera pixels per output cell.
pub const CELL_PX: f64 = (DOWNSAMPLE * STRIDE) as f64;
/// Camera width the contract is defined for.
pub const CAMERA_W: usize = 640;
/// Camera height the contract is defined for.
pub const CAMERA_H: usize = 480;
/// Model input width.
pub const INPUT_W: usize = CAMERA_W / DOWNSAMPLE;
/// Model input height.
pub const INPUT_H: usize = CAMERA_H / DOWNSAMPLE;
/// Output grid width.
pub const GRID_W: usize = INPUT_W / STRIDE;
/// Output grid height.
pub const GRID_H: usize = INPUT_H / STRIDE;
/// Input channels.
pub const IN_CH: usize = 4;
/// Output channels.
pub const OUT_CH: usize = 4;
/// Input tensor name.
pub const INPUT_NAME: &str = "rgbd";
/// Output tensor name.
pub const OUTPUT_NAME: &str = "anchor_maps";
/// Name of the second output of a model with a face head: `[N, FACE_CH]` Front/Back logits
/// from the whole frame (models without it decode the class from the heatmaps).
pub const FACE_OUTPUT_NAME: &str = "face_logits";
/// Logits of the face head per frame (Front, Back).
pub const FACE_CH: usize = 2;
/// Height scale of the depth channel (m per unit).
pub const HEIGHT_SCALE_M: f64 = 0.01;
/// Every this many pixels (row-major; prime, so the samples do not line up in columns) is a
/// sample of the table plane's fit: about 3,000 of a 640×480 frame.
const PLANE_STRIDE: usize = 101;

/// Why a frame cannot be fed to the model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreprocessError {
    /// The image is not 640×480.
    #[error("frame is {w}×{h}; the anchor model takes {CAMERA_W}×{CAMERA_H}")]
    WrongSize {
        /// Width given.
        w: usize,
        /// Height given.
        h: usize,
    },
    /// Buffer lengths do not match the size.
    #[error("{what} buffer has {got} values, expected {expected}")]
    WrongLength {
        /// Colour or depth.
        what: &'static str,
        /// Length given.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// Too little valid depth to find the table.
    #[error("depth image has only {valid} valid samples of {total}: the camera sees no surface")]
    NoDepth {
        /// Valid samples.
        valid: usize,
        /// All samples.
        total: usize,
    },
    /// The depth unit is not a positive finite number.
    #[error("depth unit {0} m is not positive and finite")]
    BadDepthUnit(f64),
}

/// Builds the model input from a colour frame (RGB8, row-major) and an aligned depth frame
/// (raw units of `depth_unit_m`, 0 = no depth).
pub fn preprocess(
    rgb: &[u8],
    depth: &[u16],
    width: usize,
    height: usize,
    depth_unit_m: f64,
) -> Result<Vec<f32>, PreprocessError> {
    if width != CAMERA_W || height != CAMERA_H {
        return Err(PreprocessError::WrongSize {
            w: width,
            h: height,
        });
    }
    let n = width * height;
    if rgb.len() != n * 3 {
        return Err(PreprocessError::WrongLength {
            what: "colour",
            got: rgb.len(),
            expected: n * 3,
        });
    }
    if depth.len() != n {
        return Err(PreprocessError::WrongLength {
            what: "depth",
            got: depth.len(),
            expected: n,
        });
    }
    if !(depth_unit_m.is_finite() && depth_unit_m > 0.0) {
        return Err(PreprocessError::BadDepthUnit(depth_unit_m));
    }
    // The table fills most of the view: its level is the median of a sparse sample, its slope
    // a plane fitted to a sparser one (a few thousand points fix three numbers).
    let mut sample: Vec<u16> = depth
        .iter()
        .step_by(7)
        .copied()
        .filter(|&d| d != 0)
        .collect();
    if sample.len() < n / 7 / 4 {
        return Err(PreprocessError::NoDepth {
            valid: depth.iter().filter(|&&d| d != 0).count(),
            total: n,
        });
    }
    let mid = sample.len() / 2;
    let median = f64::from(*sample.select_nth_unstable(mid).1);
    let sparse: Vec<Sample> = (0..n)
        .step_by(PLANE_STRIDE)
        .filter(|&i| depth[i] != 0)
        .map(|i| Sample {
            u: (i % width) as f64 + 0.5,
            v: (i / width) as f64 + 0.5,
            depth: f64::from(depth[i]),
        })
        .collect();
    let table = TablePlane::fit(&sparse, median, depth_unit_m);
    let plane = INPUT_W * INPUT_H;
    let mut out = vec![0f32; IN_CH * plane];
    let inv = 1.0 / (DOWNSAMPLE * DOWNSAMPLE) as f32;
    for y in 0..INPUT_H {
        for x in 0..INPUT_W {
            let (mut r, mut g, mut b) = (0u32, 0u32, 0u32);
            let (mut dsum, mut dn) = (0f64, 0u32);
            for dy in 0..DOWNSAMPLE {
                let row = (y * DOWNSAMPLE + dy) * width + x * DOWNSAMPLE;
                for dx in 0..DOWNSAMPLE {
                    let i = row + dx;
                    r += u32::from(rgb[i * 3]);
                    g += u32::from(rgb[i * 3 + 1]);
                    b += u32::from(rgb[i * 3 + 2]);
                    if depth[i] != 0 {
                        dsum += f64::from(depth[i]);
                        dn += 1;
                    }
                }
            }
            let o = y * INPUT_W + x;
            let norm = |s: u32| (s as f32 * inv / 255.0 - 0.5) / 0.25;
            out[o] = norm(r);
            out[plane + o] = norm(g);
            out[2 * plane + o] = norm(b);
            if dn > 0 {
                let centre = |k: usize| (k * DOWNSAMPLE) as f64 + DOWNSAMPLE as f64 / 2.0;
                let table_raw = table.depth_at(centre(x), centre(y));
                let h = (table_raw - dsum / f64::from(dn)) * depth_unit_m / HEIGHT_SCALE_M;
                out[3 * plane + o] = h.clamp(-1.0, 8.0) as f32;
            }
        }
    }
    Ok(out)
}

/// A preprocessed input (`[4, 120, 160]` flattened) mirrored left–right (`flip_x`) and/or
/// top–bottom (`flip_y`); both together is a half turn. Which face is up does not change under
/// a mirror of the overhead view, which is why the face head is trained on mirrored frames and
/// may be asked again on them. An input of another length comes back unchanged.
pub fn mirror_input(input: &[f32], flip_x: bool, flip_y: bool) -> Vec<f32> {
    if input.len() != IN_CH * INPUT_H * INPUT_W {
        return input.to_vec();
    }
    let mut out = Vec::with_capacity(input.len());
    for plane in input.chunks_exact(INPUT_H * INPUT_W) {
        for y in 0..INPUT_H {
            let sy = if flip_y { INPUT_H - 1 - y } else { y };
            let row = &plane[sy * INPUT_W..(sy + 1) * INPUT_W];
            if flip_x {
                out.extend(row.iter().rev());
            } else {
                out.extend_from_slice(row);
            }
        }
    }
    out
}

/// One decoded anchor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DecodedAnchor {
    /// Front or Back.
    pub class: Face,
    /// Anchor pixel at camera resolution (continuous coordinates: pixel `u` spans `[u, u+1)`).
    pub anchor_px: [f64; 2],
    /// Sigmoid of the strongest heatmap logit over both maps.
    pub confidence: f64,
}

/// Why model output cannot be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// Wrong number of values.
    #[error("model output has {got} values, expected {expected} ({OUT_CH}×{GRID_H}×{GRID_W})")]
    WrongLength {
        /// Given.
        got: usize,
        /// Expected.
        expected: usize,
    },
    /// NaN or infinity in the output.
    #[error("model output contains non-finite values")]
    NonFinite,
    /// The face head gave other than one logit per face.
    #[error("face_logits has {0} values, expected {FACE_CH} (Front, Back)")]
    FaceLength(usize),
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes `anchor_maps` (one image, `[4, 60, 80]` flattened) into the strongest anchor, whatever
/// its confidence; callers apply their own threshold.
pub fn decode(maps: &[f32]) -> Result<DecodedAnchor, DecodeError> {
    decode_with_face(maps, None)
}

/// Decodes one image's `anchor_maps` and, from a model with a face head, its `face_logits`
/// (`[Front, Back]`). With the logits the class is theirs and the anchor is the strongest cell of
/// that class's map; the confidence stays the strongest cell over both maps (that a part is
/// there at all), so that a part seen with a doubtful face is not reported as nothing. Without
/// them the strongest cell over both maps gives class and anchor.
pub fn decode_with_face(
    maps: &[f32],
    face_logits: Option<&[f32]>,
) -> Result<DecodedAnchor, DecodeError> {
    let plane = GRID_W * GRID_H;
    if maps.len() != OUT_CH * plane {
        return Err(DecodeError::WrongLength {
            got: maps.len(),
            expected: OUT_CH * plane,
        });
    }
    if maps.iter().any(|v| !v.is_finite()) {
        return Err(DecodeError::NonFinite);
    }
    let strongest = |channels: &[(usize, Face)]| {
        let mut best = (f32::NEG_INFINITY, 0usize, Face::Front);
        for &(c, face) in channels {
            for (i, &v) in maps[c * plane..(c + 1) * plane].iter().enumerate() {
                if v > best.0 {
                    best = (v, i, face);
                }
            }
        }
        best
    };
    let both = strongest(&[(0, Face::Front), (1, Face::Back)]);
    let (i, class) = match face_logits {
        None => (both.1, both.2),
        Some(l) => {
            if l.len() != FACE_CH {
                return Err(DecodeError::FaceLength(l.len()));
            }
            if l.iter().any(|v| !v.is_finite()) {
                return Err(DecodeError::NonFinite);
            }
            let (c, face) = if l[1] > l[0] {
                (1, Face::Back)
            } else {
                (0, Face::Front)
            };
            let (_, i, _) = strongest(&[(c, face)]);
            (i, face)
        }
    };
    let (gy, gx) = (i / GRID_W, i % GRID_W);
    let ox = f64::from(maps[2 * plane + i]).clamp(0.0, 1.0);
    let oy = f64::from(maps[3 * plane + i]).clamp(0.0, 1.0);
    Ok(DecodedAnchor {
        class,
        anchor_px: [(gx as f64 + ox) * CELL_PX, (gy as f64 + oy) * CELL_PX],
        confidence: sigmoid(f64::from(both.0)),
    })
}

/// The grid cell and in-cell offset of a camera pixel (the training target of [`decode`]);
/// `None` outside the image.
pub fn encode_target(anchor_px: [f64; 2]) -> Option<(usize, usize, f32, f32)> {
    let (gx, gy) = (anchor_px[0] / CELL_PX, anchor_px[1] / CELL_PX);
    if !(gx >= 0.0 && gy >= 0.0 && gx < GRID_W as f64 && gy < GRID_H as f64) {
        return None;
    }
    let (cx, cy) = (gx.floor(), gy.floor());
    Some((cy as usize, cx as usize, (gx - cx) as f32, (gy - cy) as f32))
}
