//! Commanding a task from the station: `start_task` on a robot's `cmd` queryable, then the
//! robot's own events until that task's outcome.

use crate::deploy::{cmd_payload, query_on, DeployError};
use crate::serve::{zenoh_config, ServeError};
use agile_shared::config::ZenohConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, CmdReply, Command, EventKind, EventMsg};
use std::time::Duration;

/// What the station asks for.
#[derive(Debug, Clone)]
pub struct TaskRequest {
    /// Part name (the robot's catalog or one of its part files).
    pub part: String,
    /// Goal `[x, y]` on the table (m, base frame).
    pub goal_xy_m: [f64; 2],
    /// Goal yaw (rad).
    pub goal_yaw_rad: f64,
}

/// How a task the station started ended, as the robot reported it.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskEnd {
    /// The robot's task id.
    pub task_id: u64,
    /// `success`, or the failure's name.
    pub outcome: String,
    /// The task's duration on the robot (s).
    pub duration_s: f64,
}

/// Why a task gave no outcome.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The command got no usable answer.
    #[error(transparent)]
    Command(#[from] DeployError),
    /// The robot refused to start (busy, e-stop held, unknown part, goal outside the
    /// workspace...).
    #[error("robot {robot} refused the task: {detail}")]
    Refused {
        /// Robot.
        robot: String,
        /// The robot's reason.
        detail: String,
    },
    /// The task started but no outcome arrived in time.
    #[error(
        "robot {robot} started task {task} but reported no outcome within {waited_s:.0} s \
         (it may still be running: `agile-station status`)"
    )]
    NoOutcome {
        /// Robot.
        robot: String,
        /// The task id, when its start event was heard.
        task: String,
        /// How long we waited.
        waited_s: f64,
    },
}

/// Starts `req` on `robot`; with `wait`, follows the robot's events until that task's outcome.
/// Returns the robot's answer, and the outcome when waited for.
pub async fn run_task(
    cfg: &ZenohConfig,
    robot: &RobotId,
    req: &TaskRequest,
    answer_timeout: Duration,
    wait: Option<Duration>,
) -> Result<(CmdReply, Option<TaskEnd>), TaskError> {
    let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
    let session = zenoh::open(zenoh_config(cfg).map_err(DeployError::from)?)
        .await
        .map_err(z)?;
    let out = follow(&session, robot, req, answer_timeout, wait).await;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    out
}

async fn follow(
    session: &zenoh::Session,
    robot: &RobotId,
    req: &TaskRequest,
    answer_timeout: Duration,
    wait: Option<Duration>,
) -> Result<(CmdReply, Option<TaskEnd>), TaskError> {
    let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
    // Subscribed before the command, so the start event cannot pass unheard.
    let events = session
        .declare_subscriber(robot.key(Topic::Event))
        .await
        .map_err(z)?;
    let payload = cmd_payload(
        robot,
        Command::StartTask {
            part: req.part.clone(),
            goal_xy_m: req.goal_xy_m,
            goal_yaw_rad: req.goal_yaw_rad,
            place_face: None,
        },
    )?;
    let reply: CmdReply =
        query_on(session, robot, Topic::Cmd, payload, None, answer_timeout).await?;
    if !reply.ok {
        return Err(TaskError::Refused {
            robot: robot.to_string(),
            detail: reply.detail,
        });
    }
    let Some(wait) = wait else {
        return Ok((reply, None));
    };
    let deadline = tokio::time::Instant::now() + wait;
    let mut task = None;
    loop {
        let sample = match tokio::time::timeout_at(deadline, events.recv_async()).await {
            Ok(Ok(s)) => s,
            Ok(Err(_)) | Err(_) => break,
        };
        let Ok(ev) = wire::decode::<EventMsg>(&sample.payload().to_bytes()) else {
            tracing::warn!("an unreadable event from {robot}");
            continue;
        };
        match ev.event {
            // The robot refuses a start while a task runs, and flushes an ended task's events
            // before it starts the next: the first start heard after the command is ours.
            // (Stamps are not compared: the robot's clock is not the station's.)
            EventKind::TaskStarted { task_id, part } if part == req.part && task.is_none() => {
                task = Some(task_id);
            }
            EventKind::Outcome {
                task_id,
                outcome,
                duration_s,
            } if task == Some(task_id) => {
                return Ok((
                    reply,
                    Some(TaskEnd {
                        task_id,
                        outcome,
                        duration_s,
                    }),
                ));
            }
            _ => {}
        }
    }
    Err(TaskError::NoOutcome {
        robot: robot.to_string(),
        task: task.map_or("(its start event was not heard)".into(), |t| t.to_string()),
        waited_s: wait.as_secs_f64(),
    })
}
