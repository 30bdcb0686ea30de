//! `agile-station replay`: a recorded MCAP session drawn into the same Rerun dashboard as a live
//! one, from the wire messages the recorder kept verbatim (the Foxglove-derived channels are
//! skipped, except the image channel that holds the JPEG bytes).

use super::{Visualizer, VizCounts, VizError};
use agile_shared::config::{RerunConfig, RerunMode};
use agile_shared::wire::{self, AnchorMsg, CameraFrameMeta, EventMsg, MetricsMsg, StateMsg};
use agile_vision::camera::MountedCamera;
use base64::Engine;
use std::path::{Path, PathBuf};

/// Why a session could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// Not an MCAP file.
    #[error("{path} is not a readable MCAP file: {detail}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        detail: String,
    },
    /// Rerun failed.
    #[error(transparent)]
    Viz(#[from] VizError),
}

/// What a replay drew, and what it could not read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplaySummary {
    /// Drawn, per kind.
    pub counts: VizCounts,
    /// Messages that did not decode (skipped).
    pub undecodable: u64,
    /// Whether the file ended early (a recorder that crashed); what was before is drawn.
    pub truncated: bool,
}

/// Draws `mcap` into a new `.rrd` at `rrd`.
pub fn replay(
    mcap_path: &Path,
    rrd: &Path,
    camera: &MountedCamera,
) -> Result<ReplaySummary, ReplayError> {
    let bytes = std::fs::read(mcap_path).map_err(|source| ReplayError::Io {
        path: mcap_path.to_path_buf(),
        source,
    })?;
    let not_mcap = |detail: String| ReplayError::NotMcap {
        path: mcap_path.to_path_buf(),
        detail,
    };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(not_mcap(
            "it does not start with the MCAP magic bytes".into(),
        ));
    }
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| not_mcap(e.to_string()))?;
    let name = mcap_path
        .file_stem()
        .map_or_else(|| "replay".into(), |s| s.to_string_lossy().into_owned());
    let cfg = RerunConfig {
        mode: RerunMode::Save,
        scalar_rate_hz: 0.0,
        ..RerunConfig::default()
    };
    let Some(mut viz) = Visualizer::open(&name, &cfg, Some(rrd), camera)? else {
        return Err(VizError::Rerun("the save sink did not open".into()).into());
    };
    let mut out = ReplaySummary::default();
    let mut meta: Option<CameraFrameMeta> = None;
    for m in stream {
        let Ok(m) = m else {
            out.truncated = true;
            break;
        };
        // Topics are `/robot/<id>/<suffix>`.
        let suffix = m
            .channel
            .topic
            .splitn(4, '/')
            .nth(3)
            .unwrap_or_default()
            .to_string();
        let data: &[u8] = &m.data;
        let ok = match suffix.as_str() {
            "state" => draw(wire::decode::<StateMsg>(data), |x| viz.state(&x))?,
            "anchor" => draw(wire::decode::<AnchorMsg>(data), |x| viz.anchor(&x))?,
            "event" => draw(wire::decode::<EventMsg>(data), |x| viz.event(&x))?,
            "metrics" => draw(wire::decode::<MetricsMsg>(data), |x| viz.metrics(&x))?,
            "camera/meta" => match wire::decode::<CameraFrameMeta>(data) {
                Ok(x) => {
                    meta = Some(x);
                    true
                }
                Err(_) => false,
            },
            "camera/color" => match (meta.take(), jpeg_of(data)) {
                (Some(meta), Some(jpeg)) => {
                    viz.frame(&meta, &jpeg)?;
                    true
                }
                _ => false,
            },
            _ => true,
        };
        out.undecodable += u64::from(!ok);
    }
    out.counts = viz.finish(std::time::Duration::from_secs(10))?;
    Ok(out)
}

fn draw<T, E>(
    msg: Result<T, E>,
    f: impl FnOnce(T) -> Result<(), VizError>,
) -> Result<bool, VizError> {
    match msg {
        Ok(m) => f(m).map(|()| true),
        Err(_) => Ok(false),
    }
}

/// The JPEG inside a recorded `foxglove.CompressedImage` JSON message.
fn jpeg_of(data: &[u8]) -> Option<Vec<u8>> {
    let v: serde_json::Value = serde_json::from_slice(data).ok()?;
    let b64 = v.get("data")?.as_str()?;
    base64::engine::general_purpose::STANDARD.decode(b64).ok()
}
