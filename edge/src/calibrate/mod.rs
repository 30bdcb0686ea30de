//! Hand-eye calibration of the fixed camera (eye-to-hand), driven on the cell: the arm shows a
//! checkerboard mounted on its tool to the camera from planned views ([`plan`]), streaming all
//! the while on its own thread ([`stream`]); each settled view's frame is searched for the
//! board's corners and kept with the arm's measured flange pose; the camera's pose in the base
//! comes out of [`agile_vision::calib::solve`] with its residuals, and the table's plane from the
//! last view's depth through the solved camera. Works on any rig: the
//! simulator renders the board where its arm holds it, a real cell's camera sees a printed one.

pub mod plan;
pub mod stream;

use crate::drivers::{Arm, Camera, Capture, DriverError, ServoSettings};
use crate::servo::timing::monotonic_ns;
use crate::servo::SafetyGate;
use agile_shared::kinematics::UR5E;
use agile_vision::calib::{
    detect, fit_table, solve, Board, HandEye, HandEyeError, TableError, TableFit, View,
};
use agile_vision::camera::MountedCamera;
use agile_vision::image::RgbImage;
use plan::{nominal_mount, plan_views, PlanError};
use std::time::Duration;
use stream::Stream;

/// Fewer views than this that show the board is not a calibration.
pub const MIN_VIEWS: usize = 6;

/// How to calibrate.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The board on the tool.
    pub board: Board,
    /// Views to plan.
    pub views: usize,
    /// The board's centre this far beyond the TCP along the approach, face against it (m):
    /// the plan's assumption; the solution finds the real mount.
    pub mount_offset_m: f64,
    /// Still this long at a view before its frame counts (s).
    pub settle_s: f64,
    /// A move to a view must settle within this (s).
    pub move_timeout_s: f64,
    /// A frame taken after settling must come within this (s).
    pub frame_timeout_s: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            board: Board::default(),
            views: 12,
            mount_offset_m: 0.02,
            settle_s: 0.4,
            move_timeout_s: 30.0,
            frame_timeout_s: 3.0,
        }
    }
}

/// What came out.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The solution.
    pub solution: HandEye,
    /// The calibration the camera driver reported (the starting point).
    pub reported: MountedCamera,
    /// Views planned.
    pub planned: usize,
    /// Views used (the board found in them).
    pub used: usize,
    /// Why views were dropped.
    pub dropped: Vec<String>,
    /// The table's plane in the base, fitted to the last view's depth through the solved
    /// camera, or why not.
    pub table: Result<TableFit, TableError>,
}

impl Outcome {
    /// The camera with the calibrated extrinsics.
    pub fn camera(&self) -> MountedCamera {
        MountedCamera {
            world_from_camera: self.solution.base_from_camera,
            table: self.table.as_ref().map_or(self.reported.table, |t| t.table),
            ..self.reported
        }
    }

    /// How far the calibration moved the camera from the driver's pose: mm and degrees.
    pub fn change(&self) -> (f64, f64) {
        let (a, b) = (
            &self.reported.world_from_camera,
            &self.solution.base_from_camera,
        );
        (
            (a.translation.vector - b.translation.vector).norm() * 1e3,
            a.rotation.angle_to(&b.rotation).to_degrees(),
        )
    }
}

/// Why calibration stopped.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A device failed to come up or to stop.
    #[error(transparent)]
    Driver(#[from] DriverError),
    /// The board is not usable.
    #[error(transparent)]
    Board(#[from] agile_vision::calib::board::BoardError),
    /// No plan.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The arm's stream stopped (the arm was stopped).
    #[error("the arm: {0}")]
    Arm(String),
    /// No frame came after a view settled.
    #[error("view {view}: no camera frame within {waited_s:.1} s of the arm settling")]
    NoFrame {
        /// The view.
        view: usize,
        /// How long it waited.
        waited_s: f64,
    },
    /// Too few views showed the board.
    #[error("the board was found in {used} of {planned} views (need {MIN_VIEWS}): {}", dropped.join("; "))]
    TooFewViews {
        /// Views with the board.
        used: usize,
        /// Views planned.
        planned: usize,
        /// Why the others were dropped.
        dropped: Vec<String>,
    },
    /// The solve failed.
    #[error(transparent)]
    Solve(#[from] HandEyeError),
}

/// Calibrates on `arm` and `camera` (neither connected yet): plans the views for the
/// calibration the camera reports, shows the board from each, returns to where the arm
/// started, stops both devices and solves. The arm is stopped on every path out.
pub fn calibrate<A, C>(
    mut arm: A,
    camera: &mut C,
    gate: SafetyGate,
    servo: ServoSettings,
    settings: &Settings,
) -> Result<Outcome, CalibrateError>
where
    A: Arm + Send + 'static,
    C: Camera,
{
    settings.board.validate()?;
    camera.connect()?;
    camera.start()?;
    if let Err(e) = arm.connect().and_then(|()| arm.start()) {
        let _ = camera.stop();
        return Err(e.into());
    }
    let reported = camera.calibration();
    let mut stream = match Stream::start(arm, gate.clone(), servo) {
        Ok(s) => s,
        Err(e) => {
            let _ = camera.stop();
            return Err(CalibrateError::Arm(e));
        }
    };
    let shown = show_board(&mut stream, camera, &gate, &reported, settings);
    let arm = stream.finish();
    let stopped = arm.map(|mut a| a.stop());
    let camera_stopped = camera.stop();
    let (views, planned, dropped, depth) = shown?;
    if let Some(Err(e)) = stopped {
        return Err(e.into());
    }
    camera_stopped?;
    if views.len() < MIN_VIEWS {
        return Err(CalibrateError::TooFewViews {
            used: views.len(),
            planned,
            dropped,
        });
    }
    let solution = solve(&views, &settings.board, &reported.intrinsics)?;
    let solved = MountedCamera {
        world_from_camera: solution.base_from_camera,
        ..reported
    };
    let table = fit_table(&depth, &solved);
    Ok(Outcome {
        solution,
        reported,
        planned,
        used: views.len(),
        dropped,
        table,
    })
}

/// What the views gave: the views with the board, how many were planned, why the others were
/// dropped, and the last frame's depth (for the table).
type Shown = (Vec<View>, usize, Vec<String>, Vec<u16>);

/// The views: the arm at each planned pose, the board's corners in a frame taken after it
/// settled; then back to the start.
fn show_board<A: Arm + Send + 'static, C: Camera>(
    stream: &mut Stream<A>,
    camera: &mut C,
    gate: &SafetyGate,
    reported: &MountedCamera,
    s: &Settings,
) -> Result<Shown, CalibrateError> {
    let start = stream.status().state.q;
    let mount = nominal_mount(&s.board, s.mount_offset_m);
    let plan = plan_views(gate, reported, &s.board, &mount, &start, s.views, MIN_VIEWS)?;
    let (settle, timeout) = (
        Duration::from_secs_f64(s.settle_s),
        Duration::from_secs_f64(s.move_timeout_s),
    );
    let intr = &reported.intrinsics;
    let (mut views, mut dropped, mut depth) = (Vec::new(), Vec::new(), Vec::new());
    for (k, view) in plan.iter().enumerate() {
        let state = stream
            .move_to(view.q, settle, timeout)
            .map_err(CalibrateError::Arm)?;
        let settled_ns = monotonic_ns();
        let frame =
            next_frame(camera, settled_ns, s.frame_timeout_s).ok_or(CalibrateError::NoFrame {
                view: k,
                waited_s: s.frame_timeout_s,
            })?;
        depth = frame.depth;
        let img = RgbImage {
            width: intr.width,
            height: intr.height,
            data: frame.rgb,
        };
        match detect(&img, &s.board) {
            Ok(corners_px) => {
                tracing::info!("calibration view {}/{}: board found", k + 1, plan.len());
                views.push(View {
                    base_from_flange: UR5E.fk(&state.q),
                    corners_px,
                });
            }
            Err(e) => {
                tracing::warn!("calibration view {}/{}: {e}", k + 1, plan.len());
                dropped.push(format!("view {k}: {e}"));
            }
        }
    }
    stream
        .move_to(start, settle, timeout)
        .map_err(CalibrateError::Arm)?;
    Ok((views, plan.len(), dropped, depth))
}

/// The first frame exposed after `after_ns`, within `timeout_s`.
fn next_frame<C: Camera>(camera: &mut C, after_ns: u64, timeout_s: f64) -> Option<Capture> {
    let deadline = after_ns + (timeout_s * 1e9) as u64;
    loop {
        let now = monotonic_ns();
        if now > deadline {
            return None;
        }
        match camera.capture(now) {
            Ok(Some(c)) if c.stamp_ns >= after_ns => return Some(c),
            Ok(_) => {}
            Err(e) => tracing::warn!("calibration: camera: {e}"),
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
