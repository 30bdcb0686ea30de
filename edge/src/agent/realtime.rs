//! Real time: the same [`Controller`] and [`PerceptionStage`] as in virtual time, each on its own
//! thread and the monotonic clock.
//!
//! - control thread: [`run_deadline_loop`] at `control.rate_hz` on absolute deadlines (optional
//!   SCHED_FIFO and CPU affinity), reading operator requests from a lock-free queue, handing
//!   states, events and loop statistics out without locks or allocation;
//! - perception thread: capture → model → geometry → soft sync every perception period, the
//!   observation through the lock-free swap, anchors and JPEG frames out for telemetry;
//! - the simulated hardware (arm controller, gripper, physics) on a third thread, stepped along
//!   the wall clock as a real controller would run beside us.
//!
//! With `control.synchronous` (the ablation) there is no perception thread: the control cycle
//! captures and perceives every perception period itself and waits for it, as in virtual time.
//!
//! Telemetry (Zenoh, tokio) only ever reads the queues here: it can stall without the control
//! stream noticing.

use super::backend::{Arm, Camera, Gripper};
use super::perception_stream::PerceptionStage;
use super::plan::ThreadPlanner;
use super::sim::SimCell;
use super::sync::{StateHistory, StateSample};
use super::{Channels, Controller};
use crate::deploy::slot::ModelSlot;
use crate::servo::timing::{
    apply_realtime, monotonic_ns, run_deadline_loop, sleep_until_ns, Cycle, PeriodStats,
};
use crate::servo::DropOldest;
use agile_shared::camera::MountedCamera;
use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::UR5E;
use agile_shared::wire::{AnchorDetection, ControlStats, PerceptionStats};
use agile_sim::pose::PartPose;
use agile_sim::render::{Look, Renderer};
use agile_sim::workpiece::Workpiece;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// The simulated hardware ticks every 2 ms, as the arm model integrates.
const SIM_TICK_S: f64 = 0.002;

/// An operator request for the control thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Start a task toward this goal on the table (m).
    Start {
        /// Goal `[x, y]` (m).
        goal_xy_m: [f64; 2],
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

/// Control-loop statistics of the latest window, as f64 bits in atomics: the control thread
/// stores, telemetry loads, neither locks nor allocates.
#[derive(Debug, Default)]
pub struct LoopStats {
    rate_hz: AtomicU64,
    p50_us: AtomicU64,
    p99_us: AtomicU64,
    max_us: AtomicU64,
    misses: AtomicU64,
    cycles: AtomicU64,
}

impl LoopStats {
    fn store(&self, s: &ControlStats) {
        let st = |a: &AtomicU64, v: f64| a.store(v.to_bits(), Ordering::Relaxed);
        st(&self.rate_hz, s.rate_hz);
        st(&self.p50_us, s.period_error_p50_us);
        st(&self.p99_us, s.period_error_p99_us);
        st(&self.max_us, s.period_error_max_us);
        self.misses.store(s.deadline_misses, Ordering::Relaxed);
        // Written last, read first: a reader that sees the new count sees the new window.
        self.cycles.store(s.cycles, Ordering::Release);
    }

    /// The latest window (zeros before the first one closes).
    pub fn load(&self) -> ControlStats {
        let cycles = self.cycles.load(Ordering::Acquire);
        let ld = |a: &AtomicU64| f64::from_bits(a.load(Ordering::Relaxed));
        ControlStats {
            rate_hz: ld(&self.rate_hz),
            period_error_p50_us: ld(&self.p50_us),
            period_error_p99_us: ld(&self.p99_us),
            period_error_max_us: ld(&self.max_us),
            deadline_misses: self.misses.load(Ordering::Relaxed),
            cycles,
        }
    }
}

/// One perception result for telemetry.
#[derive(Debug, Clone)]
pub struct AnchorOut {
    /// Exposure time (ns, agent clock).
    pub capture_ns: u64,
    /// The detection, or `None`.
    pub detection: Option<AnchorDetection>,
    /// Inference time (µs).
    pub t_inf_us: u64,
    /// Version of the model that perceived it.
    pub model_version: Arc<String>,
}

/// One colour frame, JPEG-encoded on the perception thread.
#[derive(Debug, Clone)]
pub struct JpegFrame {
    /// Exposure time (ns, agent clock).
    pub capture_ns: u64,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The JPEG file.
    pub jpeg: Vec<u8>,
}

/// Perception counters over a metrics window.
#[derive(Debug, Default)]
struct PerceptionWindow {
    t_inf_us: Vec<u64>,
    frames: u64,
    sync_rejections: u64,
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
    pub captures: DropOldest<super::backend::Capture>,
    window: Mutex<PerceptionWindow>,
    /// Every control cycle since start, written when the control thread ends.
    control_total: Mutex<Option<ControlStats>>,
    /// The perception model and its hot-swap handoff.
    pub models: Arc<ModelSlot>,
    /// Set to end every thread.
    pub shutdown: AtomicBool,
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
        }
    }
}

/// Why the agent could not start or act.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A thread could not be spawned.
    #[error("spawning the {0} thread: {1}")]
    Spawn(&'static str, std::io::Error),
    /// The simulated cell refused a part.
    #[error("loading part `{part}` into the simulated cell: {detail}")]
    Place {
        /// Part name.
        part: String,
        /// Why.
        detail: String,
    },
}

/// The simulated hardware the agent drives in real time.
pub struct SimRig {
    /// The world.
    pub cell: SimCell,
    /// The camera's renderer.
    pub renderer: Arc<Renderer>,
    /// Lighting and appearance.
    pub look: Look,
    /// Sensor-noise seed.
    pub seed: u64,
}

/// The running agent: owns the threads; stopping or dropping it joins them.
pub struct Agent {
    handle: AgentHandle,
    threads: Vec<(&'static str, JoinHandle<()>)>,
}

/// What the command handler and telemetry hold of a running agent.
#[derive(Clone)]
pub struct AgentHandle {
    shared: Arc<Shared>,
    cell: SimCell,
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
                Request::Start { goal_xy_m } => {
                    self.ctrl.set_goal(goal_xy_m);
                    self.ctrl.start_task(now);
                }
                Request::Stop => self.ctrl.stop_task("operator stop", now),
                Request::Reset => {
                    if let Ok(s) = self.arm.read() {
                        self.ctrl.reset(s.q);
                    }
                }
                Request::OpenGripper => self.ctrl.open_gripper(now, &mut self.gripper),
                Request::Home => self.ctrl.home(now),
            }
        }
        self.ctrl.cycle(now, &mut self.arm, &mut self.gripper);
        !self.shared.shutdown.load(Ordering::Relaxed)
    }
}

impl Agent {
    /// Starts the three threads on `rig` with `stage` as the perception pipeline (running model
    /// `model_version`); the camera's calibration `camera` sizes the JPEG frames.
    pub fn spawn(
        cfg: &EdgeConfig,
        rig: SimRig,
        stage: PerceptionStage,
        camera: MountedCamera,
        model_version: String,
    ) -> Result<Self, AgentError> {
        let q0 = rig.cell.lock().q();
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
            models: Arc::new(ModelSlot::new(model_version)),
            shutdown: AtomicBool::new(false),
            start_ns: monotonic_ns(),
        });
        let mut agent = Agent {
            handle: AgentHandle {
                shared: shared.clone(),
                cell: rig.cell.clone(),
            },
            threads: Vec::new(),
        };
        let cell = rig.cell.clone();
        let sh = shared.clone();
        agent.spawn_thread("sim-clock", move || {
            cell.run_clock(SIM_TICK_S, &sh.shutdown)
        })?;

        let perception = PerceptionLoop {
            stage,
            camera: rig
                .cell
                .camera(rig.renderer.clone(), rig.look.clone(), rig.seed),
            history: StateHistory::new(256, cfg.perception.sync_eps_ms),
            shared: shared.clone(),
            period_ns: (1e9 / cfg.perception.rate_hz).round() as u64,
            jpeg_every: jpeg_divider(cfg.perception.rate_hz, cfg.telemetry.camera_jpeg_hz),
            jpeg_quality: cfg.telemetry.jpeg_quality,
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
            arm: rig.cell.arm(),
            gripper: rig.cell.gripper(),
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
        })?;
        if let Some(mut perception) = perception {
            agent.spawn_thread("perception", move || perception.run())?;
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
        self.handle.shared.shutdown.store(true, Ordering::Relaxed);
        for (name, h) in self.threads.drain(..) {
            if h.join().is_err() {
                tracing::error!("the {name} thread panicked");
            }
        }
    }

    /// Stops and joins every thread; returns the control loop's statistics over the whole run.
    pub fn shutdown(mut self) -> Option<ControlStats> {
        self.stop_threads();
        let total = self.handle.shared.control_total.lock();
        *total.unwrap_or_else(|p| p.into_inner())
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

    /// Lowers the e-stop and asks the control thread to resume holding.
    pub fn reset(&self) {
        self.shared.ch.estop.store(false, Ordering::Release);
        self.request(Request::Reset);
    }

    /// Loads `part` at `pose` into the simulated cell (the operator putting a part down).
    pub fn place_part(&self, part: Workpiece, pose: PartPose) -> Result<(), AgentError> {
        let name = part.name().to_string();
        self.cell
            .lock()
            .place(part, pose)
            .map_err(|e| AgentError::Place {
                part: name,
                detail: e.to_string(),
            })
    }

    /// The simulated cell (for the judge and for tests).
    pub fn cell(&self) -> &SimCell {
        &self.cell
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
    size: (u32, u32),
}

impl<C: Camera> PerceptionLoop<C> {
    fn run(&mut self) {
        let mut next = monotonic_ns() + self.period_ns;
        let mut k = 0u64;
        while !self.shared.shutdown.load(Ordering::Relaxed) {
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
        self.shared.models.apply(self.stage.perception_mut());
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
                }
                self.shared.anchors.push(AnchorOut {
                    capture_ns: frame.stamp_ns,
                    detection: r.perceived.detection.clone(),
                    t_inf_us: r.perceived.t_inf_us,
                    model_version: self.shared.models.running(),
                });
                self.shared.ch.observations.publish(r.observation);
            }
            Err(e) => tracing::warn!("perception: {e}"),
        }
        if self.jpeg_every > 0 && k.is_multiple_of(self.jpeg_every) {
            let (w, h) = self.size;
            match encode_jpeg(&frame.rgb, w, h, self.jpeg_quality) {
                Ok(jpeg) => self.shared.frames.push(JpegFrame {
                    capture_ns: frame.stamp_ns,
                    width: w,
                    height: h,
                    jpeg,
                }),
                Err(e) => tracing::warn!("jpeg: {e}"),
            }
        }
    }
}

/// Encodes an RGB8 image as JPEG.
pub fn encode_jpeg(rgb: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, String> {
    let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(format!("{width}x{height} is too large for JPEG"));
    };
    let mut out = Vec::with_capacity(rgb.len() / 8);
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(rgb, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| e.to_string())?;
    Ok(out)
}
