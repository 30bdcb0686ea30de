//! The edge's side of the wire, on tokio: publishes what the agent's threads queued (state at the
//! control rate, anchors at the perception rate, JPEG colour frames, events, 1 Hz metrics),
//! holds the liveliness token, and answers the `cmd` queryable.
//!
//! It only pops the agent's drop-oldest queues: a slow network costs telemetry messages (counted
//! as gaps by the receiver through `seq`), never a control deadline.

use super::events::to_wire;
use super::late_log::LateLog;
use super::session::NetError;
use crate::agent::realtime::{AgentHandle, Request};
use crate::agent::sync::StateSample;
use crate::deploy::Deployer;
use crate::drivers::{CellOperator, CellRecovery};
use crate::servo::timing::{epoch_ns, monotonic_ns};
use agile_shared::config::SafetyConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorMsg, CameraFrameMeta, CmdReply, CmdRequest, Command, EventMsg, GripperState,
    Header, MetricsMsg, Pose, RobotMode, StateMsg, WireMessage, Wrench,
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
}

/// Messages published, per topic suffix.
pub type SentCounts = BTreeMap<&'static str, u64>;

struct Publishers {
    state: Publisher<'static>,
    anchor: Publisher<'static>,
    camera: Publisher<'static>,
    event: Publisher<'static>,
    metrics: Publisher<'static>,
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
}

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
        event: publisher(Topic::Event).await?,
        metrics: publisher(Topic::Metrics).await?,
    };
    let alive = s.robot.key(Topic::Alive);
    let _token = session
        .liveliness()
        .declare_token(alive.clone())
        .await
        .map_err(declare("liveliness token", &alive))?;
    let cmd_key = s.robot.key(Topic::Cmd);
    let cmd = session
        .declare_queryable(cmd_key.clone())
        .await
        .map_err(declare("queryable", &cmd_key))?;
    let model_key = s.robot.key(Topic::Model);
    let model = session
        .declare_queryable(model_key.clone())
        .await
        .map_err(declare("queryable", &model_key))?;
    let frame_key = s.robot.key(Topic::Frame);
    let frame = session
        .declare_queryable(frame_key.clone())
        .await
        .map_err(declare("queryable", &frame_key))?;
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
    };
    tracing::info!("serving {} on zenoh", link.s.robot);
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
            _ = flush.tick() => link.flush().await,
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

    /// Publishes the message `make` builds on `topic`; for a camera frame `jpeg` is the payload
    /// and the message travels as the attachment.
    /// Publishes an `info` event the link itself originates, stamped `mono_ns`.
    async fn put_info_event(&mut self, mono_ns: u64, event: agile_shared::wire::EventKind) {
        let level = agile_shared::wire::Level::Info;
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

    async fn put<T: WireMessage>(
        &mut self,
        topic: Topic,
        mono_ns: u64,
        make: impl FnOnce(Header) -> T,
        jpeg: Option<Vec<u8>>,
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
            Topic::Event => &self.pubs.event,
            _ => &self.pubs.metrics,
        };
        let r = match jpeg {
            Some(jpeg) => p.put(jpeg).attachment(bytes).await,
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
                self.put(
                    Topic::Event,
                    at,
                    |header| EventMsg {
                        header,
                        level,
                        event,
                    },
                    None,
                )
                .await;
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
        for _ in 0..shared.frames.len() {
            let Some(f) = shared.frames.pop() else {
                break;
            };
            let c = &self.s.camera.intrinsics;
            let intrinsics = [c.fx, c.fy, c.cx, c.cy];
            let base_from_camera = Some(Pose::from(&self.s.camera.world_from_camera));
            self.put(
                Topic::CameraColor,
                f.capture_ns,
                |header| CameraFrameMeta {
                    header,
                    width: f.width,
                    height: f.height,
                    encoding: "jpeg".into(),
                    intrinsics,
                    base_from_camera,
                },
                Some(f.jpeg),
            )
            .await;
        }
    }

    async fn metrics(&mut self) {
        let shared = self.handle.shared().clone();
        let now = monotonic_ns();
        let control = shared.control.load();
        self.late.window(&control);
        let perception = shared.take_perception_stats();
        let model_version = shared.model_version();
        let uptime_s = now.saturating_sub(shared.start_ns) as f64 / 1e9;
        self.put(
            Topic::Metrics,
            now,
            |header| MetricsMsg {
                header,
                control,
                perception,
                model_version,
                uptime_s,
            },
            None,
        )
        .await;
    }

    async fn answer(&mut self, q: Query) {
        let bytes = q.payload().map(|p| p.to_bytes().into_owned());
        let req = bytes.as_deref().map(wire::decode_cmd);
        if let Some(Ok(CmdRequest {
            command: Command::RollbackModel,
            ..
        })) = req
        {
            // Waits for the perception stream: answered beside the link, not in it.
            tokio::spawn(super::model_query::answer_rollback(
                q,
                self.s.deployer.clone(),
            ));
            return;
        }
        let (ok, detail) = match req {
            None => (
                false,
                "empty query: send a CmdRequest as the payload".to_string(),
            ),
            Some(Err(e)) => (false, format!("refused: {e}")),
            Some(Ok(req)) => self.command(req.command).await,
        };
        let now = monotonic_ns();
        let stamp_ns = self.epoch(now);
        let reply = CmdReply {
            header: Header {
                schema: CmdReply::SCHEMA,
                stamp_ns,
                seq: 0,
            },
            ok,
            detail,
        };
        match wire::encode(&reply) {
            Ok(b) => {
                if let Err(e) = q.reply(q.key_expr().clone(), b).await {
                    tracing::warn!("replying to a cmd query: {e}");
                }
            }
            Err(e) => tracing::error!("encoding a cmd reply: {e}"),
        }
    }

    /// The refusal of a command not accepted in the robot's current `mode`, if it is one of
    /// `not_in`.
    fn refuse_if(&self, mode: Option<RobotMode>, not_in: &[RobotMode]) -> Option<(bool, String)> {
        match mode.filter(|m| not_in.contains(m))? {
            RobotMode::EmergencyStop => Some((false, "e-stop engaged: send reset first".into())),
            _ => Some((
                false,
                format!(
                    "busy: the arm is moving (task {} or homing); stop it first",
                    self.task_id
                ),
            )),
        }
    }

    /// The mode commands are judged against: e-stop as soon as one is raised (before a state
    /// says so: a `home` right behind an `e-stop` was accepted), running while a request that
    /// moves the arm waits for the control thread, else the newest state's.
    fn mode(&self) -> Option<RobotMode> {
        if self.handle.estop_raised() {
            return Some(RobotMode::EmergencyStop);
        }
        match self.moving_since {
            Some(_) => Some(RobotMode::Running),
            None => self.last_state.map(|s| s.mode),
        }
    }

    async fn command(&mut self, c: Command) -> (bool, String) {
        let mode = self.mode();
        match c {
            Command::RollbackModel => (false, "rollback is answered by the deployer".into()),
            Command::Recover { action } => {
                if let Some(refusal) = self.refuse_if(mode, &[RobotMode::Running]) {
                    return refusal;
                }
                let Some(r) = self.s.recovery.as_mut() else {
                    return (
                        false,
                        "this cell has no controller to recover (the in-process simulated cell)"
                            .into(),
                    );
                };
                // A short blocking exchange with the dashboard: off the async workers' queue.
                match tokio::task::block_in_place(|| r.recover(action)) {
                    Ok(answer) => (true, format!("{}: {answer}", action.dashboard_command())),
                    Err(e) => (false, e.to_string()),
                }
            }
            Command::EStop => {
                self.handle.estop();
                tracing::warn!("e-stop from the network");
                (true, "e-stop engaged".into())
            }
            Command::Reset => {
                self.handle.reset();
                (true, "e-stop cleared; holding".into())
            }
            Command::OpenGripper => {
                if let Some(refusal) = self.refuse_if(mode, &[RobotMode::Running]) {
                    return refusal;
                }
                self.handle.request(Request::OpenGripper);
                (true, "opening the gripper".into())
            }
            Command::Home => {
                let not_now = [RobotMode::EmergencyStop, RobotMode::Running];
                if let Some(refusal) = self.refuse_if(mode, &not_now) {
                    return refusal;
                }
                self.handle.request(Request::Home);
                // Read after the push: a state stamped later comes from a cycle that saw it.
                self.moving_since = Some(monotonic_ns());
                (true, "moving home".into())
            }
            Command::Stop => {
                self.handle.request(Request::Stop);
                (true, format!("stopping task {}", self.task_id))
            }
            Command::StartTask {
                part,
                goal_xy_m,
                place_face,
                ..
            } => {
                let not_now = [RobotMode::EmergencyStop, RobotMode::Running];
                if let Some(refusal) = self.refuse_if(mode, &not_now) {
                    return refusal;
                }
                let (lo, hi) = (
                    &self.s.safety.workspace_min_m,
                    &self.s.safety.workspace_max_m,
                );
                let inside = (0..2).all(|i| {
                    goal_xy_m[i].is_finite() && goal_xy_m[i] >= lo[i] && goal_xy_m[i] <= hi[i]
                });
                if !inside {
                    return (
                        false,
                        format!(
                            "goal {goal_xy_m:?} is outside the workspace x {:.2}..{:.2}, y {:.2}..{:.2} m",
                            lo[0], hi[0], lo[1], hi[1]
                        ),
                    );
                }
                if let Err(e) = self.load(&part, place_face) {
                    return (false, e);
                }
                // Events still queued belong to the previous task.
                self.flush().await;
                self.task_id += 1;
                let now = monotonic_ns();
                self.task_started_ns = now;
                self.handle.request(Request::Start { goal_xy_m });
                // Read after the push: a state stamped later comes from a cycle that saw it.
                self.moving_since = Some(monotonic_ns());
                let task_id = self.task_id;
                let event = agile_shared::wire::EventKind::TaskStarted {
                    task_id,
                    part: part.clone(),
                };
                self.put_info_event(now, event).await;
                (true, format!("task {task_id} started on {part}"))
            }
        }
    }

    /// Has the operator put `part` down (with `face` up when given); a cell without one starts
    /// on whatever is on the table, and cannot choose a face.
    fn load(&mut self, part: &str, face: Option<agile_shared::Face>) -> Result<(), String> {
        match (&mut self.s.operator, face) {
            (Some(op), _) => op.set_up(part, face).map_err(|e| e.to_string()),
            (None, Some(_)) => Err(
                "place_face needs a cell that puts parts down itself (the simulated cell); \
                 this cell starts on the part on the table"
                    .into(),
            ),
            (None, None) => Ok(()),
        }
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
