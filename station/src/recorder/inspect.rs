//! Reading a session file back for listings: its span, message counts and the edge's gaps —
//! from the summary of a closed file, or by scanning what a crashed one holds.

use super::end::{self, SessionEnd, END_KEY};
use super::SESSION_METADATA;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a session file holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionInfo {
    /// The file.
    pub path: PathBuf,
    /// The robot, from the session metadata or, in a file never closed, its topics.
    pub robot: String,
    /// First and last message receive times (ns since the epoch); zeros when empty.
    pub span_ns: (u64, u64),
    /// Messages per MCAP topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages missing from the edge's sequences, per wire topic (from the metadata).
    pub gaps: BTreeMap<String, u64>,
    /// Whether the file was closed (summary and metadata written); `false` after a crash.
    pub complete: bool,
    /// Why it was closed, from its metadata (`None`: not closed, or closed by an older
    /// station that did not say).
    pub end: Option<SessionEnd>,
    /// Whether a recorder holds it open now (only ever for a file not closed).
    pub being_written: bool,
    /// Whether its recorder saw two publishers under the robot's id (from the metadata).
    pub duplicate_robot_id: bool,
}

impl SessionInfo {
    /// Duration between the first and last message (s).
    pub fn duration_s(&self) -> f64 {
        self.span_ns.1.saturating_sub(self.span_ns.0) as f64 / 1e9
    }
}

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// It is not an MCAP file (or not even its start is readable).
    #[error("{path} is not a readable MCAP file: {detail}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        detail: String,
    },
}

/// The robot a recorder's channel `/robot/<id>/…` belongs to; empty for another topic.
pub(crate) fn robot_of_topic(topic: &str) -> &str {
    topic
        .strip_prefix("/robot/")
        .and_then(|r| r.split('/').next())
        .unwrap_or_default()
}

/// Reads `path`'s summary, or scans it when it has none.
pub fn inspect(path: &Path) -> Result<SessionInfo, InspectError> {
    let bytes = std::fs::read(path).map_err(|source| InspectError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let not_mcap = |e: mcap::McapError| InspectError::NotMcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(InspectError::NotMcap {
            path: path.to_path_buf(),
            detail: "it does not start with the MCAP magic bytes".into(),
        });
    }
    let mut info = SessionInfo {
        path: path.to_path_buf(),
        robot: String::new(),
        span_ns: (0, 0),
        messages: BTreeMap::new(),
        gaps: BTreeMap::new(),
        complete: false,
        end: None,
        being_written: false,
        duplicate_robot_id: false,
    };
    // A file cut short has no footer: the summary read fails, the scan below takes over.
    if let Ok(Some(summary)) = mcap::Summary::read(&bytes) {
        if let Some(stats) = &summary.stats {
            info.span_ns = (stats.message_start_time, stats.message_end_time);
            for (id, n) in &stats.channel_message_counts {
                if let Some(ch) = summary.channels.get(id) {
                    info.messages.insert(ch.topic.clone(), *n);
                }
            }
        }
        for idx in &summary.metadata_indexes {
            if idx.name != SESSION_METADATA {
                continue;
            }
            let md = mcap::read::metadata(&bytes, idx).map_err(not_mcap)?;
            for (k, v) in md.metadata {
                if let Some(topic) = k.strip_prefix("gaps.") {
                    info.gaps.insert(topic.to_string(), v.parse().unwrap_or(0));
                } else if k == "robot" {
                    info.robot = v;
                } else if k == END_KEY {
                    info.end = SessionEnd::parse(&v);
                } else if k == super::DUPLICATE_KEY {
                    info.duplicate_robot_id = v == "true";
                }
            }
            info.complete = true;
        }
        if info.complete {
            return Ok(info);
        }
    }
    info.being_written = end::being_written(path).map_err(|source| InspectError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(not_mcap)?;
    let mut first = u64::MAX;
    let mut last = 0;
    for m in stream {
        // The first unreadable record is where the crash cut the file.
        let Ok(m) = m else { break };
        first = first.min(m.log_time);
        last = last.max(m.log_time);
        if info.robot.is_empty() {
            info.robot = robot_of_topic(&m.channel.topic).to_string();
        }
        *info.messages.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    if last > 0 {
        info.span_ns = (first, last);
    }
    Ok(info)
}
