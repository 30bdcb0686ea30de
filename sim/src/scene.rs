//! The fixed cell: where the camera hangs, where parts may lie, and how a random scene is drawn.

use crate::pose::PartPose;
use crate::render::Renderer;
use crate::workpiece::Workpiece;
use agile_shared::Face;
use agile_vision::camera::{MountedCamera, PinholeCamera};
use nalgebra::Vector3;
use rand::Rng;

/// Overhead camera position in the robot base frame (m): 0.70 m above the table, centred on the
/// workspace, so 1 mm on the table is about 0.9 px.
pub const CAMERA_POSITION_M: [f64; 3] = [0.45, 0.0, 0.70];
/// Workspace centre on the table (m).
pub const WORKSPACE_CENTER_M: [f64; 2] = [0.45, 0.0];
/// Half extents of the area parts are placed in (m).
pub const WORKSPACE_HALF_M: [f64; 2] = [0.12, 0.16];

/// The cell's camera with D435i-like intrinsics.
pub fn cell_camera() -> MountedCamera {
    let [x, y, z] = CAMERA_POSITION_M;
    MountedCamera::overhead(PinholeCamera::default(), Vector3::new(x, y, z))
}

/// A renderer for the cell's camera.
pub fn cell_renderer() -> Renderer {
    Renderer::new(cell_camera())
}

/// Draws a random rest pose inside the workspace: uniform position and yaw, either face with
/// probability ½ (or `face` when given).
pub fn random_pose(rng: &mut impl Rng, face: Option<Face>) -> PartPose {
    let face = face.unwrap_or(if rng.gen_bool(0.5) {
        Face::Front
    } else {
        Face::Back
    });
    PartPose {
        x_m: WORKSPACE_CENTER_M[0] + rng.gen_range(-WORKSPACE_HALF_M[0]..WORKSPACE_HALF_M[0]),
        y_m: WORKSPACE_CENTER_M[1] + rng.gen_range(-WORKSPACE_HALF_M[1]..WORKSPACE_HALF_M[1]),
        yaw_rad: rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
        face,
    }
}

/// Rotational symmetry period of a part's outline (rad): the smallest of π/2, π that maps the
/// outline (and holes) onto itself within 0.5 mm, else 2π. Features are ignored because the
/// placement goal concerns the outline.
pub fn yaw_period(part: &Workpiece) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    let maps = |angle: f64| {
        part.def.outline_mm.iter().all(|p| {
            let q = crate::geometry::rotate(*p, angle);
            crate::geometry::dist_to_boundary(&part.def.outline_mm, &[], q) < 0.5
        })
    };
    [FRAC_PI_2, PI]
        .into_iter()
        .find(|a| maps(*a))
        .unwrap_or(TAU)
}

/// One episode as the closed-loop runs draw it: a part of the split, a rest pose, a look and a
/// sensor-noise seed, in that order from one generator. The in-process episodes and the
/// simulated cell served on the real protocols both draw through here, so episode `i` of seed
/// `s` is the same set-up in both.
#[derive(Debug, Clone)]
pub struct EpisodeDraw {
    /// The part.
    pub part: crate::workpiece::Workpiece,
    /// Whether the catalog marks it hard.
    pub hard: bool,
    /// Where it starts.
    pub pose: PartPose,
    /// Lighting and appearance.
    pub look: crate::render::Look,
    /// Sensor-noise seed.
    pub seed: u64,
}

/// The next episode from `rng` among `parts` (`face`: force the start face).
pub fn draw_episode(
    rng: &mut impl Rng,
    parts: &[crate::catalog::CatalogPart],
    face: Option<Face>,
) -> Option<EpisodeDraw> {
    if parts.is_empty() {
        return None;
    }
    let p = &parts[rng.gen_range(0..parts.len())];
    let pose = random_pose(rng, face);
    let look = crate::render::Look::randomized(rng);
    Some(EpisodeDraw {
        part: p.part.clone(),
        hard: p.is_hard(),
        pose,
        look,
        seed: rng.gen(),
    })
}
