//! The arm's stream during calibration: its own thread sends servoJ every control period —
//! moving on homing-style joint legs ([`crate::agent::homing::Homing`]: up first, then across,
//! at a fraction of each joint's limits, every waypoint through the safety gate) and holding
//! still between moves — so the camera and the corner detection in the caller's thread never
//! starve a controller watchdog.

use crate::agent::homing::{Homing, HomingStep};
use crate::drivers::{Arm, ArmState, ServoSettings};
use crate::servo::timing::{monotonic_ns, sleep_until_ns};
use crate::servo::SafetyGate;
use agile_shared::kinematics::{Joints, UR5E};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

/// What the stream reports.
#[derive(Debug, Clone)]
pub struct Status {
    /// Moves finished (the last one holds).
    pub arrived: u64,
    /// The latest reading.
    pub state: ArmState,
    /// Why the stream stopped, if it did.
    pub fault: Option<String>,
}

/// The running stream.
pub struct Stream<A: Arm + Send + 'static> {
    moves: Sender<Joints>,
    status: Arc<Mutex<Status>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<A>>,
    sent: u64,
}

impl<A: Arm + Send + 'static> Stream<A> {
    /// Starts streaming `arm` (connected and started) every `servo.t_s`, holding where it is.
    pub fn start(mut arm: A, gate: SafetyGate, servo: ServoSettings) -> Result<Self, String> {
        let state = arm.read().map_err(|e| format!("reading the arm: {e}"))?;
        let status = Arc::new(Mutex::new(Status {
            arrived: 0,
            state,
            fault: None,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("calibrate-arm".into())
            .spawn({
                let (status, stop) = (status.clone(), stop.clone());
                move || {
                    run(&mut arm, &gate, servo, &rx, &status, &stop);
                    arm
                }
            })
            .map_err(|e| format!("starting the arm's stream thread: {e}"))?;
        Ok(Self {
            moves: tx,
            status,
            stop,
            thread: Some(thread),
            sent: 0,
        })
    }

    /// The latest status.
    pub fn status(&self) -> Status {
        self.status
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Moves to `q` and waits (at most `timeout`) until the arm is there and still for
    /// `settle`; the state then.
    pub fn move_to(
        &mut self,
        q: Joints,
        settle: Duration,
        timeout: Duration,
    ) -> Result<ArmState, String> {
        self.moves.send(q).map_err(|_| {
            self.status()
                .fault
                .unwrap_or_else(|| "the arm's stream ended".into())
        })?;
        self.sent += 1;
        let deadline = std::time::Instant::now() + timeout;
        let mut still_since: Option<std::time::Instant> = None;
        loop {
            let s = self.status();
            if let Some(f) = s.fault {
                return Err(f);
            }
            let now = std::time::Instant::now();
            if s.arrived >= self.sent {
                let at = (0..6).all(|j| (s.state.q[j] - q[j]).abs() < 2e-3);
                let still = (0..6).all(|j| s.state.qd[j].abs() < 2e-3);
                if at && still {
                    let since = *still_since.get_or_insert(now);
                    if now - since >= settle {
                        return Ok(s.state);
                    }
                } else {
                    still_since = None;
                }
            }
            if now > deadline {
                return Err(format!(
                    "the arm did not settle at the view within {:.0} s (at {:?}, moving {:?})",
                    timeout.as_secs_f64(),
                    s.state.q,
                    s.state.qd
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Stops the stream (the arm decelerates and holds) and hands the arm back.
    pub fn finish(mut self) -> Option<A> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

impl<A: Arm + Send + 'static> Drop for Stream<A> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run<A: Arm>(
    arm: &mut A,
    gate: &SafetyGate,
    servo: ServoSettings,
    moves: &Receiver<Joints>,
    status: &Mutex<Status>,
    stop: &AtomicBool,
) {
    let period_ns = (servo.t_s * 1e9).round().max(1.0) as u64;
    let fail = |arm: &mut A, why: String| {
        arm.stop_j();
        status.lock().unwrap_or_else(PoisonError::into_inner).fault = Some(why);
    };
    let mut q_cmd = match arm.read() {
        Ok(s) => s.q,
        Err(e) => return fail(arm, format!("reading the arm: {e}")),
    };
    let mut motion: Option<Homing> = None;
    let mut next = monotonic_ns() + period_ns;
    while !stop.load(Ordering::Relaxed) {
        if let Ok(target) = moves.try_recv() {
            match Homing::new(gate, &UR5E, q_cmd, target) {
                Ok(h) => motion = Some(h),
                Err(e) => return fail(arm, format!("planning the move to a view: {e}")),
            }
        }
        if let Some(h) = motion.as_mut() {
            match h.step(servo.t_s, gate, &q_cmd) {
                Ok(HomingStep::Waypoint(q)) => q_cmd = q,
                Ok(HomingStep::Done) => {
                    motion = None;
                    status
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .arrived += 1;
                }
                Err(e) => return fail(arm, format!("the move to a view: {e}")),
            }
        }
        if let Err(e) = arm.servo_j(&q_cmd, &servo) {
            return fail(arm, format!("streaming servoJ: {e}"));
        }
        match arm.read() {
            Ok(s) => status.lock().unwrap_or_else(PoisonError::into_inner).state = s,
            Err(e) => return fail(arm, format!("reading the arm: {e}")),
        }
        sleep_until_ns(next);
        next += period_ns;
        let now = monotonic_ns();
        if next < now {
            next = now + period_ns;
        }
    }
    arm.stop_j();
}
