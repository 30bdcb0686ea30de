//! Augmentation for a fixed camera: the part lies at another yaw (turned about its own centre,
//! [`super::spin`]) and moves a little (a shift of a few pixels, a turn of a few degrees about
//! the image centre), the light changes (gain and offset), the depth sensor is noisy. The scale
//! and the viewpoint stay — the camera does not move.

use super::shots::Shot;
use super::spin::Footprint;
use crate::model::dataset::Sample;
use agile_shared::anchor::{self, encode_target, INPUT_H, INPUT_W};
use agile_shared::camera::MountedCamera;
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
    /// Largest turn of the part about its own centre (degrees; 180: any yaw, 0: none). Models
    /// adapted before it existed were adapted without it.
    #[serde(default)]
    pub spin_deg: f64,
}

impl Default for Augment {
    fn default() -> Self {
        Self {
            shift_px: 10.0,
            rotate_deg: 6.0,
            gain: 0.2,
            offset: 15.0,
            depth_noise_mm: 1.0,
            spin_deg: 180.0,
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

/// One variant's moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moves {
    /// Shift (px).
    pub shift_px: [f64; 2],
    /// Turn about the image centre (radians).
    pub turn_rad: f64,
    /// Brightness gain.
    pub gain: f64,
    /// Brightness offset (of 255).
    pub offset: f64,
    /// Turn of the part about its own centre (radians), before the others; 0: none.
    pub spin_rad: f64,
    /// Depth noise σ (mm).
    pub depth_noise_mm: f64,
}

impl Moves {
    /// No move at all: the shot as it is.
    pub const NONE: Moves = Moves {
        shift_px: [0.0, 0.0],
        turn_rad: 0.0,
        gain: 1.0,
        offset: 0.0,
        spin_rad: 0.0,
        depth_noise_mm: 0.0,
    };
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
    let shift_px = [
        rng.gen_range(-a.shift_px..=a.shift_px),
        rng.gen_range(-a.shift_px..=a.shift_px),
    ];
    let turn_rad = rng.gen_range(-a.rotate_deg..=a.rotate_deg).to_radians();
    let gain = 1.0 + rng.gen_range(-a.gain..=a.gain);
    let offset = rng.gen_range(-a.offset..=a.offset);
    // Drawn last, and only when asked, so that `spin_deg = 0` gives the variants of before
    // the spin existed.
    let spin_rad = if a.spin_deg > 0.0 {
        rng.gen_range(-a.spin_deg..=a.spin_deg).to_radians()
    } else {
        0.0
    };
    let m = Moves {
        shift_px,
        turn_rad,
        gain,
        offset,
        spin_rad,
        depth_noise_mm: a.depth_noise_mm,
    };
    moved(shot, camera, &m, &mut rng)
}

/// `shot` moved by `m` (depth noise drawn from `rng`); `None` when the move takes the anchor
/// off the grid. A spin turns the part's footprint ([`Footprint`]) and leaves the rest of the
/// frame; a shot whose footprint is not found is not spun.
pub fn moved(shot: &Shot, camera: &MountedCamera, m: &Moves, rng: &mut impl Rng) -> Option<Sample> {
    let (w, h) = (shot.color.width as usize, shot.color.height as usize);
    let [dx, dy] = m.shift_px;
    let footprint = if m.spin_rad != 0.0 {
        let plane = INPUT_H * INPUT_W;
        sample(shot, camera)
            .and_then(|s| Footprint::find(&s.input[3 * plane..4 * plane], shot.anchor_px))
    } else {
        None
    };
    let (c, s) = (m.turn_rad.cos(), m.turn_rad.sin());
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    // Output pixel p comes from input R⁻¹(p − centre − d) + centre, and that from where the
    // part's spin took it (nearest neighbour, edges clamped: the border of the frame is table).
    let src = |x: usize, y: usize| -> usize {
        let (u, v) = (x as f64 - cx - dx, y as f64 - cy - dy);
        let mut p = [c * u + s * v + cx, -s * u + c * v + cy];
        if let Some(f) = &footprint {
            p = f.source(p, m.spin_rad);
        }
        let sx = p[0].round().clamp(0.0, (w - 1) as f64) as usize;
        let sy = p[1].round().clamp(0.0, (h - 1) as f64) as usize;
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
                let v = f64::from(shot.color.data[i * 3 + ch]) * m.gain + m.offset;
                rgb[o * 3 + ch] = v.round().clamp(0.0, 255.0) as u8;
            }
            let d = shot.depth.data[i];
            depth[o] = if d == 0 {
                0 // no return stays no return
            } else {
                let noise = gauss(rng) * m.depth_noise_mm / unit_mm;
                (f64::from(d) + noise)
                    .round()
                    .clamp(1.0, f64::from(u16::MAX)) as u16
            };
        }
    }
    let [ax, ay] = footprint.map_or(shot.anchor_px, |f| f.turn(shot.anchor_px, m.spin_rad));
    let (u, v) = (ax - cx, ay - cy);
    let anchor = [c * u - s * v + cx + dx, s * u + c * v + cy + dy];
    to_sample(&rgb, &depth, shot.class, anchor, camera)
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
