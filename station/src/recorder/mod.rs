//! One robot session as an MCAP file: every message the edge published, as it arrived.
//!
//! - Channels are JSON with jsonschema schemas ([`schemas`]): the wire messages on their own
//!   channels (`agile.State`, `agile.Anchor`, `agile.Event`, `agile.Metrics`,
//!   `agile.CameraFrameMeta`), plus Foxglove well-known views derived from them —
//!   `foxglove.FrameTransform` (base → tcp, and base → camera), `foxglove.CompressedImage` (the
//!   JPEG), `foxglove.CameraCalibration` (its intrinsics), `foxglove.Log` (events as readable
//!   lines) — so Foxglove opens the file with a 3-D view that places the image and the TCP
//!   together, images and a log.
//! - `log_time` is when the station received a message, `publish_time` the edge's `stamp_ns`;
//!   MCAP sequence numbers count per channel from 1.
//! - Gaps in the edge's per-topic `seq` are counted and written into the file's metadata
//!   (`agile.session`) when it is closed.
//! - zstd chunks close at `chunk_bytes` or every `flush_ms` of receive time, whichever comes
//!   first, and are flushed to the OS then: a crash loses at most about `flush_ms`.

pub mod end;
pub mod inspect;
pub mod repair;
pub mod schemas;
pub mod seq_gaps;

pub use end::SessionEnd;

use agile_shared::config::RecorderConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorMsg, CameraFrameMeta, EventKind, EventMsg, Level, MetricsMsg, Pose, ShadowMsg,
    StateMsg, WireMessage,
};
use base64::Engine;
use schemas::ChannelSchema;
use serde_json::json;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Session metadata key set (`"true"`) when two publishers shared the robot's id.
pub const DUPLICATE_KEY: &str = "duplicate_robot_id";

/// Name of the metadata record written when a session closes.
pub const SESSION_METADATA: &str = "agile.session";

/// How chunks are cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Close a chunk after this many uncompressed bytes.
    pub chunk_bytes: u64,
    /// Close a chunk at least this often (ms of receive time).
    pub flush_ms: u64,
}

impl From<&RecorderConfig> for RecorderOptions {
    fn from(c: &RecorderConfig) -> Self {
        Self {
            chunk_bytes: c.chunk_bytes,
            flush_ms: c.flush_ms,
        }
    }
}

/// Why a session file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be created.
    #[error("creating session file {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Another recorder holds the file (two stations on one folder).
    #[error("{path} is being written by another recorder (it holds the file's lock)")]
    Busy {
        /// The file.
        path: PathBuf,
    },
    /// The MCAP writer failed (disk full, I/O error).
    #[error("writing session file {path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        source: mcap::McapError,
    },
}

/// Why one message was not recorded (the session goes on).
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The payload is not a valid message of its topic.
    #[error("dropping a malformed {topic} message: {detail}")]
    Malformed {
        /// The topic suffix.
        topic: &'static str,
        /// What the codec said.
        detail: String,
    },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] RecorderError),
}

/// What a closed session holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages written, per MCAP topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages missing from the edge's sequence, per wire topic.
    pub gaps: BTreeMap<&'static str, u64>,
    /// Malformed messages dropped.
    pub rejected: u64,
    /// Why it was closed.
    pub end: SessionEnd,
    /// Whether two publishers shared the robot's id ([`seq_gaps::SeqGaps::duplicate`]).
    pub duplicate_robot_id: bool,
}

/// The channels of one session, by role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Channel {
    State,
    Tcp,
    Anchor,
    CameraMeta,
    CameraImage,
    CameraCalibration,
    CameraPose,
    DepthMeta,
    DepthImage,
    Event,
    Log,
    Metrics,
    Shadow,
}

impl Channel {
    const ALL: [Channel; 13] = [
        Channel::State,
        Channel::Tcp,
        Channel::Anchor,
        Channel::CameraMeta,
        Channel::CameraImage,
        Channel::CameraCalibration,
        Channel::CameraPose,
        Channel::DepthMeta,
        Channel::DepthImage,
        Channel::Event,
        Channel::Log,
        Channel::Metrics,
        Channel::Shadow,
    ];

    fn suffix(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Tcp => "tcp",
            Channel::Anchor => "anchor",
            Channel::CameraMeta => "camera/meta",
            Channel::CameraImage => "camera/color",
            Channel::CameraCalibration => "camera/calibration",
            Channel::CameraPose => "tf/camera",
            Channel::DepthMeta => "camera/depth/meta",
            Channel::DepthImage => "camera/depth",
            Channel::Event => "event",
            Channel::Log => "log",
            Channel::Metrics => "metrics",
            Channel::Shadow => "shadow",
        }
    }

    fn schema(self) -> ChannelSchema {
        match self {
            Channel::State => schemas::state(),
            Channel::Tcp => schemas::frame_transform(),
            Channel::Anchor => schemas::anchor(),
            Channel::CameraMeta => schemas::camera_meta(),
            Channel::CameraImage => schemas::compressed_image(),
            Channel::CameraCalibration => schemas::camera_calibration(),
            Channel::CameraPose => schemas::frame_transform(),
            Channel::DepthMeta => schemas::depth_meta(),
            Channel::DepthImage => schemas::compressed_image(),
            Channel::Event => schemas::event(),
            Channel::Log => schemas::log(),
            Channel::Metrics => schemas::metrics(),
            Channel::Shadow => schemas::shadow(),
        }
    }
}

/// An open session file.
pub struct SessionWriter {
    path: PathBuf,
    robot: RobotId,
    mcap: mcap::Writer<BufWriter<File>>,
    ids: BTreeMap<Channel, u16>,
    topics: BTreeMap<u16, String>,
    seq: BTreeMap<u16, u32>,
    counts: BTreeMap<String, u64>,
    gaps: seq_gaps::SeqGaps,
    rejected: u64,
    flush_ns: u64,
    last_flush_ns: Option<u64>,
    /// Whether the robot's `shutdown` event was recorded.
    robot_said_shutdown: bool,
    /// A second handle on the file holding its writer's lock ([`end`]) until the writer drops.
    _lock: File,
}

fn foxglove_time(ns: u64) -> serde_json::Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A `foxglove.CompressedImage` of the camera's frame at `t`: the image file, base64.
fn compressed_image(t: u64, payload: &[u8], format: &str) -> serde_json::Value {
    json!({
        "timestamp": foxglove_time(t),
        "frame_id": "camera",
        "data": base64::engine::general_purpose::STANDARD.encode(payload),
        "format": format,
    })
}

/// The `foxglove.FrameTransform` placing frame `child` at `p` in the base frame at `t`.
fn base_to(t: u64, child: &str, p: &Pose) -> serde_json::Value {
    let [x, y, z] = p.position_m;
    let [qx, qy, qz, qw] = p.orientation_xyzw;
    json!({
        "timestamp": foxglove_time(t),
        "parent_frame_id": "base",
        "child_frame_id": child,
        "translation": {"x": x, "y": y, "z": z},
        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
    })
}

impl SessionWriter {
    /// Creates `path` for `robot`'s session (an existing file is replaced).
    pub fn create(
        path: &Path,
        robot: RobotId,
        opts: RecorderOptions,
    ) -> Result<Self, RecorderError> {
        let create = |source| RecorderError::Create {
            path: path.to_path_buf(),
            source,
        };
        // The lock first, so a file another recorder holds is not truncated under it.
        let lock = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(create)?;
        if !end::lock_for_writing(&lock).map_err(create)? {
            return Err(RecorderError::Busy {
                path: path.to_path_buf(),
            });
        }
        let file = File::create(path).map_err(create)?;
        let mcap_err = |source| RecorderError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(opts.chunk_bytes))
            .profile("")
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let mut ids = BTreeMap::new();
        let mut topics = BTreeMap::new();
        for ch in Channel::ALL {
            let s = ch.schema();
            let data = s.schema.to_string();
            let schema_id = mcap
                .add_schema(s.name, "jsonschema", data.as_bytes())
                .map_err(mcap_err)?;
            let topic = format!("/robot/{robot}/{}", ch.suffix());
            let id = mcap
                .add_channel(schema_id, &topic, "json", &BTreeMap::new())
                .map_err(mcap_err)?;
            ids.insert(ch, id);
            topics.insert(id, topic);
        }
        Ok(Self {
            path: path.to_path_buf(),
            robot,
            mcap,
            ids,
            topics,
            seq: BTreeMap::new(),
            counts: BTreeMap::new(),
            gaps: seq_gaps::SeqGaps::default(),
            rejected: 0,
            flush_ns: opts.flush_ms * 1_000_000,
            last_flush_ns: None,
            robot_said_shutdown: false,
            _lock: lock,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_err(&self, source: mcap::McapError) -> RecorderError {
        RecorderError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn write(
        &mut self,
        ch: Channel,
        data: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), RecorderError> {
        let id = self.ids[&ch];
        let seq = self.seq.entry(id).or_insert(0);
        *seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: *seq,
            log_time,
            publish_time,
        };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))?;
        *self.counts.entry(self.topics[&id].clone()).or_insert(0) += 1;
        Ok(())
    }

    fn decode<T: WireMessage>(&mut self, bytes: &[u8]) -> Result<T, RecordError> {
        wire::decode::<T>(bytes).map_err(|e| {
            self.rejected += 1;
            RecordError::Malformed {
                topic: T::NAME,
                detail: e.to_string(),
            }
        })
    }

    fn track(&mut self, topic: &'static str, seq: u64, at_ns: u64) {
        let was = self.gaps.duplicate();
        self.gaps.track_at(topic, seq, Some(at_ns));
        if self.gaps.duplicate() && !was {
            tracing::error!(
                "two publishers claim robot id {}: its {topic} sequence keeps going back \
                 (a second edge with the same robot_id?); {} is flagged",
                self.robot,
                self.path.display()
            );
        }
    }

    /// Records one sample of `topic` received at `log_time_ns` (ns since the epoch). Camera
    /// frames carry the JPEG as `payload` and their metadata as `attachment`. Topics that are
    /// not telemetry (queries, liveliness) are ignored.
    pub fn record(
        &mut self,
        topic: Topic,
        payload: &[u8],
        attachment: Option<&[u8]>,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        match topic {
            Topic::State => {
                let m: StateMsg = self.decode(payload)?;
                self.track("state", m.header.seq, log_time_ns);
                let t = m.header.stamp_ns;
                self.write(Channel::State, payload, log_time_ns, t)?;
                let tf = base_to(t, "tcp", &m.tcp);
                self.write(Channel::Tcp, tf.to_string().as_bytes(), log_time_ns, t)?;
            }
            Topic::Anchor => {
                let m: AnchorMsg = self.decode(payload)?;
                self.track("anchor", m.header.seq, log_time_ns);
                self.write(Channel::Anchor, payload, log_time_ns, m.header.stamp_ns)?;
            }
            Topic::CameraColor => {
                let Some(att) = attachment else {
                    self.rejected += 1;
                    return Err(RecordError::Malformed {
                        topic: CameraFrameMeta::NAME,
                        detail: "a camera frame without its metadata attachment".into(),
                    });
                };
                let m: CameraFrameMeta = self.decode(att)?;
                self.track("camera/color", m.header.seq, log_time_ns);
                let t = m.header.stamp_ns;
                self.write(Channel::CameraMeta, att, log_time_ns, t)?;
                let img = compressed_image(t, payload, &m.encoding);
                self.write(
                    Channel::CameraImage,
                    img.to_string().as_bytes(),
                    log_time_ns,
                    t,
                )?;
                // Foxglove places the image in 3-D with these two: the pinhole model (no
                // distortion: the frames are rectified) and the camera in the base frame.
                let [fx, fy, cx, cy] = m.intrinsics;
                let cal = json!({
                    "timestamp": foxglove_time(t),
                    "frame_id": "camera",
                    "width": m.width,
                    "height": m.height,
                    "distortion_model": "plumb_bob",
                    "D": [0.0, 0.0, 0.0, 0.0, 0.0],
                    "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                    "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
                });
                self.write(
                    Channel::CameraCalibration,
                    cal.to_string().as_bytes(),
                    log_time_ns,
                    t,
                )?;
                if let Some(p) = m.base_from_camera {
                    let tf = base_to(t, "camera", &p);
                    self.write(
                        Channel::CameraPose,
                        tf.to_string().as_bytes(),
                        log_time_ns,
                        t,
                    )?;
                }
            }
            Topic::CameraDepth => {
                let Some(att) = attachment else {
                    self.rejected += 1;
                    return Err(RecordError::Malformed {
                        topic: "camera/depth",
                        detail: "a depth frame without its metadata attachment".into(),
                    });
                };
                let m: CameraFrameMeta = self.decode(att)?;
                self.track("camera/depth", m.header.seq, log_time_ns);
                let t = m.header.stamp_ns;
                self.write(Channel::DepthMeta, att, log_time_ns, t)?;
                let img = compressed_image(t, payload, "png");
                self.write(
                    Channel::DepthImage,
                    img.to_string().as_bytes(),
                    log_time_ns,
                    t,
                )?;
            }
            Topic::Event => {
                let m: EventMsg = self.decode(payload)?;
                self.track("event", m.header.seq, log_time_ns);
                self.robot_said_shutdown |= matches!(m.event, EventKind::Shutdown { .. });
                let t = m.header.stamp_ns;
                self.write(Channel::Event, payload, log_time_ns, t)?;
                let level = match m.level {
                    Level::Info => 2,
                    Level::Warn => 3,
                    Level::Error => 4,
                };
                // Readable text; the event itself is on its own channel as JSON.
                let message = m.event.to_string();
                let line = json!({
                    "timestamp": foxglove_time(t),
                    "level": level,
                    "message": message,
                    "name": format!("agile/robot/{}", self.robot),
                    "file": "",
                    "line": 0,
                });
                self.write(Channel::Log, line.to_string().as_bytes(), log_time_ns, t)?;
            }
            Topic::Metrics => {
                let m: MetricsMsg = self.decode(payload)?;
                self.track("metrics", m.header.seq, log_time_ns);
                self.write(Channel::Metrics, payload, log_time_ns, m.header.stamp_ns)?;
            }
            Topic::Shadow => {
                let m: ShadowMsg = self.decode(payload)?;
                self.track("shadow", m.header.seq, log_time_ns);
                self.write(Channel::Shadow, payload, log_time_ns, m.header.stamp_ns)?;
            }
            Topic::Alive | Topic::Model | Topic::Cmd | Topic::Frame | Topic::EStop => return Ok(()),
        }
        let due = self
            .last_flush_ns
            .is_none_or(|last| log_time_ns.saturating_sub(last) >= self.flush_ns);
        if due {
            self.mcap.flush().map_err(|e| self.mcap_err(e))?;
            self.last_flush_ns = Some(log_time_ns);
        }
        Ok(())
    }

    /// Messages missing from the edge's sequences so far, per wire topic.
    pub fn gaps(&self) -> &BTreeMap<&'static str, u64> {
        self.gaps.gaps()
    }

    /// Where the next file of this robot's session continues the edge's sequences
    /// ([`seq_gaps::SeqGaps::continued`]).
    pub fn sequences(&self) -> seq_gaps::SeqGaps {
        self.gaps.continued()
    }

    /// Counts this file's gaps from where `previous` (the robot's last file) ended.
    pub fn continue_from(&mut self, previous: seq_gaps::SeqGaps) {
        self.gaps = previous;
    }

    /// How the session ends now that the robot's token went: whether it said it was going.
    pub fn robot_left(&self) -> SessionEnd {
        if self.robot_said_shutdown {
            SessionEnd::RobotShutdown
        } else {
            SessionEnd::RobotLost
        }
    }

    /// Writes the session metadata (with why it ended) and the summary, and closes the file.
    pub fn finish(mut self, end: SessionEnd) -> Result<SessionSummary, RecorderError> {
        let mut md = BTreeMap::new();
        md.insert(end::END_KEY.to_string(), end.as_str().to_string());
        md.insert("robot".to_string(), self.robot.to_string());
        md.insert("rejected".to_string(), self.rejected.to_string());
        md.extend(self.gaps.metadata());
        if self.gaps.duplicate() {
            md.insert(DUPLICATE_KEY.to_string(), "true".to_string());
        }
        let metadata = mcap::records::Metadata {
            name: SESSION_METADATA.to_string(),
            metadata: md,
        };
        self.mcap
            .write_metadata(&metadata)
            .map_err(|e| self.mcap_err(e))?;
        self.mcap.finish().map_err(|e| self.mcap_err(e))?;
        Ok(SessionSummary {
            path: self.path.clone(),
            messages: std::mem::take(&mut self.counts),
            gaps: self.gaps.take(),
            rejected: self.rejected,
            end,
            duplicate_robot_id: self.gaps.duplicate(),
        })
    }
}
