//! Lighting, sensor noise and colour variation of one frame, and their domain randomisation.

use nalgebra::Vector3;
use rand::Rng;

/// Everything about a frame's appearance that is not the scene geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Unit vector from the scene toward the (directional) light.
    pub to_light: Vector3<f64>,
    /// Directional light intensity.
    pub light: f64,
    /// Ambient light.
    pub ambient: f64,
    /// Per-channel light colour (white balance).
    pub tint: [f64; 3],
    /// Per-channel multiplier on the part's colours.
    pub part_albedo_gain: [f64; 3],
    /// Table base colour.
    pub table_rgb: [u8; 3],
    /// Seed of the table's texture.
    pub table_seed: u64,
    /// Colour sensor noise, standard deviation in 8-bit levels.
    pub color_noise_std: f64,
    /// Apply the stereo depth noise model.
    pub depth_noise: bool,
    /// Apply depth dropouts on reflective edges.
    pub depth_dropouts: bool,
    /// Cast the part's shadow on the table.
    pub shadows: bool,
}

impl Default for Look {
    /// Even, slightly oblique light; no noise. For tests and the showcase's clean view.
    fn default() -> Self {
        Self {
            to_light: Vector3::new(0.3, 0.2, 1.0).normalize(),
            light: 0.7,
            ambient: 0.35,
            tint: [1.0; 3],
            part_albedo_gain: [1.0; 3],
            table_rgb: [150, 150, 145],
            table_seed: 1,
            color_noise_std: 0.0,
            depth_noise: false,
            depth_dropouts: false,
            shadows: true,
        }
    }
}

impl Look {
    /// A randomised look for training and evaluation: light from 35°–85° elevation at any
    /// azimuth, ±8 % white balance and part colour, grey to wood-toned tables, 1.5–4 levels of
    /// colour noise, and the full depth sensor model.
    pub fn randomized(rng: &mut impl Rng) -> Self {
        let elev = rng.gen_range(35f64..85.0).to_radians();
        let az = rng.gen_range(0.0..std::f64::consts::TAU);
        let to_light = Vector3::new(elev.cos() * az.cos(), elev.cos() * az.sin(), elev.sin());
        let mut jitter = || rng.gen_range(0.92..1.08);
        let tint = [jitter(), jitter(), jitter()];
        let part_albedo_gain = [jitter(), jitter(), jitter()];
        let tables: [[u8; 3]; 4] = [
            [150, 150, 145],
            [120, 122, 125],
            [170, 140, 105],
            [95, 100, 96],
        ];
        let base = tables[rng.gen_range(0..tables.len())];
        let shift: i16 = rng.gen_range(-12..=12);
        let table_rgb = base.map(|c| (i16::from(c) + shift).clamp(0, 255) as u8);
        Self {
            to_light,
            light: rng.gen_range(0.55..0.85),
            ambient: rng.gen_range(0.25..0.45),
            tint,
            part_albedo_gain,
            table_rgb,
            table_seed: rng.gen(),
            color_noise_std: rng.gen_range(1.5..4.0),
            depth_noise: true,
            depth_dropouts: true,
            shadows: true,
        }
    }
}
