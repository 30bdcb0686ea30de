//! [`UrArm`]: the agent's [`Arm`] on a UR controller.
//!
//! `connect` opens RTDE and sets up the recipes; `start` sends the control program, starts the
//! stream and waits until the program reports ready; then an I/O thread owns the socket. Each
//! state package it receives becomes a [`Sample`] (pushed into a drop-oldest queue), and after
//! each it sends the newest command the control thread left (a one-slot queue), so sockets
//! stay off the control thread and a command waits at most one controller period.
//!
//! Safety: every sample carries robot mode, safety mode and runtime state. A safety stop or a
//! stopped program is reported by `read` once, as a named fault, and `servo_j` is refused until
//! the operator has cleared the cause and the program is restarted (`Arm::rearm` on the
//! agent's reset, or [`UrArm::restart_program`]):
//! the driver never recovers by itself. A silent link is reported within `lost_after_periods`
//! control periods (the controller's watchdog stops the arm); after `timeout_s` of silence or
//! a socket error the I/O thread reconnects the stream (not the program) when the controller
//! answers again.

use super::session::{send_program, Command, Link, OUTPUTS};
use super::{UrError, UrSettings};
use crate::drivers::{Arm, ArmState, Device, DriverError, Lifecycle, ServoSettings};
use crate::servo::timing::monotonic_ns;
use agile_shared::kinematics::Joints;
use agile_shared::rtde::{RobotMode, RuntimeState, SafetyMode, Value};
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One state package, as the I/O thread received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The controller's own clock (s since it started): RTDE `timestamp`.
    pub controller_time_s: f64,
    /// The edge's monotonic clock when the package arrived (ns).
    pub edge_ns: u64,
    /// `actual_q` (rad).
    pub q: Joints,
    /// `actual_qd` (rad/s).
    pub qd: Joints,
    /// `actual_TCP_force` (N, N·m).
    pub wrench: [f64; 6],
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `runtime_state`.
    pub runtime_state: u32,
    /// `output_int_register_0` (1 = the program is ready).
    pub ready: i32,
}

impl Sample {
    pub(super) fn from_values(v: &[Value], edge_ns: u64) -> Option<Sample> {
        let int = |i: usize| v.get(i).and_then(Value::as_i64);
        Some(Sample {
            controller_time_s: v.first()?.as_f64()?,
            edge_ns,
            q: v.get(1)?.as_vector6d()?,
            qd: v.get(2)?.as_vector6d()?,
            wrench: v.get(3)?.as_vector6d()?,
            robot_mode: i32::try_from(int(4)?).ok()?,
            safety_mode: i32::try_from(int(5)?).ok()?,
            runtime_state: u32::try_from(int(6)?).ok()?,
            ready: i32::try_from(int(7)?).ok()?,
        })
    }

    /// The first reason this sample forbids motion, if any.
    pub fn problem(&self, last_text: Option<&str>) -> Option<UrError> {
        let safety = SafetyMode::from_code(self.safety_mode).unwrap_or(SafetyMode::Undefined);
        if !safety.allows_motion() {
            return Some(UrError::Safety {
                mode: safety.name(),
            });
        }
        let mode = RobotMode::from_code(self.robot_mode).unwrap_or(RobotMode::NoController);
        if mode != RobotMode::Running {
            return Some(UrError::NotRunning { mode: mode.name() });
        }
        let rt = RuntimeState::from_code(self.runtime_state).unwrap_or(RuntimeState::Stopped);
        if rt != RuntimeState::Playing {
            return Some(UrError::ProgramStopped {
                state: rt.name(),
                last_message: last_text.map(str::to_owned),
            });
        }
        None
    }
}

/// What the control thread and the I/O thread share: queues and flags, no locks.
struct IoShared {
    samples: ArrayQueue<Sample>,
    commands: ArrayQueue<Command>,
    /// The controller's text messages, newest kept.
    texts: ArrayQueue<String>,
    up: AtomicBool,
    stop: AtomicBool,
    holding: AtomicBool,
    commanded: AtomicBool,
    restart: AtomicBool,
    reconnects: AtomicU64,
}

/// The arm of a UR controller over RTDE.
pub struct UrArm {
    settings: UrSettings,
    link: Option<Link>,
    shared: Arc<IoShared>,
    io: Option<JoinHandle<()>>,
    last: Option<Sample>,
    /// The controller's newest text message (names why a program stopped).
    last_text: Option<String>,
    /// The state (safety mode, robot mode, runtime state) `read` last reported a problem in,
    /// so each is reported once.
    reported: Option<(i32, i32, u32)>,
}

impl UrArm {
    /// A driver for the controller `settings` names (nothing is opened until `connect`).
    pub fn new(settings: UrSettings) -> Self {
        Self {
            settings,
            link: None,
            shared: Arc::new(IoShared {
                samples: ArrayQueue::new(16),
                commands: ArrayQueue::new(1),
                texts: ArrayQueue::new(4),
                up: AtomicBool::new(false),
                stop: AtomicBool::new(false),
                holding: AtomicBool::new(false),
                commanded: AtomicBool::new(false),
                restart: AtomicBool::new(false),
                reconnects: AtomicU64::new(0),
            }),
            io: None,
            last: None,
            last_text: None,
            reported: None,
        }
    }

    /// The newest sample, with the controller's clock beside the edge's (soft sync).
    pub fn last_sample(&self) -> Option<Sample> {
        self.last
    }

    /// Times the I/O thread has re-opened the stream after losing it.
    pub fn reconnects(&self) -> u64 {
        self.shared.reconnects.load(Ordering::Relaxed)
    }

    /// Whether the stream is up.
    pub fn link_up(&self) -> bool {
        self.shared.up.load(Ordering::Acquire)
    }

    /// Sends the control program again (after the operator cleared a stop). The arm holds
    /// where it is until the next `servo_j`.
    pub fn restart_program(&mut self) {
        self.shared.commanded.store(false, Ordering::Release);
        self.shared.restart.store(true, Ordering::Release);
        self.reported = None;
    }

    fn err(&self, e: UrError) -> DriverError {
        DriverError::fault(Device::Arm, e)
    }

    fn drain(&mut self) {
        while let Some(s) = self.shared.samples.pop() {
            self.last = Some(s);
        }
        while let Some(t) = self.shared.texts.pop() {
            self.last_text = Some(t);
        }
    }

    fn lost_after_ns(&self) -> u64 {
        (self.settings.control_period_s * self.settings.lost_after_periods * 1e9) as u64
    }
}

impl Lifecycle for UrArm {
    fn connect(&mut self) -> Result<(), DriverError> {
        let link = Link::open(&self.settings).map_err(|e| self.err(e))?;
        let v = link.version;
        tracing::info!(
            "UR controller {}.{}.{}.{} at {}: RTDE v2 at {} Hz",
            v.major,
            v.minor,
            v.bugfix,
            v.build,
            link.client.endpoint(),
            v.rate_hz().unwrap_or(0.0)
        );
        self.link = Some(link);
        Ok(())
    }

    fn start(&mut self) -> Result<(), DriverError> {
        let mut link = self.link.take().ok_or(DriverError::NotStarted {
            device: Device::Arm,
        })?;
        let first = link.launch(&self.settings).map_err(|e| self.err(e))?;
        self.last = Some(first);
        self.shared.stop.store(false, Ordering::Release);
        self.shared.up.store(true, Ordering::Release);
        let shared = Arc::clone(&self.shared);
        let settings = self.settings.clone();
        self.io = Some(std::thread::spawn(move || {
            io_thread(link, &shared, &settings)
        }));
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.io.take() {
            let _ = t.join();
        }
        if let Some(l) = self.link.take() {
            l.close(&self.settings);
        }
        Ok(())
    }
}

impl Arm for UrArm {
    fn read(&mut self) -> Result<ArmState, DriverError> {
        self.drain();
        let last = self.last.ok_or(DriverError::NotStarted {
            device: Device::Arm,
        })?;
        let age = monotonic_ns().saturating_sub(last.edge_ns);
        if !self.shared.up.load(Ordering::Acquire) || age > self.lost_after_ns() {
            return Err(self.err(UrError::LinkLost {
                waited_ms: age / 1_000_000,
            }));
        }
        // Keyed on the state, not the message: a later text does not re-report it. Checked
        // without the message (no allocation each cycle of a lasting stop); the message is
        // attached only to the one report.
        let key = (last.safety_mode, last.robot_mode, last.runtime_state);
        if last.problem(None).is_some() {
            if self.reported != Some(key) {
                self.reported = Some(key);
                if let Some(p) = last.problem(self.last_text.as_deref()) {
                    return Err(self.err(p));
                }
            }
        } else {
            self.reported = None;
        }
        Ok(ArmState {
            q: last.q,
            qd: last.qd,
            wrench: last.wrench,
        })
    }

    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), DriverError> {
        let last = self.last.ok_or(DriverError::NotStarted {
            device: Device::Arm,
        })?;
        if !self.shared.up.load(Ordering::Acquire) {
            return Err(self.err(UrError::LinkLost {
                waited_ms: monotonic_ns().saturating_sub(last.edge_ns) / 1_000_000,
            }));
        }
        if let Some(p) = last.problem(self.last_text.as_deref()) {
            return Err(self.err(p));
        }
        self.shared.holding.store(false, Ordering::Release);
        self.shared
            .commands
            .force_push(Command::Servo { q: *q, s: *s });
        Ok(())
    }

    fn stop_j(&mut self) {
        self.shared.holding.store(true, Ordering::Release);
        self.shared.commands.force_push(Command::Stop);
    }

    /// Restarts the control program when it is not running (a watchdog, a cleared safety stop,
    /// the pendant stopped it); the agent re-seeds its spline from the measured joints.
    fn rearm(&mut self) -> Result<(), DriverError> {
        self.drain();
        let running = self
            .last
            .is_some_and(|s| s.runtime_state == RuntimeState::Playing.code());
        if !running {
            self.restart_program();
        }
        Ok(())
    }
}

impl Drop for UrArm {
    fn drop(&mut self) {
        let _ = Lifecycle::stop(self);
    }
}

/// Serves the link until `stop`, reconnecting the stream when it is lost.
fn io_thread(link: Link, shared: &IoShared, s: &UrSettings) {
    let mut link = Some(link);
    let mut warned = Instant::now() - Duration::from_secs(60);
    while !shared.stop.load(Ordering::Acquire) {
        let l = match link.take() {
            Some(l) => l,
            None => match Link::open(s).and_then(|mut l| {
                l.client
                    .start(Duration::from_secs_f64(s.timeout_s))
                    .map(|()| l)
            }) {
                Ok(l) => {
                    shared.reconnects.fetch_add(1, Ordering::Relaxed);
                    tracing::info!("UR: RTDE stream re-opened");
                    l
                }
                Err(e) => {
                    if warned.elapsed() > Duration::from_secs(5) {
                        tracing::warn!("UR: reconnecting: {e}");
                        warned = Instant::now();
                    }
                    std::thread::sleep(Duration::from_millis(200));
                    continue;
                }
            },
        };
        shared.up.store(true, Ordering::Release);
        match stream(l, shared, s) {
            Ok(l) => {
                l.close(s);
                return;
            }
            Err(e) => {
                shared.up.store(false, Ordering::Release);
                tracing::error!("UR: link lost: {e}");
            }
        }
    }
}

/// Receives states and sends commands until `stop` (returns the link to be closed) or an
/// error (the link is gone).
///
/// Two thresholds: a silence of `lost_after_periods` marks the link down at once (`read` then
/// reports it and the agent ends its task), but the connection is only dropped and reopened
/// after `timeout_s` of silence or on a socket error — a stall of a few milliseconds on a busy
/// host is not a reason to tear down TCP, and reconnecting would lengthen it.
fn stream(mut link: Link, shared: &IoShared, s: &UrSettings) -> Result<Link, UrError> {
    let lost_after = Duration::from_secs_f64(s.control_period_s * s.lost_after_periods);
    let dead_after = Duration::from_secs_f64(s.timeout_s).max(lost_after);
    let mut last_state = Instant::now();
    let rate = link.version.rate_hz()?;
    // Keep-alives (idle before the first command, stop while holding) once a control period.
    let keepalive_every = (rate * s.control_period_s).round().max(1.0) as u64;
    let mut values = Vec::with_capacity(OUTPUTS.len());
    let mut n: u64 = 0;
    while !shared.stop.load(Ordering::Acquire) {
        if shared.restart.swap(false, Ordering::AcqRel) {
            send_program(s)?;
        }
        let sample = match link.sample(Instant::now() + lost_after, &mut values) {
            Ok(sample) => sample,
            Err(UrError::Timeout { .. }) if last_state.elapsed() < dead_after => {
                shared.up.store(false, Ordering::Release);
                continue;
            }
            Err(UrError::Timeout { .. }) => {
                return Err(UrError::LinkLost {
                    waited_ms: last_state.elapsed().as_millis() as u64,
                })
            }
            Err(e) => return Err(e),
        };
        last_state = Instant::now();
        shared.up.store(true, Ordering::Release);
        shared.samples.force_push(sample);
        if let Some(t) = link.client.last_text.take() {
            shared.texts.force_push(t);
        }
        n += 1;
        match shared.commands.pop() {
            Some(c) => {
                shared.commanded.store(true, Ordering::Release);
                link.send(Some(c), s)?;
            }
            None if n.is_multiple_of(keepalive_every) => {
                if !shared.commanded.load(Ordering::Acquire) {
                    link.send(None, s)?;
                } else if shared.holding.load(Ordering::Acquire) {
                    link.send(Some(Command::Stop), s)?;
                }
            }
            None => {}
        }
    }
    Ok(link)
}
