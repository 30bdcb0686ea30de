//! The simulated cell (feature `sim`): the arm, gripper and camera of one [`World`], shared
//! behind a mutex, and the operator that puts parts down for a task.
//!
//! The camera copies what it needs under the lock and renders outside it, so a 20 ms render
//! never holds the world the control loop steps. In real time the arm's [`Lifecycle::start`]
//! starts the world's clock (the controller, gripper and physics stepping on their own, as the
//! hardware would); in virtual time the harness steps the world itself and starts nothing.

use super::{
    Arm, ArmState, Camera, Capture, CellOperator, Device, DriverError, Gripper, GripperState,
    Lifecycle, OperatorError, Rig, ServoSettings,
};
use crate::servo::timing::{monotonic_ns, sleep_until_ns};
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::Face;
use agile_sim::arm::ServoParams;
use agile_sim::catalog::{did127, DID127_SEED};
use agile_sim::render::{Look, Renderer};
use agile_sim::scene::{cell_renderer, random_pose};
use agile_sim::workpiece::Workpiece;
use agile_sim::world::World;
use agile_vision::camera::MountedCamera;
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// The simulated hardware ticks every 2 ms, as the arm model integrates.
pub const SIM_TICK_S: f64 = 0.002;

/// A world shared by the simulated drivers.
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

    /// Steps the world along the wall clock every `tick_s` on absolute deadlines until `stop`.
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

    /// The arm; stepped by whoever steps the world (virtual time).
    pub fn arm(&self) -> SimArm {
        SimArm {
            cell: self.clone(),
            clock: None,
            realtime: false,
        }
    }

    /// The arm whose `start` runs the world's clock on its own thread (real time).
    pub fn realtime_arm(&self) -> SimArm {
        SimArm {
            cell: self.clone(),
            clock: None,
            realtime: true,
        }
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
            clock_offset_ns: 0,
        }
    }
}

/// The simulated UR arm.
pub struct SimArm {
    cell: SimCell,
    /// The world's clock thread and its stop flag, while running.
    clock: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
    realtime: bool,
}

impl Lifecycle for SimArm {
    fn connect(&mut self) -> Result<(), DriverError> {
        Ok(())
    }

    fn start(&mut self) -> Result<(), DriverError> {
        if !self.realtime || self.clock.is_some() {
            return Ok(());
        }
        let stop = Arc::new(AtomicBool::new(false));
        let (cell, flag) = (self.cell.clone(), stop.clone());
        let h = std::thread::Builder::new()
            .name("sim-clock".into())
            .spawn(move || cell.run_clock(SIM_TICK_S, &flag))
            .map_err(|source| DriverError::Io {
                device: Device::Arm,
                endpoint: "the simulated controller's clock thread".into(),
                source,
            })?;
        self.clock = Some((stop, h));
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.cell.lock().stop_j();
        self.stop_clock();
        Ok(())
    }
}

impl SimArm {
    /// Ends the world's clock thread, if it runs.
    fn stop_clock(&mut self) {
        if let Some((flag, h)) = self.clock.take() {
            flag.store(true, Ordering::Relaxed);
            if h.join().is_err() {
                tracing::error!("the simulated controller's clock thread panicked");
            }
        }
    }
}

impl Drop for SimArm {
    fn drop(&mut self) {
        self.stop_clock();
    }
}

impl Arm for SimArm {
    fn read(&mut self) -> Result<ArmState, DriverError> {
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

    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), DriverError> {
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
            .map_err(|e| DriverError::fault(Device::Arm, e))
    }

    fn stop_j(&mut self) {
        self.cell.lock().stop_j();
    }
}

/// The simulated 2F-85.
#[derive(Debug, Clone)]
pub struct SimGripper {
    cell: SimCell,
}

/// The simulated gripper and camera have no session of their own: the world is always there.
macro_rules! sessionless {
    ($($t:ty),*) => {$(
        impl Lifecycle for $t {
            fn connect(&mut self) -> Result<(), DriverError> {
                Ok(())
            }

            fn start(&mut self) -> Result<(), DriverError> {
                Ok(())
            }

            fn stop(&mut self) -> Result<(), DriverError> {
                Ok(())
            }
        }
    )*};
}

sessionless!(SimGripper, SimCamera);

impl Gripper for SimGripper {
    fn command(&mut self, width_mm: f64, speed_mm_s: f64, force_n: f64) -> Result<(), DriverError> {
        self.cell
            .lock()
            .grip(width_mm, speed_mm_s, force_n)
            .map_err(|e| DriverError::fault(Device::Gripper, e))
    }

    fn read(&mut self) -> Result<GripperState, DriverError> {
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
    /// Added to the agent's clock to stamp frames (ns): the camera's clock is its own.
    clock_offset_ns: i64,
}

impl SimCamera {
    /// Stamps frames on a clock running `ms` ahead of the agent's (negative: behind), as a
    /// networked camera's would (`backend.sim_camera_clock_offset_ms`).
    pub fn set_clock_offset_ms(&mut self, ms: f64) {
        self.clock_offset_ns = (ms * 1e6).round() as i64;
    }
}

impl Camera for SimCamera {
    fn calibration(&self) -> MountedCamera {
        *self.renderer.camera()
    }

    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, DriverError> {
        let (pose, board) = {
            let w = self.cell.lock();
            if w.part().name() != self.part.name() {
                // Another part was loaded: copy it once, render outside the lock as always.
                self.part = w.part().clone();
            }
            (w.resting_pose(), w.board())
        };
        let Some(pose) = pose else {
            return Ok(None);
        };
        let mut f = self
            .renderer
            .render(&self.part, &pose, &self.look, &mut self.rng);
        if let Some((board, world_from_board)) = board {
            self.renderer.overlay_board(
                &mut f,
                &board,
                &world_from_board,
                &self.look,
                &mut self.rng,
            );
        }
        let stamp_ns = (i128::from(now_ns) + i128::from(self.clock_offset_ns)).max(0) as u64;
        Ok(Some(Capture {
            stamp_ns,
            rgb: f.color.data,
            depth: f.depth.data,
        }))
    }
}

/// The parts a simulated cell can put down: DID-127-sim first, then the user's part files
/// (`backend.parts`). Reads as the slice of all of them.
#[derive(Debug, Clone)]
pub struct CellParts {
    parts: Vec<Workpiece>,
    catalog_len: usize,
}

impl CellParts {
    /// DID-127-sim's parts.
    pub fn catalog(&self) -> &[Workpiece] {
        &self.parts[..self.catalog_len]
    }

    /// The user's part files' parts.
    pub fn files(&self) -> &[Workpiece] {
        &self.parts[self.catalog_len..]
    }
}

impl std::ops::Deref for CellParts {
    type Target = [Workpiece];

    fn deref(&self) -> &[Workpiece] {
        &self.parts
    }
}

/// The simulated cell's operator: puts catalog parts down at seeded random poses.
pub struct SimOperator {
    cell: SimCell,
    parts: CellParts,
    rng: ChaCha8Rng,
}

impl SimOperator {
    /// An operator for `cell` choosing among `parts`, poses drawn from `seed`.
    pub fn new(cell: SimCell, parts: CellParts, seed: u64) -> Self {
        Self {
            cell,
            parts,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The world (for the judge and for tests).
    pub fn cell(&self) -> &SimCell {
        &self.cell
    }

    /// What it knows, for a person who asked for something else: the catalog as a range
    /// (`did-000..did-126`), the user's parts by name.
    fn known(&self) -> String {
        let (catalog, user) = (self.parts.catalog(), self.parts.files());
        let mut said = Vec::new();
        if let (Some(a), Some(b)) = (catalog.first(), catalog.last()) {
            said.push(format!("{}..{}", a.name(), b.name()));
        }
        if !user.is_empty() {
            let names: Vec<&str> = user.iter().map(|p| p.name()).collect();
            said.push(format!("the part files' {}", names.join(", ")));
        }
        if said.is_empty() {
            return "no parts".into();
        }
        said.join(" and ")
    }
}

impl CellOperator for SimOperator {
    fn parts(&self) -> Vec<String> {
        self.parts.iter().map(|p| p.name().to_string()).collect()
    }

    fn set_up(&mut self, part: &str, face: Option<Face>) -> Result<(), OperatorError> {
        let on_table = self.cell.lock().part().name().to_string();
        if on_table == part && face.is_none() {
            return Ok(());
        }
        self.put_down(part, face)
    }

    fn put_down(&mut self, part: &str, face: Option<Face>) -> Result<(), OperatorError> {
        let Some(p) = self.parts.iter().find(|p| p.name() == part) else {
            return Err(OperatorError::UnknownPart {
                part: part.into(),
                known: self.known(),
            });
        };
        let pose = random_pose(&mut self.rng, face);
        self.cell
            .lock()
            .place(p.clone(), pose)
            .map_err(|e| OperatorError::Place {
                part: part.into(),
                source: Box::new(e),
            })
    }
}

/// Why the simulated cell could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The catalog could not be built.
    #[error("building the DID-127-sim catalog: {0}")]
    Catalog(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The catalog has no parts.
    #[error("the DID-127-sim catalog came out empty")]
    EmptyCatalog,
    /// The user's part files (`backend.parts`) did not load; the cell does not start without
    /// them rather than run with a silent gap.
    #[error("backend.parts: {0}")]
    PartFiles(#[from] agile_sim::part_files::PartFilesError),
}

/// The DID-127-sim parts the simulated operator can put down.
pub fn catalog_parts() -> Result<Vec<Workpiece>, SimError> {
    let parts: Vec<Workpiece> = did127(DID127_SEED)
        .map_err(|e| SimError::Catalog(Box::new(e)))?
        .into_iter()
        .map(|p| p.part)
        .collect();
    if parts.is_empty() {
        return Err(SimError::EmptyCatalog);
    }
    Ok(parts)
}

/// The simulated drivers.
pub type SimRig = Rig<SimArm, SimGripper, SimCamera>;

/// The catalog and the part files `patterns` name (`backend.parts`), in that order.
pub fn cell_parts(patterns: &[String]) -> Result<CellParts, SimError> {
    let mut parts = catalog_parts()?;
    let catalog_len = parts.len();
    if patterns.is_empty() {
        return Ok(CellParts { parts, catalog_len });
    }
    let taken: Vec<&str> = parts.iter().map(Workpiece::name).collect();
    let files = agile_sim::part_files::load(patterns, &taken)?;
    tracing::info!(
        "simulated cell: {} part file(s) besides DID-127-sim: {}",
        files.parts.len(),
        files.names().join(", ")
    );
    parts.extend(files.workpieces());
    Ok(CellParts { parts, catalog_len })
}

/// A simulated cell in real time: a random catalog part on the table (drawn from `seed`), the
/// arm at `home_q`, the cell's camera, and the operator for later tasks, who can put down any
/// of `parts` (the catalog first: [`cell_parts`]).
pub fn realtime_cell(
    home_q: Joints,
    seed: u64,
    parts: CellParts,
) -> Result<(SimRig, SimOperator), SimError> {
    // The first part is drawn from the catalog alone, so a seed sets the same cell up whatever
    // part files are added.
    let catalog = parts.catalog();
    if catalog.is_empty() {
        return Err(SimError::EmptyCatalog);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = catalog[rng.gen_range(0..catalog.len())].clone();
    let pose = random_pose(&mut rng, None);
    tracing::info!(
        "simulated cell: {} at ({:.3}, {:.3}) m, {:?} up",
        first.name(),
        pose.x_m,
        pose.y_m,
        pose.face
    );
    let cell = SimCell::new(World::new(UR5E, home_q, first, pose));
    let rig = Rig {
        arm: cell.realtime_arm(),
        gripper: cell.gripper(),
        camera: cell.camera(Arc::new(cell_renderer()), Look::default(), seed),
    };
    // Later tasks' poses are drawn from the seed afresh.
    let operator = SimOperator::new(cell, parts, seed);
    Ok((rig, operator))
}
