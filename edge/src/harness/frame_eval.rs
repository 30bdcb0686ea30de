//! A model measured frame by frame through the edge's perception as deployed (ONNX Runtime,
//! Back anchors from the depth outline), on rendered frames of one part: Front/Back accuracy
//! and anchor error, by face. The few-shot benchmarks report it beside closed-loop success.

use crate::perception::{Perception, PerceptionError};
use agile_shared::Face;
use agile_sim::render::{Look, Renderer};
use agile_sim::scene::random_pose;
use agile_sim::workpiece::Workpiece;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Frames of a part a model is measured on, unless a caller asks for another count.
pub const EVAL_FRAMES: usize = 50;

/// Draws tried per frame kept: a part that is almost never fully in view is a catalog bug, not
/// something to loop on.
const DRAWS_PER_FRAME: usize = 50;

/// What a model made of a part's frames.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameEval {
    /// Frames measured (fully visible ones).
    pub frames: usize,
    /// Share of frames whose face was read right (a frame without a detection counts wrong).
    pub front_back: f64,
    /// Median anchor error over right-face frames (px); NaN without one.
    pub median_px: f64,
    /// Its 95th percentile (px).
    pub p95_px: f64,
    /// Median anchor error on Front-up frames (the centroid), px.
    pub front_median_px: f64,
    /// Median anchor error on Back-up frames (the rim point), px.
    pub back_median_px: f64,
}

/// `perception` on `frames` fully visible frames of `part`, poses and looks drawn from `seed`:
/// the same frames for every model given the same seed.
pub fn frame_eval(
    perception: &mut Perception,
    part: &Workpiece,
    renderer: &Renderer,
    seed: u64,
    frames: usize,
) -> Result<FrameEval, PerceptionError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut right, mut seen, mut errs) = (0usize, 0usize, Vec::new());
    let (mut front, mut back) = (Vec::new(), Vec::new());
    for _ in 0..frames * DRAWS_PER_FRAME {
        if seen == frames {
            break;
        }
        let pose = random_pose(&mut rng, None);
        let look = Look::randomized(&mut rng);
        let f = renderer.render(part, &pose, &look, &mut rng);
        if !f.truth.fully_visible {
            continue;
        }
        seen += 1;
        let out = perception.perceive(&f.color.data, &f.depth.data)?;
        if let Some(d) = out.detection.filter(|d| d.class == f.truth.face) {
            right += 1;
            let gt = f.truth.anchor_px;
            let e = (d.anchor_px[0] - gt[0]).hypot(d.anchor_px[1] - gt[1]);
            errs.push(e);
            match f.truth.face {
                Face::Front => front.push(e),
                Face::Back => back.push(e),
            }
        }
    }
    Ok(FrameEval {
        frames: seen,
        front_back: if seen > 0 {
            right as f64 / seen as f64
        } else {
            f64::NAN
        },
        median_px: quantile(&mut errs, 0.5),
        p95_px: quantile(&mut errs, 0.95),
        front_median_px: quantile(&mut front, 0.5),
        back_median_px: quantile(&mut back, 0.5),
    })
}

/// The `p` quantile (nearest rank) of `v`, sorting it; NaN when empty.
fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantile_takes_the_nearest_rank_and_is_nan_when_empty() {
        let mut v = vec![4.0, 1.0, 3.0, 2.0, 5.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 0.95), 5.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }
}
