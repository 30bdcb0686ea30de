//! Replay regression: a recorded session's frames (colour and depth, `telemetry.camera_depth`)
//! run through another model with the edge's own perception stage, compared frame by frame with
//! what the recording's model read — the figures a shadow deployment reports, judged by the same
//! rule — so that a model is checked against yesterday's production before it is pushed.
//!
//! Colour comes back from the recording's JPEG (lossy), depth from its lossless PNG: replaying
//! the recording's own model is the check that the round trip changes no reading.

use agile_edge::deploy::shadow::rule::{compare, Tally, Verdict};
use agile_edge::perception::{AnchorModel, ModelError, Perception, SessionSettings};
use agile_learn::fewshot::shots_camera::ShotsCamera;
use agile_shared::config::{PerceptionConfig, ShadowConfig};
use agile_shared::wire::{AnchorDetection, AnchorMsg, CameraFrameMeta, ShadowTally};
use base64::Engine;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum RegressionError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not an MCAP recording.
    #[error("{path} is not an MCAP recording: {detail}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        detail: String,
    },
    /// The recording holds no frame to replay.
    #[error(
        "{path}: no frame with colour, depth and the recorded anchor ({colour} colour, {depth} \
         depth, {anchors} anchors): record with `[telemetry] camera_depth = true` on the edge"
    )]
    NoFrames {
        /// The file.
        path: PathBuf,
        /// Colour frames found.
        colour: usize,
        /// Depth frames found.
        depth: usize,
        /// Anchor messages found.
        anchors: usize,
    },
    /// The model could not be loaded.
    #[error("the model: {0}")]
    Model(#[from] ModelError),
}

/// One recorded frame, decoded, with what the recording's model read of it.
pub struct RecordedFrame {
    /// Capture time (ns since the epoch).
    pub stamp_ns: u64,
    /// RGB8 (decoded from the recorded JPEG).
    pub rgb: Vec<u8>,
    /// Depth in the camera's units.
    pub depth: Vec<u16>,
    /// The calibration the edge read it with.
    pub camera: agile_vision::camera::MountedCamera,
    /// The recorded detection.
    pub recorded: Option<AnchorDetection>,
    /// The model that produced it.
    pub recorded_version: String,
}

/// What a recording holds for replay.
pub struct Recording {
    /// Frames with colour, depth and the recorded anchor.
    pub frames: Vec<RecordedFrame>,
    /// Frames skipped: undecodable images, or no calibration in the metadata.
    pub skipped: usize,
    /// The file ended early (a recorder that died): what it holds was read.
    pub truncated: bool,
}

#[derive(Default)]
struct Pieces {
    jpeg: BTreeMap<u64, Vec<u8>>,
    png: BTreeMap<u64, Vec<u8>>,
    depth_meta: BTreeMap<u64, CameraFrameMeta>,
    anchors: BTreeMap<u64, AnchorMsg>,
}

fn image_data(v: &serde_json::Value) -> Option<Vec<u8>> {
    base64::engine::general_purpose::STANDARD
        .decode(v.get("data")?.as_str()?)
        .ok()
}

fn stamp_of(v: &serde_json::Value) -> Option<u64> {
    let t = v.get("timestamp")?;
    Some(t.get("sec")?.as_u64()? * 1_000_000_000 + t.get("nsec")?.as_u64()?)
}

/// Reads the frames of the session in `path`.
pub fn read(path: &Path) -> Result<Recording, RegressionError> {
    let bytes = std::fs::read(path).map_err(|source| RegressionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut p = Pieces::default();
    let mut truncated = false;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| RegressionError::NotMcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let mut any = false;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            // Nothing read: not a recording at all (bad magic, not MCAP).
            Err(e) if !any => {
                return Err(RegressionError::NotMcap {
                    path: path.to_path_buf(),
                    detail: e.to_string(),
                })
            }
            Err(_) => {
                truncated = true;
                break;
            }
        };
        any = true;
        let topic = m.channel.topic.as_str();
        let json = || serde_json::from_slice::<serde_json::Value>(&m.data).ok();
        if topic.ends_with("/camera/color") {
            if let Some(v) = json() {
                if let (Some(t), Some(d)) = (stamp_of(&v), image_data(&v)) {
                    p.jpeg.insert(t, d);
                }
            }
        } else if topic.ends_with("/camera/depth") {
            if let Some(v) = json() {
                if let (Some(t), Some(d)) = (stamp_of(&v), image_data(&v)) {
                    p.png.insert(t, d);
                }
            }
        } else if topic.ends_with("/camera/depth/meta") {
            if let Ok(meta) = agile_shared::wire::decode::<CameraFrameMeta>(&m.data) {
                p.depth_meta.insert(meta.header.stamp_ns, meta);
            }
        } else if topic.ends_with("/anchor") {
            if let Ok(a) = agile_shared::wire::decode::<AnchorMsg>(&m.data) {
                p.anchors.insert(a.header.stamp_ns, a);
            }
        }
    }
    let mut frames = Vec::new();
    let mut skipped = 0;
    for (t, png) in &p.png {
        let (Some(jpeg), Some(meta), Some(anchor)) =
            (p.jpeg.get(t), p.depth_meta.get(t), p.anchors.get(t))
        else {
            continue;
        };
        match decode(jpeg, png, meta) {
            Some((rgb, depth, camera)) => frames.push(RecordedFrame {
                stamp_ns: *t,
                rgb,
                depth,
                camera,
                recorded: anchor.detection.clone(),
                recorded_version: anchor.model_version.clone(),
            }),
            None => skipped += 1,
        }
    }
    if frames.is_empty() {
        return Err(RegressionError::NoFrames {
            path: path.to_path_buf(),
            colour: p.jpeg.len(),
            depth: p.png.len(),
            anchors: p.anchors.len(),
        });
    }
    Ok(Recording {
        frames,
        skipped,
        truncated,
    })
}

/// One frame's images and calibration, or `None` where any of them does not decode or does not
/// fit the metadata.
fn decode(
    jpeg: &[u8],
    png: &[u8],
    meta: &CameraFrameMeta,
) -> Option<(Vec<u8>, Vec<u16>, agile_vision::camera::MountedCamera)> {
    let mut dec = zune_jpeg::JpegDecoder::new(std::io::Cursor::new(jpeg));
    let rgb = dec.decode().ok()?;
    let info = dec.info()?;
    let depth = agile_vision::image::DepthImage::from_png_bytes("depth frame", png).ok()?;
    let (w, h) = (meta.width, meta.height);
    let fits = u32::from(info.width) == w
        && u32::from(info.height) == h
        && depth.width == w
        && depth.height == h
        && rgb.len() == (w * h * 3) as usize;
    if !fits {
        return None;
    }
    let camera = ShotsCamera::from_meta(meta)?.mounted().ok()?;
    Some((rgb, depth.data, camera))
}

/// What a model read of a recording, against what was recorded.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// Frames replayed.
    pub frames: usize,
    /// The models the recording's anchors came from.
    pub recorded_versions: BTreeSet<String>,
    /// The figures, as a shadow reports them.
    pub tally: ShadowTally,
    /// What the rule says of them.
    pub verdict: Verdict,
}

/// Runs every frame of `rec` through `onnx` with the edge's perception stage (`perception`),
/// compared with the recorded anchors and judged by `rule`.
pub fn replay_through(
    rec: &Recording,
    onnx: &[u8],
    perception: &PerceptionConfig,
    rule: &ShadowConfig,
    mut progress: impl FnMut(usize),
) -> Result<Replayed, RegressionError> {
    let settings = SessionSettings {
        threads: perception.threads,
        provider: perception.execution_provider,
        tensorrt_cache: perception.tensorrt_cache_dir.clone(),
    };
    let mut stage: Option<(agile_vision::camera::MountedCamera, Perception)> = None;
    let mut tally = Tally::default();
    let mut versions = BTreeSet::new();
    for (i, f) in rec.frames.iter().enumerate() {
        // One stage per calibration (a recording spans one, unless the cell was recalibrated).
        let p = match &mut stage {
            Some((cam, p)) if *cam == f.camera => p,
            _ => {
                let model = AnchorModel::from_bytes(onnx, settings.clone())?;
                let p = Perception::configured(model, f.camera, perception);
                &mut stage.insert((f.camera, p)).1
            }
        };
        let replayed = match p.perceive(&f.rgb, &f.depth) {
            Ok(r) => r.detection,
            // A frame the model cannot read counts as reading nothing.
            Err(e) => {
                tracing::warn!("frame at {} ns: {e}", f.stamp_ns);
                None
            }
        };
        tally.add(&compare(
            f.recorded.as_ref(),
            replayed.as_ref(),
            rule.confident,
        ));
        versions.insert(f.recorded_version.clone());
        progress(i + 1);
    }
    Ok(Replayed {
        frames: rec.frames.len(),
        recorded_versions: versions,
        tally: tally.to_wire(rule),
        verdict: tally.judge(rule),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::{RecorderOptions, SessionEnd, SessionWriter};
    use agile_shared::keyexpr::{RobotId, Topic};
    use agile_shared::wire::{Header, WireMessage};

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("agile-regression-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_file_that_is_not_a_recording_is_named_as_such() {
        let p = tmp("not.mcap");
        std::fs::write(&p, b"hello").unwrap();
        assert!(matches!(read(&p), Err(RegressionError::NotMcap { .. })));
        assert!(matches!(
            read(&tmp("missing.mcap")),
            Err(RegressionError::Io { .. })
        ));
    }

    #[test]
    fn a_recording_without_depth_says_how_to_record_one() {
        let p = tmp("no-depth.mcap");
        let opts = RecorderOptions {
            chunk_bytes: 64 * 1024,
            flush_ms: 1000,
        };
        let mut w = SessionWriter::create(&p, RobotId::new("cell-1").unwrap(), opts).unwrap();
        for seq in 0..3u64 {
            let a = AnchorMsg {
                header: Header {
                    schema: AnchorMsg::SCHEMA,
                    stamp_ns: 1_800_000_000_000_000_000 + seq * 100_000_000,
                    seq,
                },
                detection: None,
                t_inf_us: 4000,
                model_version: "anchor-base-5".into(),
            };
            let bytes = agile_shared::wire::encode(&a).unwrap();
            w.record(Topic::Anchor, &bytes, None, a.header.stamp_ns)
                .unwrap();
        }
        w.finish(SessionEnd::StationStopped).unwrap();
        let e = read(&p).err().unwrap();
        assert!(
            matches!(
                e,
                RegressionError::NoFrames {
                    anchors: 3,
                    depth: 0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("camera_depth = true"), "{e}");
    }
}
