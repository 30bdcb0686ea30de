//! The `cmd` queryable's requests, answered against the one state the link keeps (the agent's
//! mode, the task in motion): an "ok" is always carried out, a refusal says why.

use super::Link;
use crate::agent::realtime::Request;
use crate::servo::timing::monotonic_ns;
use agile_shared::wire::{self, CmdReply, CmdRequest, Command, Header, RobotMode, WireMessage};
use zenoh::query::Query;

impl Link {
    pub(super) async fn answer(&mut self, q: Query) {
        let bytes = q.payload().map(|p| p.to_bytes().into_owned());
        let req = bytes.as_deref().map(wire::decode_cmd);
        if let Some(Ok(CmdRequest {
            command: Command::RollbackModel,
            ..
        })) = req
        {
            // Waits for the perception stream: answered beside the link, not in it.
            tokio::spawn(crate::net::model_query::answer_rollback(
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
            Some(Ok(req)) => {
                let name = req.command.name();
                let (ok, detail) = self.command(req.command).await;
                if ok {
                    self.accepted(name, q.key_expr().as_str(), &detail).await;
                }
                (ok, detail)
            }
        };
        self.reply(q, ok, detail).await;
    }

    /// Logs an accepted command and sends it as an event: what the robot was told to do, and
    /// on which key (so by which class of identity the access list lets ask there).
    async fn accepted(&mut self, command: &str, via: &str, detail: &str) {
        tracing::info!("{command} accepted on {via}: {detail}");
        let event = agile_shared::wire::EventKind::Command {
            command: command.into(),
            via: via.into(),
            detail: detail.into(),
        };
        self.put_info_event(monotonic_ns(), event).await;
    }

    /// The `estop` queryable: whatever the payload, the e-stop is raised (an operator's stop is
    /// never refused for its form; who may ask is the access list's).
    pub(super) async fn answer_estop(&mut self, q: Query) {
        tracing::warn!("e-stop asked on {}", q.key_expr());
        let (ok, detail) = self.command(Command::EStop).await;
        if ok {
            self.accepted(Command::EStop.name(), q.key_expr().as_str(), &detail)
                .await;
        }
        self.reply(q, ok, detail).await;
    }

    /// Answers `q` with a `CmdReply` stamped now.
    async fn reply(&mut self, q: Query, ok: bool, detail: String) {
        let stamp_ns = self.epoch(monotonic_ns());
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
            Command::PlacePart { part, face } => {
                let not_now = [RobotMode::EmergencyStop, RobotMode::Running];
                if let Some(refusal) = self.refuse_if(mode, &not_now) {
                    return refusal;
                }
                let Some(op) = self.s.operator.as_mut() else {
                    return (
                        false,
                        "place_part needs a cell that puts parts down itself (the simulated \
                         cell); on this cell a person moves the part"
                            .into(),
                    );
                };
                match op.put_down(&part, face) {
                    Ok(()) => (
                        true,
                        match face {
                            Some(f) => format!("{part} put down, {f:?} up"),
                            None => format!("{part} put down"),
                        },
                    ),
                    Err(e) => (false, e.to_string()),
                }
            }
            Command::Stop => {
                self.handle.request(Request::Stop);
                (true, format!("stopping task {}", self.task_id))
            }
            Command::StartTask {
                part,
                goal_xy_m,
                goal_yaw_rad,
                place_face,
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
                self.handle.request(Request::Start {
                    goal_xy_m,
                    goal_yaw_rad: Some(goal_yaw_rad),
                });
                // Read after the push: a state stamped later comes from a cycle that saw it.
                self.moving_since = Some(monotonic_ns());
                let task_id = self.task_id;
                let event = agile_shared::wire::EventKind::TaskStarted {
                    task_id,
                    part: part.clone(),
                };
                self.put_info_event(now, event).await;
                let record = crate::net::journal::InFlight {
                    task_id,
                    part: part.clone(),
                    started_epoch_ns: self.epoch(now),
                };
                if let Err(e) = self.s.journal.begin(&record) {
                    tracing::warn!("{e}: a restart during this task will not be reported");
                }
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
