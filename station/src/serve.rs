//! `agile-station serve`: joins Zenoh, follows the fleet through liveliness tokens, and records
//! every robot's session to its own MCAP file (a session opens when the robot's token appears,
//! or with its first message, and closes a second after the token goes — so messages still in
//! flight land in it — when the file rotates, or when the station stops).

use crate::recorder::{RecorderOptions, SessionSummary, SessionWriter};
use agile_shared::config::{RecorderConfig, ZenohConfig};
use agile_shared::keyexpr::{all_alive, all_robots, parse_key, RobotId, Topic};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::sync::watch;
use zenoh::sample::SampleKind;

/// Why the service could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The Zenoh configuration was refused.
    #[error("zenoh config `{key}`: {detail}")]
    Config {
        /// The key.
        key: String,
        /// Zenoh's reason.
        detail: String,
    },
    /// Zenoh failed (opening, declaring).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The recordings folder could not be made.
    #[error("creating the recordings folder {path}: {source}")]
    Dir {
        /// The folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A session file failed.
    #[error(transparent)]
    Recorder(#[from] crate::recorder::RecorderError),
}

/// The Zenoh configuration `cfg` describes.
pub fn zenoh_config(cfg: &ZenohConfig) -> Result<zenoh::Config, ServeError> {
    let mut z = match &cfg.config_file {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| ServeError::Config {
            key: path.display().to_string(),
            detail: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    for (key, value) in cfg.json5_entries() {
        z.insert_json5(key, &value)
            .map_err(|e| ServeError::Config {
                key: key.to_string(),
                detail: e.to_string(),
            })?;
    }
    Ok(z)
}

struct Open {
    writer: SessionWriter,
    opened: Instant,
    since_size_check: u64,
}

/// The recorder side of the service: one open session per robot.
struct Sessions {
    cfg: RecorderConfig,
    open: BTreeMap<RobotId, Open>,
    /// Robots whose token went: their files close after [`CLOSE_GRACE`], so messages still in
    /// flight land in the same session.
    closing: BTreeMap<RobotId, Instant>,
    closed: Vec<SessionSummary>,
}

/// How long a session stays open after its robot's token went.
const CLOSE_GRACE: Duration = Duration::from_secs(1);

fn epoch_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Sessions {
    fn open(&mut self, robot: &RobotId) -> Result<(), ServeError> {
        if self.open.contains_key(robot) {
            return Ok(());
        }
        let path = self
            .cfg
            .dir
            .join(format!("{robot}-{}.mcap", epoch_ns() / 1_000_000));
        let writer = SessionWriter::create(&path, robot.clone(), RecorderOptions::from(&self.cfg))?;
        tracing::info!("recording {robot} to {}", path.display());
        self.open.insert(
            robot.clone(),
            Open {
                writer,
                opened: Instant::now(),
                since_size_check: 0,
            },
        );
        Ok(())
    }

    fn close_due(&mut self) -> Result<(), ServeError> {
        let due: Vec<RobotId> = self
            .closing
            .iter()
            .filter(|(_, t)| t.elapsed() >= CLOSE_GRACE)
            .map(|(r, _)| r.clone())
            .collect();
        for r in due {
            self.close(&r)?;
        }
        Ok(())
    }

    fn close(&mut self, robot: &RobotId) -> Result<(), ServeError> {
        self.closing.remove(robot);
        if let Some(o) = self.open.remove(robot) {
            let s = o.writer.finish()?;
            let n: u64 = s.messages.values().sum();
            let gaps: u64 = s.gaps.values().sum();
            tracing::info!(
                "closed {}: {n} messages, {gaps} lost on the way, {} malformed",
                s.path.display(),
                s.rejected
            );
            self.closed.push(s);
        }
        Ok(())
    }

    fn record(
        &mut self,
        robot: &RobotId,
        topic: Topic,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Result<(), ServeError> {
        self.open(robot)?;
        let rotate_after = Duration::from_secs(self.cfg.rotate_minutes * 60);
        let rotate_bytes = self.cfg.rotate_mib * 1024 * 1024;
        let Some(o) = self.open.get_mut(robot) else {
            return Ok(());
        };
        if let Err(e) = o.writer.record(topic, payload, attachment, epoch_ns()) {
            match e {
                crate::recorder::RecordError::Malformed { .. } => tracing::warn!("{robot}: {e}"),
                crate::recorder::RecordError::Write(w) => return Err(w.into()),
            }
        }
        o.since_size_check += 1;
        let mut rotate = self.cfg.rotate_minutes > 0 && o.opened.elapsed() >= rotate_after;
        if rotate_bytes > 0 && o.since_size_check >= 500 {
            o.since_size_check = 0;
            rotate |= std::fs::metadata(o.writer.path()).is_ok_and(|m| m.len() >= rotate_bytes);
        }
        if rotate {
            self.close(robot)?;
            self.open(robot)?;
        }
        Ok(())
    }
}

/// Serves until `stop` turns true; returns the sessions recorded (all closed).
pub async fn serve(
    zenoh_cfg: &ZenohConfig,
    recorder: &RecorderConfig,
    mut stop: watch::Receiver<bool>,
) -> Result<Vec<SessionSummary>, ServeError> {
    std::fs::create_dir_all(&recorder.dir).map_err(|source| ServeError::Dir {
        path: recorder.dir.clone(),
        source,
    })?;
    let z = |e: zenoh::Error| ServeError::Zenoh(e.to_string());
    let session = zenoh::open(zenoh_config(zenoh_cfg)?).await.map_err(z)?;
    let alive = session
        .liveliness()
        .declare_subscriber(all_alive())
        .history(true)
        .await
        .map_err(z)?;
    let samples = session.declare_subscriber(all_robots()).await.map_err(z)?;
    let mut sessions = Sessions {
        cfg: recorder.clone(),
        open: BTreeMap::new(),
        closing: BTreeMap::new(),
        closed: Vec::new(),
    };
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    tracing::info!("station serving: recording to {}", recorder.dir.display());
    let result = loop {
        tokio::select! {
            _ = stop.changed() => break Ok(()),
            _ = tick.tick() => {
                if let Err(e) = sessions.close_due() {
                    break Err(e);
                }
            }
            t = alive.recv_async() => {
                let Ok(t) = t else { break Ok(()) };
                let Ok((robot, _)) = parse_key(t.key_expr().as_str()) else { continue };
                let r = match t.kind() {
                    SampleKind::Put => {
                        tracing::info!("robot {robot} appeared");
                        sessions.closing.remove(&robot);
                        sessions.open(&robot)
                    }
                    SampleKind::Delete => {
                        tracing::info!("robot {robot} went away");
                        sessions.closing.insert(robot, Instant::now());
                        Ok(())
                    }
                };
                if let Err(e) = r {
                    break Err(e);
                }
            }
            s = samples.recv_async() => {
                let Ok(s) = s else { break Ok(()) };
                let key = s.key_expr().as_str();
                let (robot, topic) = match parse_key(key) {
                    Ok(p) => p,
                    Err(e) => {
                        tracing::warn!("ignoring a sample: {e}");
                        continue;
                    }
                };
                let payload = s.payload().to_bytes();
                let attachment = s.attachment().map(|a| a.to_bytes());
                if let Err(e) = sessions.record(&robot, topic, &payload, attachment.as_deref()) {
                    break Err(e);
                }
            }
        }
    };
    let robots: Vec<RobotId> = sessions.open.keys().cloned().collect();
    for r in robots {
        sessions.close(&r)?;
    }
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    result.map(|()| sessions.closed)
}
