//! The simulated backends: the arm, gripper and camera of one [`World`], shared behind a mutex.
//! The camera copies what it needs under the lock and renders outside it, so a 20 ms render
//! never holds the world the control loop steps.

use super::backend::{
    Arm, ArmState, BackendError, Camera, Capture, Gripper, GripperState, ServoSettings,
};
use crate::servo::timing::{monotonic_ns, sleep_until_ns};
use agile_shared::kinematics::Joints;
use agile_sim::arm::ServoParams;
use agile_sim::render::{Look, Renderer};
use agile_sim::workpiece::Workpiece;
use agile_sim::world::World;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

/// A world shared by the simulated backends.
#[derive(Debug, Clone)]
pub struct SimCell {
    world: Arc<Mutex<World>>,
}

impl SimCell {
    /// Shares `world`.
    pub fn new(world: World) -> Self {
        Self {
            world: Arc::new(Mutex::new(world)),
        }
    }

    /// Locks the world (a poisoned lock is still the world: the panic was elsewhere).
    pub fn lock(&self) -> MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Steps the world along the wall clock every `tick_s` on absolute deadlines (the arm
    /// controller, gripper and physics run on their own, as the hardware would) until `stop`.
    pub fn run_clock(&self, tick_s: f64, stop: &AtomicBool) {
        let tick_ns = (tick_s * 1e9).round().max(1.0) as u64;
        let mut last = monotonic_ns();
        let mut next = last + tick_ns;
        while !stop.load(Ordering::Relaxed) {
            sleep_until_ns(next);
            let now = monotonic_ns();
            self.lock().step((now - last) as f64 / 1e9);
            last = now;
            next += tick_ns;
            if next < now {
                next = now + tick_ns;
            }
        }
    }

    /// The arm.
    pub fn arm(&self) -> SimArm {
        SimArm { cell: self.clone() }
    }

    /// The gripper.
    pub fn gripper(&self) -> SimGripper {
        SimGripper { cell: self.clone() }
    }

    /// The camera, rendering with `look` and sensor-noise seed `seed`.
    pub fn camera(&self, renderer: Arc<Renderer>, look: Look, seed: u64) -> SimCamera {
        let part = self.lock().part().clone();
        SimCamera {
            cell: self.clone(),
            renderer,
            part,
            look,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

/// The simulated UR arm.
#[derive(Debug, Clone)]
pub struct SimArm {
    cell: SimCell,
}

impl Arm for SimArm {
    fn read(&mut self) -> Result<ArmState, BackendError> {
        let w = self.cell.lock();
        let wr = w.wrench();
        Ok(ArmState {
            q: w.q(),
            qd: w.qd(),
            wrench: [
                wr.force_n[0],
                wr.force_n[1],
                wr.force_n[2],
                wr.torque_nm[0],
                wr.torque_nm[1],
                wr.torque_nm[2],
            ],
        })
    }

    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), BackendError> {
        self.cell
            .lock()
            .servo_j(
                *q,
                ServoParams {
                    t_s: s.t_s,
                    lookahead_s: s.lookahead_s,
                    gain: s.gain,
                },
            )
            .map_err(|e| BackendError::Arm(e.to_string()))
    }

    fn stop(&mut self) {
        self.cell.lock().stop_j();
    }
}

/// The simulated 2F-85.
#[derive(Debug, Clone)]
pub struct SimGripper {
    cell: SimCell,
}

impl Gripper for SimGripper {
    fn command(
        &mut self,
        width_mm: f64,
        speed_mm_s: f64,
        force_n: f64,
    ) -> Result<(), BackendError> {
        self.cell
            .lock()
            .grip(width_mm, speed_mm_s, force_n)
            .map_err(|e| BackendError::Gripper(e.to_string()))
    }

    fn read(&mut self) -> Result<GripperState, BackendError> {
        let (width_mm, object) = self.cell.lock().gripper_state();
        Ok(GripperState { width_mm, object })
    }
}

/// The simulated RealSense: the renderer on the world's resting part.
pub struct SimCamera {
    cell: SimCell,
    renderer: Arc<Renderer>,
    part: Workpiece,
    look: Look,
    rng: ChaCha8Rng,
}

impl Camera for SimCamera {
    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, BackendError> {
        let pose = {
            let w = self.cell.lock();
            if w.part().name() != self.part.name() {
                // Another part was loaded: copy it once, render outside the lock as always.
                self.part = w.part().clone();
            }
            w.resting_pose()
        };
        let Some(pose) = pose else {
            return Ok(None);
        };
        let f = self
            .renderer
            .render(&self.part, &pose, &self.look, &mut self.rng);
        Ok(Some(Capture {
            stamp_ns: now_ns,
            rgb: f.color.data,
            depth: f.depth.data,
        }))
    }
}
