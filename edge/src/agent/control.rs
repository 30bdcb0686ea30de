//! The control stream's cycle: read the arm, hand the state out, read the newest observation,
//! step the task, pass the commanded pose through the safety gate, feed the waypoint to the C²
//! spline and stream the spline's sample with servoJ. One call per control period; it does no
//! I/O beyond the backends, takes no lock an I/O thread holds for long, and allocates nothing in
//! steady state (events are rare and bounded).

use super::gated_arm::GatedArm;
use super::homing::{Homing, HomingError, HomingStep};
use super::perception_stream::Observation;
use super::plan::{InlinePlanner, Planner};
use super::sync::StateSample;
use super::task::{Task, TaskEvent, TaskFault};
use crate::drivers::{Arm, ArmState, Gripper, ServoSettings};
use crate::primitives::{GripperCmd, GripperReading};
use crate::servo::safety::ToolState;
use crate::servo::{DropOldest, Latest, SafetyGate};
use crate::spline::SplineStream;
use agile_shared::config::{EdgeConfig, TaskClock};
use agile_shared::kinematics::{DhParams, Joints};
use agile_shared::tool::{SPEED_MM_S, STROKE_MM};
use agile_shared::wire::RobotMode;
use nalgebra::Isometry3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Closing speed of the fingers (mm/s): slow enough to centre a part without throwing it.
const CLOSE_SPEED_MM_S: f64 = 50.0;

/// What the control stream shares with the other threads. All lock-free.
#[derive(Clone)]
pub struct Channels {
    /// Newest perception result (written by the perception stream).
    pub observations: Arc<Latest<Observation>>,
    /// Robot states out (read by soft sync and telemetry).
    pub states: Arc<DropOldest<StateSample>>,
    /// Events out, stamped (ns).
    pub events: Arc<DropOldest<(u64, TaskEvent)>>,
    /// Robot states out for telemetry (a second queue, so telemetry and soft sync do not
    /// take each other's states).
    pub telemetry: Arc<DropOldest<StateSample>>,
    /// Emergency stop: the next cycle stops the arm.
    pub estop: Arc<AtomicBool>,
}

impl Channels {
    /// Fresh channels with room for `states` states and `events` events.
    pub fn new(states: usize, events: usize) -> Self {
        Self {
            observations: Arc::new(Latest::default()),
            states: Arc::new(DropOldest::new(states)),
            telemetry: Arc::new(DropOldest::new(states)),
            events: Arc::new(DropOldest::new(events)),
            estop: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// The control stream.
pub struct Controller {
    cfg: EdgeConfig,
    gate: SafetyGate,
    arm: DhParams,
    spline: SplineStream,
    servo: ServoSettings,
    period_s: f64,
    ch: Channels,
    task: Option<Task>,
    commanded: Isometry3<f64>,
    seen_version: u64,
    newest_capture_ns: Option<u64>,
    stopped: bool,
    homing: Option<Homing>,
    view: Option<agile_vision::camera::MountedCamera>,
    planner: Box<dyn Planner + Send>,
    /// When the previous cycle ran (ns), for `control.task_clock = "elapsed"`.
    last_cycle_ns: Option<u64>,
    /// Goal yaw of the part's major axis for the tasks started from now on (rad).
    goal_yaw_rad: Option<f64>,
}

impl Controller {
    /// A controller for `arm` starting at joints `q0`.
    pub fn new(cfg: &EdgeConfig, arm: DhParams, q0: Joints, ch: Channels) -> Self {
        let period_s = 1.0 / cfg.control.rate_hz;
        let gate = SafetyGate::new(arm, agile_shared::tool::TCP_OFFSET_M, cfg.safety.clone())
            .with_table(cfg.primitives.table_z_m);
        let commanded = gate.tcp(&q0);
        Self {
            cfg: cfg.clone(),
            gate,
            arm,
            spline: SplineStream::new(q0, period_s),
            servo: ServoSettings {
                t_s: period_s,
                lookahead_s: cfg.control.servo_lookahead_s,
                gain: cfg.control.servo_gain,
            },
            period_s,
            ch,
            task: None,
            commanded,
            seen_version: 0,
            newest_capture_ns: None,
            stopped: false,
            homing: None,
            view: None,
            planner: Box::new(InlinePlanner::default()),
            last_cycle_ns: None,
            goal_yaw_rad: None,
        }
    }

    /// Plans the tasks' primitives with `planner` from now on (the default plans in the control
    /// cycle that decides; the real-time agent gives its controller a
    /// [`ThreadPlanner`](super::plan::ThreadPlanner)).
    pub fn set_planner(&mut self, planner: Box<dyn Planner + Send>) {
        self.planner = planner;
    }

    /// The safety gate (a planning thread checks paths against a copy of it).
    pub fn gate(&self) -> &SafetyGate {
        &self.gate
    }

    /// Tells the tasks started from now on the camera's calibration, so that a flip which would
    /// land the part out of its view moves the part first ([`Task::with_view`]).
    pub fn set_view(&mut self, camera: agile_vision::camera::MountedCamera) {
        self.view = Some(camera);
    }

    /// The control period (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Starts a task (replacing any finished one); frames captured from `now_ns` on count.
    pub fn start_task(&mut self, now_ns: u64) {
        let task = Task::new(&self.cfg.primitives, &self.cfg.task, now_ns)
            .with_goal_yaw(self.goal_yaw_rad);
        self.task = Some(match self.view {
            Some(cam) => task.with_view(cam),
            None => task,
        });
        self.stopped = false;
    }

    /// The current or last task.
    pub fn task(&self) -> Option<&Task> {
        self.task.as_ref()
    }

    /// Ends the running task (or homing) and lets the arm come to rest on the spline.
    pub fn stop_task(&mut self, why: &'static str, now_ns: u64) {
        self.homing = None;
        self.fail(now_ns, TaskFault::Stopped(why));
    }

    /// Moves the arm home ([`super::homing`]): up to the home height, then to the home joints.
    /// Ignored while a task runs or the e-stop holds (the caller refuses those).
    pub fn home(&mut self, now_ns: u64) {
        if self.stopped || self.mode() == RobotMode::Running {
            return;
        }
        match Homing::new(
            &self.gate,
            &self.arm,
            self.spline.last_waypoint(),
            self.cfg.task.home_q_rad,
        ) {
            Ok(h) => self.homing = Some(h),
            Err(e) => self
                .ch
                .events
                .push((now_ns, TaskEvent::HomingFailed(e.to_string()))),
        }
    }

    /// Clears an e-stop (the caller lowers the flag): the spline restarts from the measured
    /// joints, so the arm does not jump to where the interrupted motion would have been.
    pub fn reset(&mut self, q_measured: Joints) {
        self.spline = SplineStream::new(q_measured, self.period_s);
        self.commanded = self.gate.tcp(&q_measured);
        self.stopped = false;
    }

    /// Opens the gripper fully (an operator freeing a part; the caller refuses it while a task
    /// runs). A refusal ends any task as a backend fault.
    pub fn open_gripper(&mut self, now_ns: u64, gripper: &mut dyn Gripper) {
        let force = self.cfg.primitives.grip_force_n;
        if let Err(e) = gripper.command(STROKE_MM, SPEED_MM_S.1, force) {
            self.fail(now_ns, TaskFault::Backend(e.to_string()));
        }
    }

    /// Sets the goal of the tasks started from now on: the centroid's place, and the yaw of
    /// the part's major axis (`None`: any yaw).
    pub fn set_goal(&mut self, goal_xy_m: [f64; 2], goal_yaw_rad: Option<f64>) {
        self.cfg.task.goal_xy_m = goal_xy_m;
        self.goal_yaw_rad = goal_yaw_rad;
    }

    /// Whether an e-stop holds the arm.
    pub fn estopped(&self) -> bool {
        self.stopped
    }

    fn fail(&mut self, now_ns: u64, fault: TaskFault) {
        let events = &self.ch.events;
        if let Some(t) = &mut self.task {
            t.fail(fault, &mut |e| events.push((now_ns, e)));
        }
    }

    fn mode(&self) -> RobotMode {
        if self.stopped {
            RobotMode::EmergencyStop
        } else if self.homing.is_some() || self.task.as_ref().is_some_and(|t| t.outcome().is_none())
        {
            RobotMode::Running
        } else {
            RobotMode::Idle
        }
    }

    /// One control cycle at `now_ns`.
    pub fn cycle(&mut self, now_ns: u64, arm: &mut dyn Arm, gripper: &mut dyn Gripper) {
        let state = match arm.read() {
            Ok(s) => s,
            Err(e) => {
                self.fail(now_ns, TaskFault::Backend(e.to_string()));
                return;
            }
        };
        let g = match gripper.read() {
            Ok(g) => GripperReading {
                width_mm: g.width_mm,
                object: g.object,
            },
            Err(e) => {
                self.fail(now_ns, TaskFault::Backend(e.to_string()));
                GripperReading {
                    width_mm: 0.0,
                    object: false,
                }
            }
        };
        let tcp = self.gate.tcp(&state.q);
        let dt_s = self.task_dt_s(now_ns);
        let q_cmd = self.control(now_ns, dt_s, &state, &tcp, g, arm, gripper);
        let q = tcp.rotation.quaternion();
        let sample = StateSample {
            stamp_ns: now_ns,
            q: state.q,
            qd: state.qd,
            tcp_m: tcp.translation.vector.into(),
            tcp_quat: [q.w, q.i, q.j, q.k],
            wrench: state.wrench,
            q_cmd: q_cmd.unwrap_or(state.q),
            gripper_mm: g.width_mm,
            gripper_object: g.object,
            mode: self.mode(),
        };
        self.ch.states.push(sample);
        self.ch.telemetry.push(sample);
    }

    /// How far this cycle moves the task along its trajectory (s): one period, or with
    /// `control.task_clock = "elapsed"` the time since the previous cycle.
    fn task_dt_s(&mut self, now_ns: u64) -> f64 {
        let prev = self.last_cycle_ns.replace(now_ns);
        match (self.cfg.control.task_clock, prev) {
            (TaskClock::Elapsed, Some(p)) if now_ns > p => (now_ns - p) as f64 / 1e9,
            _ => self.period_s,
        }
    }

    /// The cycle's decisions: e-stop, task step, safety gate, spline, servoJ. Returns the joint
    /// target sent, if one was.
    #[allow(clippy::too_many_arguments)] // one cycle's inputs, each named
    fn control(
        &mut self,
        now_ns: u64,
        dt_s: f64,
        state: &ArmState,
        tcp: &Isometry3<f64>,
        g: GripperReading,
        arm: &mut dyn Arm,
        gripper: &mut dyn Gripper,
    ) -> Option<Joints> {
        // Borrowed, not cloned: no reference-count traffic on the 50 Hz path.
        let events = &self.ch.events;
        let mut emit = |e| events.push((now_ns, e));
        if self.ch.estop.load(Ordering::Acquire) {
            if !self.stopped {
                arm.stop_j();
                self.stopped = true;
                self.homing = None;
                if let Some(t) = &mut self.task {
                    t.fail(TaskFault::Stopped("e-stop"), &mut emit);
                }
            }
            return None;
        }
        if self.stopped {
            // The flag was lowered without a reset: hold until a reset re-seeds the spline.
            return None;
        }
        let version = self.ch.observations.version();
        let fresh = if version != self.seen_version {
            self.seen_version = version;
            self.ch.observations.load()
        } else {
            None
        };
        if let Some(o) = &fresh {
            self.newest_capture_ns = Some(o.capture_ns);
        }
        let max_age_ns = (self.cfg.watchdog.max_perception_age_ms * 1e6) as u64;
        let gated = GatedArm::new(&self.gate, self.spline.last_waypoint(), self.period_s)
            .after(self.spline.previous_waypoint());
        let cmd = self.task.as_mut().and_then(|t| {
            t.step(
                now_ns,
                dt_s,
                tcp,
                &self.commanded,
                g,
                [state.wrench[0], state.wrench[1], state.wrench[2]],
                fresh.as_deref(),
                self.newest_capture_ns,
                max_age_ns,
                &gated,
                &mut *self.planner,
                &mut emit,
            )
        });
        if let Some(gc) = cmd.and_then(|c| c.gripper) {
            let force = self.cfg.primitives.grip_force_n;
            let r = match gc {
                GripperCmd::Open => gripper.command(STROKE_MM, SPEED_MM_S.1, force),
                GripperCmd::Close { force_n } => gripper.command(0.0, CLOSE_SPEED_MM_S, force_n),
            };
            if let (Err(e), Some(t)) = (r, &mut self.task) {
                t.fail(TaskFault::Backend(e.to_string()), &mut emit);
            }
        }
        if cmd.is_some_and(|c| c.contact.is_some()) {
            // A guarded move met the table: the arm holds where it is measured. The stream
            // restarts there rather than steering the commanded joints back through the
            // spline, which would keep pressing for the servo's lookahead behind them.
            self.spline = SplineStream::new(state.q, self.period_s);
            self.commanded = *tcp;
        } else if let Some(c) = cmd {
            let target = c.tcp;
            let last = self.spline.last_waypoint();
            // The pads as they are open now, and what they hold, above the table.
            let tool = ToolState {
                opening_m: g.width_mm / 1000.0,
                held: c.held,
            };
            let checked = self
                .gate
                .check_table(&target, &tool)
                .and_then(|()| self.gate.check(&target, &last, self.period_s));
            match checked {
                Ok(q_wp) => {
                    let lim = &self.arm.limits;
                    match self
                        .spline
                        .check(&q_wp, &lim.max_speed_rad_s, &lim.max_accel_rad_s2)
                    {
                        Ok(()) => {
                            self.spline.set_next(q_wp);
                            self.commanded = target;
                        }
                        Err(e) => {
                            if let Some(t) = &mut self.task {
                                t.fail(TaskFault::JointLimit(e), &mut emit);
                            }
                        }
                    }
                }
                Err(f) => {
                    if let Some(t) = &mut self.task {
                        t.fail(TaskFault::Safety(f), &mut emit);
                    }
                }
            }
        }
        let homing_event = if cmd.is_none() {
            step_homing(
                &mut self.homing,
                &mut self.spline,
                &mut self.commanded,
                &self.gate,
                &self.arm,
                self.period_s,
            )
        } else {
            None
        };
        let s = self.spline.advance(self.period_s);
        if let Err(e) = arm.servo_j(&s.q_rad, &self.servo) {
            if let Some(t) = &mut self.task {
                t.fail(TaskFault::Backend(e.to_string()), &mut emit);
            }
        }
        if let Some(e) = homing_event {
            self.ch.events.push((now_ns, e));
        }
        Some(s.q_rad)
    }
}

/// One homing waypoint into the spline, if homing; a refused waypoint ends homing (the
/// returned event says why) and the arm comes to rest. Fields apart from the controller, so the
/// cycle's borrow of the event queue stays a borrow.
fn step_homing(
    homing: &mut Option<Homing>,
    spline: &mut SplineStream,
    commanded: &mut Isometry3<f64>,
    gate: &SafetyGate,
    arm: &DhParams,
    period_s: f64,
) -> Option<TaskEvent> {
    let h = homing.as_mut()?;
    let last = spline.last_waypoint();
    let lim = &arm.limits;
    let step = h.step(period_s, gate, &last).and_then(|s| match s {
        HomingStep::Waypoint(q) => spline
            .check(&q, &lim.max_speed_rad_s, &lim.max_accel_rad_s2)
            .map(|()| Some(q))
            .map_err(HomingError::JointLimit),
        HomingStep::Done => Ok(None),
    });
    match step {
        Ok(Some(q)) => {
            spline.set_next(q);
            *commanded = gate.tcp(&q);
            None
        }
        Ok(None) => {
            *homing = None;
            None
        }
        Err(e) => {
            *homing = None;
            Some(TaskEvent::HomingFailed(e.to_string()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use agile_shared::kinematics::UR5E;

    fn controller(clock: TaskClock) -> Controller {
        let mut cfg = EdgeConfig::default();
        cfg.control.task_clock = clock;
        Controller::new(&cfg, UR5E, cfg.task.home_q_rad, Channels::new(4, 4))
    }

    #[test]
    fn the_elapsed_task_clock_moves_the_task_by_the_time_since_the_last_cycle() {
        let mut c = controller(TaskClock::Elapsed);
        // The first cycle has no previous one: one period.
        assert!((c.task_dt_s(0) - 0.02).abs() < 1e-12);
        // A cycle 6 ms late (an inference in the loop), then one back on the grid.
        assert!((c.task_dt_s(26_000_000) - 0.026).abs() < 1e-12);
        assert!((c.task_dt_s(40_000_000) - 0.014).abs() < 1e-12);
        // A 125 ms stall.
        assert!((c.task_dt_s(165_000_000) - 0.125).abs() < 1e-12);
    }

    #[test]
    fn the_nominal_task_clock_moves_one_period_whatever_the_stall() {
        let mut c = controller(TaskClock::Nominal);
        for t in [0, 26_000_000, 40_000_000, 165_000_000] {
            assert!((c.task_dt_s(t) - 0.02).abs() < 1e-12);
        }
    }
}
