//! The edge's side of the wire, on tokio: publishes what the agent's threads queued (state at the
//! control rate, anchors at the perception rate, JPEG colour frames, events, 1 Hz metrics),
//! holds the liveliness token, and answers the `cmd` queryable.
//!
//! It only pops the agent's drop-oldest queues: a slow network costs telemetry messages (counted
//! as gaps by the receiver through `seq`), never a control deadline.

mod commands;
mod frames;

use super::events::to_wire;
use super::late_log::LateLog;
use super::session::NetError;
use crate::agent::realtime::AgentHandle;
use crate::agent::sync::StateSample;
use crate::deploy::Deployer;
use crate::drivers::{CellOperator, CellRecovery};
use crate::servo::timing::{epoch_ns, monotonic_ns};
use agile_shared::config::SafetyConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorMsg, EventMsg, GripperState, Header, MetricsMsg, Pose, StateMsg, WireMessage,
    Wrench,
};
use agile_vision::camera::MountedCamera;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use zenoh::pubsub::Publisher;
use zenoh::query::Query;
use zenoh::Session;

/// How often the queues are drained (s): one control period at 50 Hz.
const FLUSH_S: f64 = 0.02;

/// What the link needs to know besides the agent.
pub struct LinkSettings {
    /// This robot.
    pub robot: RobotId,
    /// The camera calibration, for the frames' metadata.
    pub camera: MountedCamera,
    /// Sets the cell up for `start_task` where the cell has an operator (the simulator puts the
    /// part named down); `None` on a cell where a person does.
    pub operator: Option<Box<dyn CellOperator>>,
    /// The controller's recovery steps (a UR's dashboard), where the cell has them; `None` for
    /// the in-process simulated cell.
    pub recovery: Option<Box<dyn CellRecovery>>,
    /// Goals outside this box are refused.
    pub safety: SafetyConfig,
    /// The force the controller closes the gripper with (N), reported while it holds a part.
    pub grip_force_n: f64,
    /// Every how many control states one is published (`telemetry.state_decimation`, ≥ 1).
    pub state_decimation: u32,
    /// Checks and swaps deployed models.
    pub deployer: Arc<Deployer>,
    /// The task in flight on disk (`[task] journal`).
    pub journal: super::journal::Journal,
}

/// Messages published, per topic suffix.
pub type SentCounts = BTreeMap<&'static str, u64>;

struct Publishers {
    state: Publisher<'static>,
    anchor: Publisher<'static>,
    camera: Publisher<'static>,
    depth: Publisher<'static>,
    event: Publisher<'static>,
    metrics: Publisher<'static>,
    shadow: Publisher<'static>,
}

struct Link {
    pubs: Publishers,
    handle: AgentHandle,
    s: LinkSettings,
    /// Added to the agent's monotonic stamps to get Unix-epoch nanoseconds.
    epoch_offset_ns: i128,
    seq: SentCounts,
    task_id: u64,
    task_started_ns: u64,
    last_state: Option<StateSample>,
    /// When (ns, monotonic) a request that sets the arm moving was accepted, until a state the
    /// control thread stamped after it shows what it did: till then the arm counts as busy, so
    /// a second `start_task` or a `home` right behind one is refused, not answered "ok" and
    /// dropped.
    moving_since: Option<u64>,
    /// Control states popped so far: the decimation's phase.
    states_seen: u64,
    late: LateLog,
    /// The task an earlier run left without an outcome, until reported.
    interrupted: Option<super::journal::InFlight>,
    /// Tells, until then, whether another process subscribes to this robot's events.
    remote_probe: Option<Publisher<'static>>,
    /// Whether a remote subscriber took the shadow's reports at the last flush.
    shadow_recorded: bool,
}

/// How long an interrupted task's report waits for a subscriber before it is published anyway.
const INTERRUPTED_WAIT: Duration = Duration::from_secs(30);

/// Serves the agent behind `handle` on `session` until `stop` turns true; returns what was sent.
pub async fn serve(
    session: &Session,
    handle: AgentHandle,
    s: LinkSettings,
    mut stop: watch::Receiver<bool>,
) -> Result<SentCounts, NetError> {
    let declare = |what: &'static str, key: &str| {
        let key = key.to_string();
        move |e: zenoh::Error| NetError::Declare {
            what,
            key,
            detail: e.to_string(),
        }
    };
    let publisher = |t: Topic| {
        let key = s.robot.key(t);
        async move {
            // Block, not zenoh's default drop: what the station records must all arrive (a
            // full queue of a congested link waits here, in the link's task, never in the
            // control thread; the agent's own queues drop their oldest meanwhile, and the
            // recorder counts those as gaps). Measured with 32 cells: docs/fleet.md.
            session
                .declare_publisher(key.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .await
                .map_err(|e| NetError::Declare {
                    what: "publisher",
                    key,
                    detail: e.to_string(),
                })
        }
    };
    let pubs = Publishers {
        state: publisher(Topic::State).await?,
        anchor: publisher(Topic::Anchor).await?,
        camera: publisher(Topic::CameraColor).await?,
        depth: publisher(Topic::CameraDepth).await?,
        event: publisher(Topic::Event).await?,
        metrics: publisher(Topic::Metrics).await?,
        // Remote subscribers only: whether one matches tells a shadow that a station records
        // its reports, and this process's own subscribers (the run's log) record nothing.
        shadow: {
            let key = s.robot.key(Topic::Shadow);
            session
                .declare_publisher(key.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .allowed_destination(zenoh::sample::Locality::Remote)
                .await
                .map_err(declare("publisher", &key))?
        },
    };
    let alive = s.robot.key(Topic::Alive);
    let _token = session
        .liveliness()
        .declare_token(alive.clone())
        .await
        .map_err(declare("liveliness token", &alive))?;
    let queryable = |t: Topic| {
        let key = s.robot.key(t);
        async move {
            let q = session
                .declare_queryable(key.clone())
                .await
                .map_err(declare("queryable", &key))?;
            Ok::<_, NetError>((key, q))
        }
    };
    let (cmd_key, cmd) = queryable(Topic::Cmd).await?;
    let (model_key, model) = queryable(Topic::Model).await?;
    let (estop_key, estop) = queryable(Topic::EStop).await?;
    let (frame_key, frame) = queryable(Topic::Frame).await?;
    let epoch_offset_ns = i128::from(epoch_ns()) - i128::from(monotonic_ns());
    let mut link = Link {
        pubs,
        handle,
        s,
        epoch_offset_ns,
        seq: SentCounts::new(),
        task_id: 0,
        task_started_ns: 0,
        last_state: None,
        moving_since: None,
        states_seen: 0,
        late: LateLog::default(),
        interrupted: None,
        remote_probe: None,
        shadow_recorded: false,
    };
    tracing::info!("serving {} on zenoh", link.s.robot);
    link.interrupted = link.s.journal.take().unwrap_or_else(|e| {
        tracing::warn!("{e}");
        None
    });
    if let Some(t) = &link.interrupted {
        tracing::error!(
            "task {} on {} did not finish: this edge stopped during it; reporting it as \
             interrupted once a recorder listens",
            t.task_id,
            t.part
        );
        link.task_id = t.task_id;
        // Subscribers in other processes only: this process hears its own events (the run's
        // log), which is no recorder.
        link.remote_probe = session
            .declare_publisher(link.s.robot.key(Topic::Event))
            .allowed_destination(zenoh::sample::Locality::Remote)
            .await
            .ok();
    }
    let since = tokio::time::Instant::now();
    let mut flush = tokio::time::interval(Duration::from_secs_f64(FLUSH_S));
    flush.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    // The first metrics message after the first full second, when the loop's first window closed.
    let mut metrics = tokio::time::interval_at(
        tokio::time::Instant::now() + Duration::from_secs(1),
        Duration::from_secs(1),
    );
    metrics.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            q = cmd.recv_async() => match q {
                Ok(q) => {
                    if addressed_to(&q, &cmd_key).await {
                        link.answer(q).await;
                    }
                }
                Err(_) => break,
            },
            q = estop.recv_async() => match q {
                Ok(q) => {
                    if addressed_to(&q, &estop_key).await {
                        link.answer_estop(q).await;
                    }
                }
                Err(_) => break,
            },
            q = frame.recv_async() => match q {
                Ok(q) => {
                    if addressed_to(&q, &frame_key).await {
                        let shared = link.handle.shared().clone();
                        tokio::spawn(super::frame_query::answer_frame(q, shared, link.s.camera));
                    }
                }
                Err(_) => break,
            },
            q = model.recv_async() => match q {
                Ok(q) => {
                    if addressed_to(&q, &model_key).await {
                        let deployer = link.s.deployer.clone();
                        tokio::spawn(super::model_query::answer_deploy(q, deployer));
                    }
                }
                Err(_) => break,
            },
            _ = flush.tick() => {
                link.flush().await;
                link.report_interrupted(since.elapsed()).await;
            }
            _ = metrics.tick() => link.metrics().await,
        }
    }
    link.flush().await;
    // The last word, before the liveliness token goes: a recorder tells an edge that stopped
    // from one that died (whose token goes without it).
    let event = agile_shared::wire::EventKind::Shutdown {
        reason: "stopped".into(),
    };
    link.put_info_event(monotonic_ns(), event).await;
    Ok(link.seq)
}

/// Whether `q` asks this robot by its own key; a wildcard (`agile/robot/*/cmd`, `agile/**`)
/// is refused with an error reply and not acted on: one query must not command a fleet, and a
/// reply can only name one robot.
async fn addressed_to(q: &Query, own: &str) -> bool {
    if q.key_expr().as_str() == own {
        return true;
    }
    tracing::warn!(
        "refused a query on {}: not this robot's own key",
        q.key_expr()
    );
    let why = format!(
        "refused: {} is a wildcard; this robot answers only on {own} (ask one robot by name)",
        q.key_expr()
    );
    if let Err(e) = q.reply_err(why).await {
        tracing::warn!("replying to a wildcard query: {e}");
    }
    false
}

impl Link {
    fn epoch(&self, mono_ns: u64) -> u64 {
        (i128::from(mono_ns) + self.epoch_offset_ns).max(0) as u64
    }

    /// The next header of `topic` for content stamped `mono_ns`.
    fn header<T: WireMessage>(&mut self, topic: Topic, mono_ns: u64) -> Header {
        let stamp_ns = self.epoch(mono_ns);
        let n = self.seq.entry(topic.suffix()).or_insert(0);
        let h = Header {
            schema: T::SCHEMA,
            stamp_ns,
            seq: *n,
        };
        *n += 1;
        h
    }

    /// Reports the task an earlier run of this edge left without an outcome (it was stopped
    /// mid-task): the fault `edge_restart`, then the task's outcome `interrupted`. Published
    /// once someone subscribes to events (a recorder: published before, it would reach no one),
    /// or after [`INTERRUPTED_WAIT`] since the link came up regardless.
    async fn report_interrupted(&mut self, up_for: Duration) {
        if self.interrupted.is_none() {
            return;
        }
        let heard = match &self.remote_probe {
            Some(p) => p.matching_status().await.is_ok_and(|m| m.matching()),
            None => false,
        };
        if !heard && up_for < INTERRUPTED_WAIT {
            return;
        }
        let Some(t) = self.interrupted.take() else {
            return;
        };
        self.remote_probe = None;
        let now = monotonic_ns();
        let duration_s = self.epoch(now).saturating_sub(t.started_epoch_ns) as f64 / 1e9;
        for (level, event) in [
            (
                agile_shared::wire::Level::Error,
                agile_shared::wire::EventKind::Fault {
                    code: "edge_restart".into(),
                    detail: format!(
                        "task {} on {} was cut by an edge restart; the arm stopped with the \
                         edge (the controller's watchdog) and the part is where it was left",
                        t.task_id, t.part
                    ),
                },
            ),
            (
                agile_shared::wire::Level::Error,
                agile_shared::wire::EventKind::Outcome {
                    task_id: t.task_id,
                    outcome: "interrupted".into(),
                    duration_s,
                },
            ),
        ] {
            self.put_event(now, level, event).await;
        }
    }

    /// Publishes an `info` event the link itself originates, stamped `mono_ns`.
    async fn put_info_event(&mut self, mono_ns: u64, event: agile_shared::wire::EventKind) {
        self.put_event(mono_ns, agile_shared::wire::Level::Info, event)
            .await;
    }

    /// Publishes one event stamped `mono_ns`.
    async fn put_event(
        &mut self,
        mono_ns: u64,
        level: agile_shared::wire::Level,
        event: agile_shared::wire::EventKind,
    ) {
        self.put(
            Topic::Event,
            mono_ns,
            |header| EventMsg {
                header,
                level,
                event,
            },
            None,
        )
        .await;
    }

    /// Publishes the message `make` builds on `topic`; for a camera frame `payload` is the
    /// image file and the message travels as the attachment.
    async fn put<T: WireMessage>(
        &mut self,
        topic: Topic,
        mono_ns: u64,
        make: impl FnOnce(Header) -> T,
        payload: Option<Vec<u8>>,
    ) {
        let msg = make(self.header::<T>(topic, mono_ns));
        let bytes = match wire::encode(&msg) {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!("not publishing a {} message: {e}", topic.suffix());
                return;
            }
        };
        let p = match topic {
            Topic::State => &self.pubs.state,
            Topic::Anchor => &self.pubs.anchor,
            Topic::CameraColor => &self.pubs.camera,
            Topic::CameraDepth => &self.pubs.depth,
            Topic::Event => &self.pubs.event,
            Topic::Shadow => &self.pubs.shadow,
            _ => &self.pubs.metrics,
        };
        let r = match payload {
            Some(image) => p.put(image).attachment(bytes).await,
            None => p.put(bytes).await,
        };
        if let Err(e) = r {
            tracing::warn!("publishing {}: {e}", topic.suffix());
        }
    }

    /// Publishes what the agent's threads queued since the last flush. Each queue is drained
    /// only of what it held when the flush began: at 500 Hz a producer can refill a queue as
    /// fast as it is published, and an unbounded drain would keep this task from answering
    /// `cmd`, ticking metrics and ever seeing the stop signal.
    async fn flush(&mut self) {
        let shared = self.handle.shared().clone();
        for _ in 0..shared.ch.events.len() {
            let Some((at, e)) = shared.ch.events.pop() else {
                break;
            };
            for (level, event) in to_wire(&e, self.task_id, self.task_started_ns, at) {
                if matches!(event, agile_shared::wire::EventKind::Outcome { .. }) {
                    if let Err(e) = self.s.journal.end() {
                        tracing::warn!("{e}");
                    }
                }
                self.put_event(at, level, event).await;
            }
        }
        let every = u64::from(self.s.state_decimation.max(1));
        for _ in 0..shared.ch.telemetry.len() {
            let Some(st) = shared.ch.telemetry.pop() else {
                break;
            };
            self.last_state = Some(st);
            // The control thread reads requests before it stamps a cycle's state.
            if self.moving_since.is_some_and(|t| st.stamp_ns > t) {
                self.moving_since = None;
            }
            let publish = self.states_seen.is_multiple_of(every);
            self.states_seen += 1;
            if !publish {
                continue;
            }
            let force = if st.gripper_object {
                self.s.grip_force_n
            } else {
                0.0
            };
            self.put(
                Topic::State,
                st.stamp_ns,
                |header| state_msg(header, &st, force),
                None,
            )
            .await;
        }
        for _ in 0..shared.anchors.len() {
            let Some(a) = shared.anchors.pop() else {
                break;
            };
            self.put(
                Topic::Anchor,
                a.capture_ns,
                |header| AnchorMsg {
                    header,
                    detection: a.detection,
                    t_inf_us: a.t_inf_us,
                    model_version: a.model_version.to_string(),
                },
                None,
            )
            .await;
        }
        self.flush_shadow().await;
        self.flush_frames().await;
    }

    async fn metrics(&mut self) {
        let shared = self.handle.shared().clone();
        let now = monotonic_ns();
        let control = shared.control.load();
        self.late.window(&control);
        let perception = shared.take_perception_stats();
        let model_version = shared.model_version();
        let uptime_s = now.saturating_sub(shared.start_ns) as f64 / 1e9;
        let shadow = shared.shadow.progress();
        self.put(
            Topic::Metrics,
            now,
            |header| MetricsMsg {
                header,
                control,
                perception,
                model_version,
                uptime_s,
                shadow,
            },
            None,
        )
        .await;
    }
}

fn state_msg(header: Header, s: &StateSample, grip_force_n: f64) -> StateMsg {
    let [w, x, y, z] = s.tcp_quat;
    let [px, py, pz] = s.tcp_m;
    let tcp = Isometry3::from_parts(
        Translation3::new(px, py, pz),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    );
    StateMsg {
        header,
        q_rad: s.q,
        qd_rad_s: s.qd,
        q_cmd_rad: s.q_cmd,
        tcp: Pose::from(&tcp),
        wrench: Wrench {
            force_n: [s.wrench[0], s.wrench[1], s.wrench[2]],
            torque_nm: [s.wrench[3], s.wrench[4], s.wrench[5]],
        },
        gripper: GripperState {
            width_mm: s.gripper_mm,
            force_n: grip_force_n,
            object_detected: s.gripper_object,
        },
        mode: s.mode,
    }
}
