//! Virtual time: the same controller, perception stage and simulated backends, stepped by one
//! deterministic scheduler instead of threads and clocks, faster than real time.
//!
//! Events are control deadlines (every control period), camera exposures (every perception
//! period, offset by a fixed phase so they do not coincide with control ticks), and inference
//! completions. Inference really runs (the ONNX model on the rendered frame); its result is
//! delivered `latency` after the exposure — the measured T_inf, or the configured
//! `perception.virtual_latency_ms`. In the asynchronous mode control ticks continue meanwhile;
//! in the synchronous mode (the ablation) the control cycle that takes the frame waits for the
//! inference, and deadlines that pass meanwhile are missed.

use crate::agent::perception_stream::{Observation, PerceptionStage};
use crate::agent::sync::{StateHistory, StateSample};
use crate::agent::{Channels, Controller, TaskEvent, TaskFault};
use crate::drivers::sim::SimCell;
use crate::drivers::{Arm, Camera};
use crate::servo::Fault;
use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::UR5E;
use agile_sim::judge::{judge, EpisodeLog, Goal, Incident, Verdict, CRITERIA};
use agile_sim::pose::PartPose;
use agile_sim::render::{Look, Renderer};
use agile_sim::workpiece::Workpiece;
use agile_sim::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Camera exposures lag control deadlines by this much (ns): the camera runs on its own clock.
const CAMERA_PHASE_NS: u64 = 3_000_000;
/// After the task ends the world runs this much longer, so a released part settles (s).
const SETTLE_S: f64 = 0.5;
/// Mixed into the episode's seed for the latency profile's draws.
const LATENCY_STREAM: u64 = 0x6c61_7465_6e63_7921;

/// One episode's set-up.
pub struct Episode<'a> {
    /// The agent's configuration (`control.synchronous` picks the mode).
    pub cfg: &'a EdgeConfig,
    /// The part.
    pub part: &'a Workpiece,
    /// Where it starts.
    pub pose: PartPose,
    /// Lighting and appearance of the frames.
    pub look: Look,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Goal yaw of the part's major axis (world, rad, modulo π), or `None` for any yaw.
    pub goal_yaw_rad: Option<f64>,
}

/// What an episode gave.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    /// The agent's own view: `Ok` when it saw the part front up on the goal.
    pub agent: Option<Result<(), TaskFault>>,
    /// The judge's verdict.
    pub verdict: Verdict,
    /// What the judge read.
    pub log: EpisodeLog,
    /// Events, stamped (virtual ns).
    pub events: Vec<(u64, TaskEvent)>,
    /// Frames processed.
    pub frames: u64,
    /// Soft-sync rejections.
    pub sync_rejected: u64,
    /// Measured inference times (µs).
    pub t_inf_us: Vec<u64>,
    /// The latency each inference was delivered with (ms): the measured T_inf, or the emulated
    /// one of `perception.virtual_latency_ms` (± its jitter).
    pub latency_ms: Vec<f64>,
    /// Control cycles run.
    pub cycles: u64,
    /// Control deadlines missed (the synchronous mode's stalls).
    pub deadline_misses: u64,
    /// Primitives started.
    pub primitives: u32,
    /// Every control cycle's state sample (measured joints, commanded joints, wrist wrench).
    pub states: Vec<StateSample>,
}

/// Runs one episode to its end (or the judge's timeout) in virtual time.
pub fn run_episode(
    ep: &Episode<'_>,
    stage: &mut PerceptionStage,
    renderer: &Arc<Renderer>,
) -> EpisodeReport {
    let cfg = ep.cfg;
    let q0 = cfg.task.home_q_rad;
    let cell = SimCell::new(World::new(UR5E, q0, ep.part.clone(), ep.pose));
    let (mut arm, mut gripper) = (cell.arm(), cell.gripper());
    let mut camera = cell.camera(renderer.clone(), ep.look.clone(), ep.seed);
    camera.set_clock_offset_ms(cfg.backend.sim_camera_clock_offset_ms);
    let ch = Channels::new(64, 256);
    let mut ctrl = Controller::new(cfg, UR5E, q0, ch.clone());
    ctrl.set_view(*stage.perception().camera());
    let period_ns = (1e9 / cfg.control.rate_hz).round() as u64;
    let cam_period_ns = (1e9 / cfg.perception.rate_hz).round() as u64;
    let sync_mode = cfg.control.synchronous;
    let mut history = StateHistory::new(256, cfg.perception.sync_eps_ms);
    // Its own stream, so a latency profile's draws leave the frames' noise as it was.
    let mut latency_rng = ChaCha8Rng::seed_from_u64(ep.seed ^ LATENCY_STREAM);
    let log = cell.lock().episode_log();
    let mut report = EpisodeReport {
        agent: None,
        verdict: judge(&CRITERIA, &goal(cfg, ep.part, ep.goal_yaw_rad), &log),
        log,
        events: Vec::new(),
        frames: 0,
        sync_rejected: 0,
        t_inf_us: Vec::new(),
        latency_ms: Vec::new(),
        cycles: 0,
        deadline_misses: 0,
        primitives: 0,
        states: Vec::new(),
    };
    let mut now_ns = 0u64;
    let advance = |to_ns: u64, now_ns: &mut u64| {
        if to_ns > *now_ns {
            cell.lock().step((to_ns - *now_ns) as f64 / 1e9);
            *now_ns = to_ns;
        }
    };
    ctrl.set_goal(cfg.task.goal_xy_m, ep.goal_yaw_rad);
    ctrl.start_task(0);
    let (mut next_ctrl, mut next_cam) = (0u64, CAMERA_PHASE_NS);
    let mut pending: Option<(u64, Observation)> = None;
    let timeout_ns = (CRITERIA.timeout_s * 1e9) as u64 + period_ns;
    let mut end_ns: Option<u64> = None;
    let drain = |history: &mut StateHistory, report: &mut EpisodeReport| {
        while let Some(s) = ch.states.pop() {
            report.states.push(s);
            history.push(s);
        }
    };
    // One frame through the stage; returns the observation and the latency to deliver it with.
    let mut perceive = |t_ns: u64,
                        history: &mut StateHistory,
                        report: &mut EpisodeReport|
     -> Option<(Observation, u64)> {
        let frame = camera.capture(t_ns).ok().flatten()?;
        let r = stage.process(&frame, history).ok()?;
        report.frames += 1;
        report.sync_rejected += u64::from(r.sync_rejected);
        report.t_inf_us.push(r.perceived.t_inf_us);
        let latency_ns = match cfg.perception.virtual_latency_ms {
            Some(ms) => {
                let sd = cfg.perception.virtual_latency_jitter_ms.unwrap_or(0.0);
                let z = agile_sim::render::standard_normal(&mut latency_rng).clamp(-3.0, 3.0);
                ((ms + sd * z).max(0.0) * 1e6) as u64
            }
            None => r.perceived.t_inf_us * 1000,
        };
        report.latency_ms.push(latency_ns as f64 / 1e6);
        Some((r.observation, latency_ns))
    };
    loop {
        let ready = pending.as_ref().map_or(u64::MAX, |p| p.0);
        let next = next_ctrl
            .min(ready)
            .min(if sync_mode { u64::MAX } else { next_cam });
        if next > timeout_ns || end_ns.is_some_and(|e| next > e) {
            break;
        }
        advance(next, &mut now_ns);
        if ready == next {
            if let Some((_, o)) = pending.take() {
                ch.observations.publish(o);
            }
            continue;
        }
        if !sync_mode && next_cam == next {
            drain(&mut history, &mut report);
            if let Some((o, lat)) = perceive(next, &mut history, &mut report) {
                pending = Some((next + lat.max(1), o));
            }
            next_cam += cam_period_ns;
            continue;
        }
        // A control deadline.
        let mut t = next;
        if sync_mode && next_cam <= next {
            // One loop: read the arm, capture, wait for inference, then control. The state read
            // with the frame is the one soft sync pairs it with.
            drain(&mut history, &mut report);
            if let Ok(a) = arm.read() {
                history.push(StateSample::of_reading(next, &a));
            }
            if let Some((o, lat)) = perceive(next, &mut history, &mut report) {
                advance(next + lat, &mut now_ns);
                t = now_ns;
                ch.observations.publish(o);
            }
            next_cam += cam_period_ns;
        }
        ctrl.cycle(t, &mut arm, &mut gripper);
        report.cycles += 1;
        drain(&mut history, &mut report);
        next_ctrl += period_ns;
        while next_ctrl < now_ns {
            next_ctrl += period_ns;
            report.deadline_misses += 1;
        }
        if end_ns.is_none() && ctrl.task().and_then(|t| t.outcome()).is_some() {
            end_ns = Some(now_ns + (SETTLE_S * 1e9) as u64);
        }
    }
    while let Some(e) = ch.events.pop() {
        report.events.push(e);
    }
    if let Some(t) = ctrl.task() {
        report.agent = t.outcome().cloned();
        report.primitives = t.primitives_used();
        if let Some(Err(TaskFault::Safety(Fault::Ik(e)))) = t.outcome() {
            // The gate's refusal is the controller's knowledge; the judge files it.
            cell.lock().report(Incident::IkFailure {
                detail: e.to_string(),
            });
        }
    }
    report.log = cell.lock().episode_log();
    report.verdict = judge(&CRITERIA, &goal(cfg, ep.part, ep.goal_yaw_rad), &report.log);
    report
}

/// The judge's goal for a task: front up, centred on the configured goal, the major axis at
/// `goal_yaw_rad` where the part has one (`None`: any yaw).
pub fn goal(cfg: &EdgeConfig, part: &Workpiece, goal_yaw_rad: Option<f64>) -> Goal {
    Goal::for_part(part, cfg.task.goal_xy_m, goal_yaw_rad, &CRITERIA)
}
