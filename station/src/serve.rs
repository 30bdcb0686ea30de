//! `agile-station serve`: joins Zenoh, follows the fleet through liveliness tokens, and records
//! every robot's session to its own MCAP file (a session opens when the robot's token appears,
//! or with its first message, and closes a second after the token goes — so messages still in
//! flight land in it — when the file rotates, or when the station stops). With
//! `[recorder] split = "task"` each task gets its own file, from its start event to its outcome. Beside each MCAP the
//! session's Rerun dashboard is drawn (live and/or `.rrd`, as `[rerun]` says); a failing viewer
//! is logged and dropped, never allowed to cost the recording.

use crate::recorder::seq_gaps::SeqGaps;
use crate::recorder::{RecorderOptions, SessionEnd, SessionSummary, SessionWriter};
use crate::viz::{Visualizer, VizCounts};
use agile_shared::config::{RecorderConfig, RerunConfig, SessionSplit, StationConfig, ZenohConfig};
use agile_shared::keyexpr::{all_alive, all_robots, parse_key, RobotId, Topic};
use agile_shared::wire::{EventKind, EventMsg};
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
    /// A `[zenoh.tls]` file is missing or unreadable.
    #[error(transparent)]
    TlsFile(#[from] agile_shared::config::TlsFileError),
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

/// The Zenoh configuration `cfg` describes for a station (its access control is a station's),
/// after logging what is unsafe about it.
pub fn zenoh_config(cfg: &ZenohConfig) -> Result<zenoh::Config, ServeError> {
    for w in cfg.warnings() {
        tracing::warn!("{w}");
    }
    if let Some(tls) = &cfg.tls {
        tls.check_files()?;
    }
    let mut z = match &cfg.config_file {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| ServeError::Config {
            key: path.display().to_string(),
            detail: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    for (key, value) in cfg.json5_entries(agile_shared::config::Node::Station) {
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
    viz: Option<Visualizer>,
    rrd: Option<PathBuf>,
    opened: Instant,
    since_size_check: u64,
}

/// One recorded session.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// The MCAP file's summary.
    pub mcap: SessionSummary,
    /// The `.rrd` written beside it, if any.
    pub rrd: Option<PathBuf>,
    /// What the dashboard drew, if it ran to the end.
    pub drawn: Option<VizCounts>,
}

/// The recorder side of the service: one open session per robot.
struct Sessions {
    cfg: RecorderConfig,
    rerun: RerunConfig,
    open: BTreeMap<RobotId, Open>,
    /// Robots whose token went: their files close after [`CLOSE_GRACE`], so messages still in
    /// flight land in the same session.
    closing: BTreeMap<RobotId, Instant>,
    closed: Vec<Recorded>,
    /// Where each robot's last file ended its sequences: its next file counts what was lost
    /// in between (a partition, the robot away) as that file's gaps.
    sequences: BTreeMap<RobotId, SeqGaps>,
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
        self.open_named(robot, None)
    }

    /// Opens `robot`'s session unless one is open; `task` names a task's own file.
    fn open_named(&mut self, robot: &RobotId, task: Option<u64>) -> Result<(), ServeError> {
        if self.open.contains_key(robot) {
            return Ok(());
        }
        let ms = epoch_ns() / 1_000_000;
        let name = match task {
            Some(id) => format!("{robot}-task{id}-{ms}"),
            None => format!("{robot}-{ms}"),
        };
        let path = self.cfg.dir.join(format!("{name}.mcap"));
        let mut writer =
            SessionWriter::create(&path, robot.clone(), RecorderOptions::from(&self.cfg))?;
        if let Some(seq) = self.sequences.get(robot) {
            writer.continue_from(seq.clone());
        }
        tracing::info!("recording {robot} to {}", path.display());
        let rrd = self.rerun.rrd_dir.join(format!("{name}.rrd"));
        let viz = match Visualizer::open(
            &name,
            &self.rerun,
            Some(&rrd),
            &agile_sim::scene::cell_camera(),
        ) {
            Ok(v) => v,
            Err(e) => {
                tracing::warn!("{robot}: no Rerun dashboard for this session: {e}");
                None
            }
        };
        let rrd = viz
            .as_ref()
            .and_then(|v| v.rrd_path().map(|p| p.to_path_buf()));
        self.open.insert(
            robot.clone(),
            Open {
                writer,
                viz,
                rrd,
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
            let end = self
                .open
                .get(&r)
                .map_or(SessionEnd::RobotLost, |o| o.writer.robot_left());
            self.close(&r, end)?;
        }
        Ok(())
    }

    fn close(&mut self, robot: &RobotId, end: SessionEnd) -> Result<(), ServeError> {
        self.closing.remove(robot);
        if let Some(o) = self.open.remove(robot) {
            let drawn = o.viz.and_then(|v| match v.finish(Duration::from_secs(5)) {
                Ok(c) => Some(c),
                Err(e) => {
                    tracing::warn!("{robot}: flushing the Rerun dashboard: {e}");
                    None
                }
            });
            self.sequences.insert(robot.clone(), o.writer.sequences());
            let s = o.writer.finish(end)?;
            let n: u64 = s.messages.values().sum();
            let gaps: u64 = s.gaps.values().sum();
            tracing::info!(
                "closed {} ({}): {n} messages, {gaps} lost on the way, {} malformed{}",
                s.path.display(),
                end.as_str(),
                s.rejected,
                if s.duplicate_robot_id {
                    "; TWO PUBLISHERS shared the robot id"
                } else {
                    ""
                }
            );
            self.closed.push(Recorded {
                mcap: s,
                rrd: o.rrd,
                drawn,
            });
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
        let task_edge = match (self.cfg.split, topic) {
            (SessionSplit::Task, Topic::Event) => task_boundary(payload),
            _ => None,
        };
        if let Some(TaskBoundary::Start(id)) = task_edge {
            // The task gets a file of its own from its first message.
            self.close(robot, SessionEnd::Rotated)?;
            self.open_named(robot, Some(id))?;
        }
        self.open(robot)?;
        let rotate_after = Duration::from_secs(self.cfg.rotate_minutes * 60);
        let rotate_bytes = self.cfg.rotate_mib * 1024 * 1024;
        let Some(o) = self.open.get_mut(robot) else {
            return Ok(());
        };
        match o.writer.record(topic, payload, attachment, epoch_ns()) {
            Ok(()) => {
                if let Some(v) = &mut o.viz {
                    if let Err(e) = v.on_wire(topic, payload, attachment) {
                        tracing::warn!("{robot}: Rerun dashboard dropped for this session: {e}");
                        o.viz = None;
                    }
                }
            }
            Err(crate::recorder::RecordError::Malformed { topic, detail }) => {
                tracing::warn!("{robot}: dropping a malformed {topic} message: {detail}")
            }
            Err(crate::recorder::RecordError::Write(w)) => return Err(w.into()),
        }
        o.since_size_check += 1;
        let mut rotate = self.cfg.rotate_minutes > 0 && o.opened.elapsed() >= rotate_after;
        if rotate_bytes > 0 && o.since_size_check >= 500 {
            o.since_size_check = 0;
            rotate |= std::fs::metadata(o.writer.path()).is_ok_and(|m| m.len() >= rotate_bytes);
        }
        if rotate {
            self.close(robot, SessionEnd::Rotated)?;
            self.open(robot)?;
        }
        if let Some(TaskBoundary::End) = task_edge {
            // The outcome is the task file's last message; what follows opens the next file.
            self.close(robot, SessionEnd::TaskEnded)?;
        }
        Ok(())
    }
}

enum TaskBoundary {
    Start(u64),
    End,
}

/// Whether an event message starts or ends a task.
fn task_boundary(payload: &[u8]) -> Option<TaskBoundary> {
    match agile_shared::wire::decode::<EventMsg>(payload).ok()?.event {
        EventKind::TaskStarted { task_id, .. } => Some(TaskBoundary::Start(task_id)),
        EventKind::Outcome { .. } => Some(TaskBoundary::End),
        _ => None,
    }
}

/// Serves until `stop` turns true; returns the sessions recorded (all closed).
pub async fn serve(
    cfg: &StationConfig,
    mut stop: watch::Receiver<bool>,
) -> Result<Vec<Recorded>, ServeError> {
    let (zenoh_cfg, recorder) = (&cfg.zenoh, &cfg.recorder);
    std::fs::create_dir_all(&recorder.dir).map_err(|source| ServeError::Dir {
        path: recorder.dir.clone(),
        source,
    })?;
    // What a station killed before this one left cut short becomes readable again.
    for r in crate::recorder::repair::recover_dir(&recorder.dir) {
        match r {
            Ok(r) => tracing::warn!(
                "repaired {}, cut short by an earlier station: {} messages kept; the original is {}",
                r.path.display(),
                r.messages,
                r.original.display()
            ),
            Err(e) => tracing::warn!("not recovered: {e}"),
        }
    }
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
        rerun: cfg.rerun.clone(),
        open: BTreeMap::new(),
        closing: BTreeMap::new(),
        closed: Vec::new(),
        sequences: BTreeMap::new(),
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
        let closed = sessions.close(&r, SessionEnd::StationStopped);
        match (&result, closed) {
            (_, Ok(())) => {}
            (Ok(()), Err(e)) => return Err(e),
            // The first failure is the one to report (a full disk fails every close after
            // it); what was flushed before it stays readable (`sessions --repair`).
            (Err(_), Err(e)) => tracing::warn!("closing {r}'s session after the failure: {e}"),
        }
    }
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    result.map(|()| sessions.closed)
}
