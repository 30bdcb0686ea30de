//! Real time: the same [`Controller`] and [`PerceptionStage`] as in virtual time, each on its own
//! thread and the monotonic clock.
//!
//! - control thread: [`run_deadline_loop`] at `control.rate_hz` on absolute deadlines (optional
//!   SCHED_FIFO and CPU affinity), reading operator requests from a lock-free queue, handing
//!   states, events and loop statistics out without locks or allocation;
//! - perception thread: capture → model → geometry → soft sync every perception period, the
//!   observation through the lock-free swap, anchors and JPEG frames out for telemetry;
//!
//! The hardware is a [`Rig`] of drivers, brought up before the threads start and stopped as the
//! thread that owns each device ends; which backend it is, nothing here knows.
//!
//! With `control.synchronous` (the ablation) there is no perception thread: the control cycle
//! captures and perceives every perception period itself and waits for it, as in virtual time.
//!
//! Telemetry (Zenoh, tokio) only ever reads the queues here: it can stall without the control
//! stream noticing.

use super::perception_stream::PerceptionStage;
use super::plan::ThreadPlanner;
use super::sync::{StateHistory, StateSample};
pub use super::telemetry::{encode_jpeg, AnchorOut, JpegFrame, LoopStats, TaskGauge};
use super::{Channels, Controller};
use crate::deploy::shadow::{ShadowFeed, ShadowJob};
use crate::deploy::slot::ModelSlot;
use crate::drivers::{stop_logged, Arm, Camera, Capture, DriverError, Gripper, Lifecycle, Rig};
use crate::servo::timing::{
    apply_realtime, monotonic_ns, run_deadline_loop, sleep_until_ns, Cycle, PeriodStats,
};
use crate::servo::DropOldest;
use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::UR5E;
use agile_shared::wire::{ControlStats, PerceptionStats};
use agile_vision::camera::MountedCamera;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// An operator request for the control thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Start a task toward this goal on the table (m).
    Start {
        /// Goal `[x, y]` (m).
        goal_xy_m: [f64; 2],
        /// Goal yaw of the part's major axis (rad), or `None` for any yaw.
        goal_yaw_rad: Option<f64>,
    },
    /// End the running task; the arm comes to rest.
    Stop,
    /// Clear an e-stop (the flag is already lowered) and hold where the arm is.
    Reset,
    /// Open the gripper (refused by the caller while a task runs).
    OpenGripper,
    /// Move home (refused by the caller while a task runs).
    Home,
}

/// Perception counters over a metrics window.
#[derive(Debug, Default)]
struct PerceptionWindow {
    t_inf_us: Vec<u64>,
    frames: u64,
    sync_rejections: u64,
    /// What the running model's sessions run on (set with every frame: a swap may change it).
    provider: Option<agile_shared::config::ExecutionProvider>,
}

/// What the agent's threads share with telemetry and the command handler.
pub struct Shared {
    /// The control stream's channels.
    pub ch: Channels,
    /// Operator requests for the control thread.
    pub requests: DropOldest<Request>,
    /// Control-loop statistics.
    pub control: LoopStats,
    /// Perception results for telemetry.
    pub anchors: DropOldest<AnchorOut>,
    /// Colour frames for telemetry.
    pub frames: DropOldest<JpegFrame>,
    /// Set by a `frame` query: the perception thread hands its next frame over, whole.
    pub frame_wanted: AtomicBool,
    /// Full-resolution frames handed over on request.
    pub captures: DropOldest<Capture>,
    window: Mutex<PerceptionWindow>,
    /// Every control cycle since start, written when the control thread ends.
    control_total: Mutex<Option<ControlStats>>,
    /// What the drivers' `stop` said, as each thread ended.
    stop_errors: Mutex<Vec<DriverError>>,
    /// The perception model and its hot-swap handoff.
    pub models: Arc<ModelSlot>,
    /// Frames for a model in shadow, and its reports.
    pub shadow: Arc<ShadowFeed>,
    /// Whether a task runs, and how many ended (the control thread stores it every cycle).
    pub tasks: Arc<TaskGauge>,
    /// Set to end every thread (the control thread first: [`Agent::shutdown`]).
    pub shutdown: AtomicBool,
    /// Set once the control thread has stopped the arm and gripper: perception ends after it,
    /// so the arm comes to rest with the camera still up, and the devices stop in one order.
    perception_stop: AtomicBool,
    /// Agent start (ns, monotonic).
    pub start_ns: u64,
}

impl Shared {
    /// The model version now running.
    pub fn model_version(&self) -> String {
        self.models.running().to_string()
    }

    /// Perception statistics since the last call (inference times) and since start (counts).
    pub fn take_perception_stats(&self) -> PerceptionStats {
        let mut w = self.window.lock().unwrap_or_else(|p| p.into_inner());
        let mut t = std::mem::take(&mut w.t_inf_us);
        t.sort_unstable();
        let pct = |p: f64| -> f64 {
            if t.is_empty() {
                return 0.0;
            }
            let i = ((t.len() as f64 * p).ceil() as usize).clamp(1, t.len()) - 1;
            t[i] as f64 / 1000.0
        };
        PerceptionStats {
            t_inf_p50_ms: pct(0.5),
            t_inf_p99_ms: pct(0.99),
            frames: w.frames,
            sync_rejections: w.sync_rejections,
            execution_provider: w.provider,
        }
    }
}

/// Why the agent could not start or act.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A thread could not be spawned.
    #[error("spawning the {0} thread: {1}")]
    Spawn(&'static str, std::io::Error),
    /// The hardware could not be brought up.
    #[error("bringing up the cell: {0}")]
    Driver(#[source] DriverError),
}

/// How a run ended, from [`Agent::shutdown`].
#[derive(Debug)]
pub struct Stopped {
    /// The control loop's statistics over the whole run (`None` if it never closed a window).
    pub control: Option<ControlStats>,
    /// What the drivers' `stop` reported (empty when every device stopped cleanly).
    pub stop_errors: Vec<DriverError>,
}

/// The running agent: owns the threads; stopping or dropping it joins them.
pub struct Agent {
    handle: AgentHandle,
    threads: Vec<(&'static str, JoinHandle<()>)>,
    camera: MountedCamera,
}

/// What the command handler and telemetry hold of a running agent.
#[derive(Clone)]
pub struct AgentHandle {
    shared: Arc<Shared>,
}

struct ControlBody<A, G, C> {
    ctrl: Controller,
    arm: A,
    gripper: G,
    shared: Arc<Shared>,
    /// The synchronous mode (the ablation): perception runs inside the control cycle every
    /// `every` cycles, and the cycle waits for it.
    inline: Option<Inline<C>>,
    k: u64,
}

struct Inline<C> {
    perception: PerceptionLoop<C>,
    every: u64,
}

impl<A: Arm, G: Gripper, C: Camera> Cycle for ControlBody<A, G, C> {
    fn cycle(&mut self, _deadline_ns: u64) -> bool {
        if let Some(inline) = &mut self.inline {
            if self.k.is_multiple_of(inline.every) {
                // One loop: read the arm with the frame (the state soft sync pairs it with),
                // then perceive, then control — late by the inference.
                let t = monotonic_ns();
                if let Ok(a) = self.arm.read() {
                    inline
                        .perception
                        .history
                        .push(StateSample::of_reading(t, &a));
                }
                inline.perception.frame(t, self.k / inline.every);
            }
        }
        self.k += 1;
        // Stamped when read, on the clock the camera stamps frames with.
        let now = monotonic_ns();
        while let Some(r) = self.shared.requests.pop() {
            match r {
                Request::Start {
                    goal_xy_m,
                    goal_yaw_rad,
                } => {
                    self.ctrl.set_goal(goal_xy_m, goal_yaw_rad);
                    self.ctrl.start_task(now);
                }
                Request::Stop => self.ctrl.stop_task("operator stop", now),
                Request::Reset => {
                    if let Err(e) = self.arm.rearm() {
                        tracing::error!("reset: {e}");
                    }
                    if let Ok(s) = self.arm.read() {
                        self.ctrl.reset(s.q);
                    }
                }
                Request::OpenGripper => self.ctrl.open_gripper(now, &mut self.gripper),
                Request::Home => self.ctrl.home(now),
            }
        }
        self.ctrl.cycle(now, &mut self.arm, &mut self.gripper);
        // The task kept after its end has an outcome: only one without runs.
        let running = self.ctrl.task().is_some_and(|t| t.outcome().is_none());
        self.shared.tasks.store(running);
        !self.shared.shutdown.load(Ordering::Relaxed)
    }
}

impl Shared {
    /// Stops `device`, keeping what its `stop` said for [`Agent::shutdown`].
    fn stop_device(&self, device: &mut dyn Lifecycle) {
        if let Err(e) = device.stop() {
            tracing::error!("{e}");
            let mut errors = self.stop_errors.lock().unwrap_or_else(|p| p.into_inner());
            errors.push(e);
        }
    }
}

impl Agent {
    /// The camera calibration the agent runs with (as the camera reported it at bring-up).
    pub fn camera(&self) -> MountedCamera {
        self.camera
    }

    /// Brings `rig` up and starts the control and perception threads on it, with the perception
    /// pipeline `stage` makes from the camera's calibration once the camera is up (running
    /// model `model_version`). The calibration also sets the controller's view and sizes the
    /// JPEG frames.
    pub fn spawn<A, G, C>(
        cfg: &EdgeConfig,
        mut rig: Rig<A, G, C>,
        stage: impl FnOnce(MountedCamera) -> PerceptionStage,
        model_version: String,
    ) -> Result<Self, AgentError>
    where
        A: Arm + Send + 'static,
        G: Gripper + Send + 'static,
        C: Camera + Send + 'static,
    {
        rig.bring_up().map_err(AgentError::Driver)?;
        let mut camera = rig.camera.calibration();
        // The cell's hand-eye calibration, where it has one, over the driver's extrinsics
        // (validated with the config).
        if let Ok(Some(pose)) = cfg.camera.base_from_camera() {
            camera.world_from_camera = pose;
        }
        if let Some(t) = cfg.camera.table {
            camera.table = agile_vision::BaseTable {
                z0_m: t.z0_m,
                dz_dx: t.dz_dx,
                dz_dy: t.dz_dy,
            };
        }
        let stage = stage(camera);
        let q0 = match rig.arm.read() {
            Ok(s) => s.q,
            Err(e) => {
                let devices: [&mut dyn Lifecycle; 3] =
                    [&mut rig.camera, &mut rig.gripper, &mut rig.arm];
                for d in devices {
                    stop_logged(d);
                }
                return Err(AgentError::Driver(e));
            }
        };
        let Rig {
            arm,
            gripper,
            camera: camera_driver,
        } = rig;
        let shared = Arc::new(Shared {
            ch: Channels::new(256, 256),
            requests: DropOldest::new(16),
            control: LoopStats::default(),
            anchors: DropOldest::new(32),
            frames: DropOldest::new(4),
            frame_wanted: AtomicBool::new(false),
            captures: DropOldest::new(2),
            window: Mutex::new(PerceptionWindow::default()),
            control_total: Mutex::new(None),
            stop_errors: Mutex::new(Vec::new()),
            models: Arc::new(ModelSlot::new(model_version)),
            shadow: Arc::new(ShadowFeed::default()),
            tasks: Arc::new(TaskGauge::default()),
            shutdown: AtomicBool::new(false),
            perception_stop: AtomicBool::new(false),
            start_ns: monotonic_ns(),
        });
        let mut agent = Agent {
            handle: AgentHandle {
                shared: shared.clone(),
            },
            threads: Vec::new(),
            camera,
        };
        let perception = PerceptionLoop {
            stage,
            camera: camera_driver,
            history: StateHistory::new(256, cfg.perception.sync_eps_ms),
            shared: shared.clone(),
            period_ns: (1e9 / cfg.perception.rate_hz).round() as u64,
            jpeg_every: jpeg_divider(cfg.perception.rate_hz, cfg.telemetry.camera_jpeg_hz),
            jpeg_quality: cfg.telemetry.jpeg_quality,
            with_depth: cfg.telemetry.camera_depth,
            size: (camera.intrinsics.width, camera.intrinsics.height),
        };
        let (perception, inline) = if cfg.control.synchronous {
            let every = (cfg.control.rate_hz / cfg.perception.rate_hz)
                .round()
                .max(1.0) as u64;
            tracing::warn!(
                "control.synchronous: perception runs inside the control loop (the ablation)"
            );
            (None, Some(Inline { perception, every }))
        } else {
            (Some(perception), None)
        };
        let mut ctrl = Controller::new(cfg, UR5E, q0, shared.ch.clone());
        ctrl.set_view(camera);
        // Decisions (reach checks, the relocation search) take up to tens of milliseconds:
        // off the control thread, which holds the arm until the plan arrives.
        let planner = ThreadPlanner::spawn(ctrl.gate().clone(), ctrl.period_s())
            .map_err(|e| AgentError::Spawn("planner", e))?;
        ctrl.set_planner(Box::new(planner));
        let (rate_hz, prio, cpu) = (
            cfg.control.rate_hz,
            cfg.control.realtime_priority,
            cfg.control.cpu_affinity,
        );
        let spin_ns = (cfg.control.spin_us * 1000.0) as u64;
        let mut body = ControlBody {
            ctrl,
            arm,
            gripper,
            shared: shared.clone(),
            inline,
            k: 0,
        };
        agent.spawn_thread("control", move || {
            let rt = apply_realtime(prio, cpu);
            for why in &rt.refused {
                tracing::warn!("control thread runs without {why}");
            }
            let period_ns = (1e9 / rate_hz).round() as u64;
            let mut stats = PeriodStats::new(rate_hz);
            let window = rate_hz.round().max(1.0) as u64;
            let sh = body.shared.clone();
            run_deadline_loop(
                period_ns,
                spin_ns,
                u64::MAX,
                window,
                &mut body,
                &mut stats,
                &mut |s| sh.control.store(&s),
            );
            *sh.control_total.lock().unwrap_or_else(|p| p.into_inner()) = Some(stats.total());
            sh.stop_device(&mut body.arm);
            sh.stop_device(&mut body.gripper);
            if let Some(inline) = &mut body.inline {
                sh.stop_device(&mut inline.perception.camera);
            }
        })?;
        if let Some(mut perception) = perception {
            agent.spawn_thread("perception", move || {
                perception.run();
                let sh = perception.shared.clone();
                sh.stop_device(&mut perception.camera);
            })?;
        }
        Ok(agent)
    }

    fn spawn_thread(
        &mut self,
        name: &'static str,
        f: impl FnOnce() + Send + 'static,
    ) -> Result<(), AgentError> {
        let h = std::thread::Builder::new()
            .name(name.into())
            .spawn(f)
            .map_err(|e| AgentError::Spawn(name, e));
        match h {
            Ok(h) => {
                self.threads.push((name, h));
                Ok(())
            }
            Err(e) => {
                // Threads already started must not outlive a failed start.
                self.stop_threads();
                Err(e)
            }
        }
    }

    /// A handle for the command handler and telemetry.
    pub fn handle(&self) -> AgentHandle {
        self.handle.clone()
    }

    fn stop_threads(&mut self) {
        let sh = self.handle.shared.clone();
        sh.shutdown.store(true, Ordering::Relaxed);
        // The control thread first (it stops the arm and gripper), then the others.
        let (control, rest): (Vec<_>, Vec<_>) = self
            .threads
            .drain(..)
            .partition(|(name, _)| *name == "control");
        for (name, h) in control {
            if h.join().is_err() {
                tracing::error!("the {name} thread panicked");
            }
        }
        sh.perception_stop.store(true, Ordering::Relaxed);
        for (name, h) in rest {
            if h.join().is_err() {
                tracing::error!("the {name} thread panicked");
            }
        }
    }

    /// Stops and joins every thread (each stops the devices it drove); returns the control
    /// loop's statistics over the whole run and what the drivers' `stop` reported.
    pub fn shutdown(mut self) -> Stopped {
        self.stop_threads();
        let sh = &self.handle.shared;
        let control = *sh.control_total.lock().unwrap_or_else(|p| p.into_inner());
        let stop_errors =
            std::mem::take(&mut *sh.stop_errors.lock().unwrap_or_else(|p| p.into_inner()));
        Stopped {
            control,
            stop_errors,
        }
    }
}

impl AgentHandle {
    /// What the threads share.
    pub fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// Queues a request for the control thread (it acts within one period).
    pub fn request(&self, r: Request) {
        self.shared.requests.push(r);
    }

    /// Raises the e-stop: the next control cycle stops the servo.
    pub fn estop(&self) {
        self.shared.ch.estop.store(true, Ordering::Release);
    }

    /// Whether the e-stop is raised (the control thread may not have seen it yet).
    pub fn estop_raised(&self) -> bool {
        self.shared.ch.estop.load(Ordering::Acquire)
    }

    /// Lowers the e-stop and asks the control thread to resume holding.
    pub fn reset(&self) {
        self.shared.ch.estop.store(false, Ordering::Release);
        self.request(Request::Reset);
    }
}

impl Drop for Agent {
    fn drop(&mut self) {
        self.stop_threads();
    }
}

/// Every how many perception frames one is JPEG-encoded for telemetry (0: never).
fn jpeg_divider(perception_hz: f64, jpeg_hz: f64) -> u64 {
    if jpeg_hz <= 0.0 {
        0
    } else {
        (perception_hz / jpeg_hz).round().max(1.0) as u64
    }
}

struct PerceptionLoop<C> {
    stage: PerceptionStage,
    camera: C,
    history: StateHistory,
    shared: Arc<Shared>,
    period_ns: u64,
    jpeg_every: u64,
    jpeg_quality: u8,
    /// Each JPEG frame's depth goes out too (`telemetry.camera_depth`).
    with_depth: bool,
    size: (u32, u32),
}

impl<C: Camera> PerceptionLoop<C> {
    fn run(&mut self) {
        let mut next = monotonic_ns() + self.period_ns;
        let mut k = 0u64;
        while !self.shared.perception_stop.load(Ordering::Relaxed) {
            sleep_until_ns(next);
            self.frame(monotonic_ns(), k);
            k += 1;
            next += self.period_ns;
            let now = monotonic_ns();
            if next < now {
                // A slow frame: skip to the next period ahead rather than bursting.
                next = now + self.period_ns - (now - next) % self.period_ns;
            }
        }
    }

    fn frame(&mut self, t_ns: u64, k: u64) {
        // A deployed model goes in between frames: a pointer swap, nothing that waits.
        self.shared
            .models
            .apply_unless_in_task(self.stage.perception_mut(), self.shared.tasks.running());
        let frame = match self.camera.capture(t_ns) {
            Ok(Some(f)) => f,
            // The part is in the fingers: nothing to see.
            Ok(None) => return,
            Err(e) => {
                tracing::warn!("camera: {e}");
                return;
            }
        };
        while let Some(s) = self.shared.ch.states.pop() {
            self.history.push(s);
        }
        // Only on request (capture for few-shot labels): no copy in steady state.
        if self.shared.frame_wanted.swap(false, Ordering::AcqRel) {
            self.shared.captures.push(frame.clone());
        }
        match self.stage.process(&frame, &mut self.history) {
            Ok(r) => {
                {
                    let mut w = self.shared.window.lock().unwrap_or_else(|p| p.into_inner());
                    w.t_inf_us.push(r.perceived.t_inf_us);
                    w.frames += 1;
                    w.sync_rejections += u64::from(r.sync_rejected);
                    w.provider = Some(self.stage.perception().model().runs_on());
                }
                let model_version = self.shared.models.running();
                self.shared.anchors.push(AnchorOut {
                    capture_ns: frame.stamp_ns,
                    detection: r.perceived.detection.clone(),
                    t_inf_us: r.perceived.t_inf_us,
                    model_version: model_version.clone(),
                });
                self.shared.ch.observations.publish(r.observation);
                if self.shared.shadow.active() {
                    // After the live result is out: the copy costs the control stream nothing.
                    self.shared.shadow.offer(ShadowJob {
                        capture: frame.clone(),
                        live: r.perceived.detection,
                        live_version: model_version,
                    });
                }
            }
            Err(e) => tracing::warn!("perception: {e}"),
        }
        if self.jpeg_every > 0 && k.is_multiple_of(self.jpeg_every) {
            let (w, h) = self.size;
            let depth_png = self
                .with_depth
                .then(|| {
                    agile_vision::image::DepthImage {
                        width: w,
                        height: h,
                        data: frame.depth.clone(),
                    }
                    .to_png_bytes()
                    .map_err(|e| tracing::warn!("depth png: {e}"))
                    .ok()
                })
                .flatten();
            match encode_jpeg(&frame.rgb, w, h, self.jpeg_quality) {
                Ok(jpeg) => self.shared.frames.push(JpegFrame {
                    capture_ns: frame.stamp_ns,
                    width: w,
                    height: h,
                    jpeg,
                    depth_png,
                }),
                Err(e) => tracing::warn!("jpeg: {e}"),
            }
        }
    }
}
