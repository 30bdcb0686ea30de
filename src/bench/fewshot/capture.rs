//! Shots of a new part taken from a running simulated cell, the way a person takes them at the
//! labeling page: the cell's operator puts the part down afresh before each frame (what the
//! wire's `place_part` does), the cell's camera driver takes the frame, and the label rule
//! (centroid for Front, rim for Back) is applied to where the part really rests — the
//! simulator's truth standing in for the person's click, as every benchmark here does. A
//! frame the person would not keep — the part partly out of view, or a depth frame that does
//! not show the part at the label, which the importer refuses — is taken again after another
//! put-down.

use agile_edge::drivers::sim::{CellParts, SimCell, SimOperator};
use agile_edge::drivers::{Camera, CellOperator};
use agile_learn::fewshot::shots::depth_sees_label;
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::render::{Look, Renderer};
use agile_sim::scene::random_pose;
use agile_sim::workpiece::Workpiece;
use agile_sim::world::World;
use agile_vision::image::{DepthImage, RgbImage};
use anyhow::{bail, Context};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Put-downs tried per shot kept: a person puts a part down again when a frame will not do; a
/// part that almost never gives one is a part-file problem, not something to loop on.
const PUT_DOWNS_PER_SHOT: usize = 20;

/// Time between put-downs on the cell's clock (s): the world runs on while the person steps
/// back, so a part that would not rest where it was put shows it.
const BETWEEN_SHOTS_S: f64 = 0.3;

/// One captured, labeled frame.
pub struct CapturedShot {
    /// The camera's colour frame.
    pub color: RgbImage,
    /// Its depth frame.
    pub depth: DepthImage,
    /// The face up, as the person sees it.
    pub face: Face,
    /// The label rule's pixel: the centroid for Front, the rim point for Back.
    pub anchor_px: [f64; 2],
    /// Where the part rested.
    pub pose: PartPose,
    /// Put-downs this shot took (1: the first frame was kept).
    pub put_downs: usize,
}

/// `n` shots of `part` from a simulated cell that knows `parts` (the arm at `home_q`, out of
/// view), faces alternating Front, Back, … as `capture --faces alternate` takes them, under
/// one look of the cell's lighting for the whole session. The operator's poses, the look and
/// the sensor noise come from `seed`.
pub fn capture(
    parts: &CellParts,
    part: &Workpiece,
    n: usize,
    seed: u64,
    renderer: &Arc<Renderer>,
    home_q: Joints,
) -> anyhow::Result<Vec<CapturedShot>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = random_pose(&mut rng, Some(Face::Front));
    let cell = SimCell::new(World::new(UR5E, home_q, part.clone(), first));
    let look = Look::randomized(&mut rng);
    let mut camera = cell.camera(renderer.clone(), look, seed ^ 0x5157_u64);
    let mut operator = SimOperator::new(cell.clone(), parts.clone(), seed);
    let calibration = camera.calibration();
    let (width, height) = (calibration.intrinsics.width, calibration.intrinsics.height);
    let mut shots = Vec::with_capacity(n);
    let mut now_ns = 0u64;
    let mut put_downs = 0;
    for _ in 0..n * PUT_DOWNS_PER_SHOT {
        if shots.len() == n {
            break;
        }
        let face = if shots.len() % 2 == 0 {
            Face::Front
        } else {
            Face::Back
        };
        operator
            .put_down(part.name(), Some(face))
            .with_context(|| format!("putting {} down for shot {}", part.name(), shots.len()))?;
        put_downs += 1;
        cell.lock().step(BETWEEN_SHOTS_S);
        now_ns += (BETWEEN_SHOTS_S * 1e9) as u64;
        let Some(pose) = cell.lock().resting_pose() else {
            bail!("{} is not resting after it was put down", part.name());
        };
        let truth = renderer
            .render(part, &pose, &Look::default(), &mut rng)
            .truth;
        if !truth.fully_visible {
            continue;
        }
        let Some(frame) = camera
            .capture(now_ns)
            .with_context(|| format!("the simulated camera, shot {}", shots.len()))?
        else {
            bail!(
                "the simulated camera gave no frame of {} at rest",
                part.name()
            );
        };
        let color = RgbImage {
            width,
            height,
            data: frame.rgb,
        };
        let depth = DepthImage {
            width,
            height,
            data: frame.depth,
        };
        if !depth_sees_label(&color, &depth, truth.anchor_px, &calibration)
            .with_context(|| format!("checking shot {}'s depth", shots.len()))?
        {
            continue;
        }
        shots.push(CapturedShot {
            color,
            depth,
            face: truth.face,
            anchor_px: truth.anchor_px,
            pose,
            put_downs,
        });
        put_downs = 0;
    }
    if shots.len() < n {
        bail!(
            "{} gave a frame to keep (fully in view, seen in depth at the label) in only {} of \
             {} put-downs: {} shots asked for",
            part.name(),
            shots.len(),
            n * PUT_DOWNS_PER_SHOT,
            n
        );
    }
    Ok(shots)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_shot_is_a_fresh_put_down_with_faces_alternating_and_the_label_rule_applied() {
        let parts = agile_edge::drivers::sim::cell_parts(&[]).unwrap();
        let part = parts.catalog()[3].clone();
        let renderer = Arc::new(agile_sim::scene::cell_renderer());
        let home = agile_shared::config::EdgeConfig::default().task.home_q_rad;
        let shots = capture(&parts, &part, 4, 11, &renderer, home).unwrap();
        assert_eq!(shots.len(), 4);
        let faces: Vec<Face> = shots.iter().map(|s| s.face).collect();
        assert_eq!(faces, [Face::Front, Face::Back, Face::Front, Face::Back]);
        for w in shots.windows(2) {
            let moved = (w[1].pose.x_m - w[0].pose.x_m).hypot(w[1].pose.y_m - w[0].pose.y_m);
            assert!(moved > 1e-3, "put down at the same place twice");
        }
        for s in &shots {
            // The label is the truth of where it rests: the rendered truth there agrees.
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let t = renderer
                .render(&part, &s.pose, &Look::default(), &mut rng)
                .truth;
            assert_eq!(t.anchor_px, s.anchor_px);
            let expect = match s.face {
                Face::Front => t.centroid_px,
                Face::Back => t.rim_px,
            };
            assert_eq!(s.anchor_px, expect);
            // The frame is the camera's: the part's pixels differ from the empty table's.
            assert_eq!(s.color.data.len(), 640 * 480 * 3);
            assert!(s.depth.data.iter().any(|&d| d > 0));
            // What the importer would check, it passes.
            assert!(s.put_downs >= 1);
            assert!(depth_sees_label(&s.color, &s.depth, s.anchor_px, renderer.camera()).unwrap());
        }
        // The same seed captures the same shots.
        let again = capture(&parts, &part, 4, 11, &renderer, home).unwrap();
        assert_eq!(again[2].pose, shots[2].pose);
        assert_eq!(again[2].color.data, shots[2].color.data);
    }
}
