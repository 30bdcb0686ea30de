//! Augmentation for a fixed camera: the part moves a little (a shift of a few pixels, a turn
//! of a few degrees about the image centre), the light changes (gain and offset), the depth
//! sensor is noisy. The scale and the viewpoint stay — the camera does not move.

use super::shots::Shot;
use crate::model::dataset::Sample;
use agile_vision::anchor::{self, encode_target};
use agile_vision::camera::MountedCamera;
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// How far augmentation may go.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Augment {
    /// Largest shift (px).
    pub shift_px: f64,
    /// Largest turn (degrees).
    pub rotate_deg: f64,
    /// Largest relative change of brightness (gain 1 ± this).
    pub gain: f64,
    /// Largest brightness offset (of 255).
    pub offset: f64,
    /// Depth noise σ (mm).
    pub depth_noise_mm: f64,
}

impl Default for Augment {
    fn default() -> Self {
        Self {
            shift_px: 10.0,
            rotate_deg: 6.0,
            gain: 0.2,
            offset: 15.0,
            depth_noise_mm: 1.0,
        }
    }
}

/// The shot as a sample, unchanged; `None` if its label is outside the model's grid.
pub fn sample(shot: &Shot, camera: &MountedCamera) -> Option<Sample> {
    to_sample(
        &shot.color.data,
        &shot.depth.data,
        shot.class,
        shot.anchor_px,
        camera,
    )
}

/// Variant `k` of `shot` (deterministic in `(seed, k)`); `None` when the move takes the anchor
/// off the grid.
pub fn variant(
    shot: &Shot,
    camera: &MountedCamera,
    a: &Augment,
    seed: u64,
    k: u64,
) -> Option<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let (w, h) = (shot.color.width as usize, shot.color.height as usize);
    let (dx, dy) = (
        rng.gen_range(-a.shift_px..=a.shift_px),
        rng.gen_range(-a.shift_px..=a.shift_px),
    );
    let th = rng.gen_range(-a.rotate_deg..=a.rotate_deg).to_radians();
    let gain = 1.0 + rng.gen_range(-a.gain..=a.gain);
    let offset = rng.gen_range(-a.offset..=a.offset);
    let (c, s) = (th.cos(), th.sin());
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    // Output pixel p comes from input R⁻¹(p − centre − d) + centre (nearest neighbour, edges
    // clamped: the border of the frame is table).
    let src = |x: usize, y: usize| -> usize {
        let (u, v) = (x as f64 - cx - dx, y as f64 - cy - dy);
        let sx = (c * u + s * v + cx).round().clamp(0.0, (w - 1) as f64) as usize;
        let sy = (-s * u + c * v + cy).round().clamp(0.0, (h - 1) as f64) as usize;
        sy * w + sx
    };
    let unit_mm = camera.intrinsics.depth_unit_m * 1e3;
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0u16; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = src(x, y);
            let o = y * w + x;
            for ch in 0..3 {
                let v = f64::from(shot.color.data[i * 3 + ch]) * gain + offset;
                rgb[o * 3 + ch] = v.round().clamp(0.0, 255.0) as u8;
            }
            let d = shot.depth.data[i];
            depth[o] = if d == 0 {
                0 // no return stays no return
            } else {
                let noise = gauss(&mut rng) * a.depth_noise_mm / unit_mm;
                (f64::from(d) + noise)
                    .round()
                    .clamp(1.0, f64::from(u16::MAX)) as u16
            };
        }
    }
    let [ax, ay] = shot.anchor_px;
    let (u, v) = (ax - cx, ay - cy);
    let moved = [c * u - s * v + cx + dx, s * u + c * v + cy + dy];
    to_sample(&rgb, &depth, shot.class, moved, camera)
}

fn gauss(rng: &mut impl Rng) -> f64 {
    // Box–Muller; u1 in (0, 1] keeps the log finite.
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn to_sample(
    rgb: &[u8],
    depth: &[u16],
    class: agile_shared::Face,
    anchor_px: [f64; 2],
    camera: &MountedCamera,
) -> Option<Sample> {
    let intr = &camera.intrinsics;
    let (gy, gx, ox, oy) = encode_target(anchor_px)?;
    let input = anchor::preprocess(
        rgb,
        depth,
        intr.width as usize,
        intr.height as usize,
        intr.depth_unit_m,
    )
    .ok()?;
    Some(Sample {
        input,
        class,
        anchor_px,
        cell: (gy, gx),
        offset: (ox, oy),
        part: 0,
    })
}
