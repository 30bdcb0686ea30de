//! Repairing a session file cut short (its station SIGKILLed, its disk full): every message
//! still readable is written into a new file with a summary and the session metadata, so
//! standard MCAP readers (indexed, seeking ones too) open it. The original is kept beside it.
//!
//! What is readable is what the recorder flushed: whole chunks up to the first record the cut
//! left incomplete (the recorder closes a chunk every `flush_ms`, so about that much is lost).

use super::end::{self, SessionEnd};
use super::seq_gaps::SeqGaps;
use super::SESSION_METADATA;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What a repair wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repaired {
    /// The repaired file (the original's path).
    pub path: PathBuf,
    /// Where the original now is (`<file>.cut`).
    pub original: PathBuf,
    /// Messages recovered.
    pub messages: u64,
    /// First and last recovered receive times (ns since the epoch); zeros when none.
    pub span_ns: (u64, u64),
}

/// Why a file was not repaired.
#[derive(Debug, thiserror::Error)]
pub enum RepairError {
    /// Reading, writing or renaming failed.
    #[error("repairing {path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not an MCAP file at all.
    #[error("{path} is not an MCAP file: {detail}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        detail: String,
    },
    /// The file was closed properly: nothing to repair.
    #[error(
        "{path} was closed properly (it has its summary and session metadata): nothing to repair"
    )]
    Closed {
        /// The file.
        path: PathBuf,
    },
    /// A recorder is writing it now.
    #[error(
        "{path} is being written by a running recorder: stop it first, or leave the file to it"
    )]
    BeingWritten {
        /// The file.
        path: PathBuf,
    },
    /// Writing the repaired copy failed.
    #[error("writing the repaired copy of {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        source: mcap::McapError,
    },
}

/// Whether `bytes` hold a properly closed session (a summary with the session metadata).
pub fn is_closed(bytes: &[u8]) -> bool {
    matches!(mcap::Summary::read(bytes), Ok(Some(s))
        if s.metadata_indexes.iter().any(|i| i.name == SESSION_METADATA))
}

/// The wire topic (one of [`super::seq_gaps::TOPICS`]) whose `seq` a channel's schema carries.
fn seq_topic(schema: &str) -> Option<&'static str> {
    Some(match schema {
        "agile.State" => "state",
        "agile.Anchor" => "anchor",
        "agile.CameraFrameMeta" => "camera/color",
        "agile.DepthFrameMeta" => "camera/depth",
        "agile.Event" => "event",
        "agile.Metrics" => "metrics",
        "agile.Shadow" => "shadow",
        _ => return None,
    })
}

/// Repairs `path` in place: the readable messages into `<file>.repairing`, which then takes
/// the file's name, the original kept as `<file>.cut`.
pub fn repair(path: &Path) -> Result<Repaired, RepairError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| RepairError::Io { path: p, source }
    };
    if end::being_written(path).map_err(io(path))? {
        return Err(RepairError::BeingWritten {
            path: path.to_path_buf(),
        });
    }
    let bytes = std::fs::read(path).map_err(io(path))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RepairError::NotMcap {
            path: path.to_path_buf(),
            detail: "it does not start with the MCAP magic bytes".into(),
        });
    }
    if is_closed(&bytes) {
        return Err(RepairError::Closed {
            path: path.to_path_buf(),
        });
    }
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| RepairError::NotMcap {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
    let tmp = with_suffix(path, "repairing");
    let write_err = |source| RepairError::Write {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(&tmp).map_err(io(&tmp))?;
    let mut out = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(BufWriter::new(file))
        .map_err(write_err)?;
    let (mut schemas, mut channels) = (BTreeSet::new(), BTreeSet::new());
    let mut gaps = SeqGaps::default();
    let mut robot = String::new();
    let (mut n, mut first, mut last) = (0u64, u64::MAX, 0u64);
    for m in stream {
        // The first unreadable record is where the cut is.
        let Ok(m) = m else { break };
        let ch = &m.channel;
        let schema_id = match &ch.schema {
            Some(s) => {
                if schemas.insert(s.id) {
                    out.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)
                        .map_err(write_err)?;
                }
                if let Some(t) = seq_topic(&s.name) {
                    if let Some(seq) = serde_json::from_slice::<serde_json::Value>(&m.data)
                        .ok()
                        .and_then(|v| v.get("seq").and_then(serde_json::Value::as_u64))
                    {
                        gaps.track(t, seq);
                    }
                }
                s.id
            }
            None => 0,
        };
        if channels.insert(ch.id) {
            out.add_channel_with_id(
                ch.id,
                schema_id,
                &ch.topic,
                &ch.message_encoding,
                &ch.metadata,
            )
            .map_err(write_err)?;
            if robot.is_empty() {
                robot = super::inspect::robot_of_topic(&ch.topic).to_string();
            }
        }
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch.id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
        .map_err(write_err)?;
        n += 1;
        first = first.min(m.log_time);
        last = last.max(m.log_time);
    }
    let mut md: BTreeMap<String, String> = gaps.metadata().collect();
    md.insert("robot".into(), robot);
    md.insert(end::END_KEY.into(), SessionEnd::Repaired.as_str().into());
    out.write_metadata(&mcap::records::Metadata {
        name: SESSION_METADATA.into(),
        metadata: md,
    })
    .map_err(write_err)?;
    out.finish().map_err(write_err)?;
    let file = out.into_inner().into_inner().map_err(|e| RepairError::Io {
        path: tmp.clone(),
        source: e.into_error(),
    })?;
    file.sync_all().map_err(io(&tmp))?;
    let original = with_suffix(path, "cut");
    std::fs::rename(path, &original).map_err(io(path))?;
    std::fs::rename(&tmp, path).map_err(io(&tmp))?;
    Ok(Repaired {
        path: path.to_path_buf(),
        original,
        messages: n,
        span_ns: if n > 0 { (first, last) } else { (0, 0) },
    })
}

/// Repairs every session file in `dir` that was cut short, as a station does when it starts:
/// files that end in the MCAP magic (closed) are not read, files a recorder holds are left to
/// it. One result per file attempted.
pub fn recover_dir(dir: &Path) -> Vec<Result<Repaired, RepairError>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .filter(|p| !ends_with_magic(p))
        .collect();
    files.sort();
    files
        .iter()
        .filter(|p| end::being_written(p).is_ok_and(|w| !w))
        .map(|p| repair(p))
        .collect()
}

/// Whether the file's last bytes are the MCAP magic, as a closed file's are.
fn ends_with_magic(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let n = mcap::MAGIC.len();
    let mut tail = vec![0u8; n];
    File::open(path)
        .and_then(|mut f| {
            f.seek(SeekFrom::End(-(n as i64)))?;
            f.read_exact(&mut tail)
        })
        .is_ok_and(|()| tail == mcap::MAGIC)
}

/// `a/b.mcap` → `a/b.mcap.<suffix>`.
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".");
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_counted_topic_has_its_schema() {
        let mapped: Vec<&str> = [
            "agile.State",
            "agile.Anchor",
            "agile.CameraFrameMeta",
            "agile.DepthFrameMeta",
            "agile.Event",
            "agile.Metrics",
            "agile.Shadow",
        ]
        .into_iter()
        .filter_map(seq_topic)
        .collect();
        assert_eq!(mapped, super::super::seq_gaps::TOPICS);
        assert_eq!(seq_topic("foxglove.Log"), None);
    }
}
