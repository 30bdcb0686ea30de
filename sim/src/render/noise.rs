//! Procedural texture noise and the stereo depth noise model.

use rand::Rng;

fn hash(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in 0..1 at `(x, y)` in lattice units.
pub fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (ix, iy) = (x0 as i64, y0 as i64);
    let a = hash(ix, iy, seed);
    let b = hash(ix + 1, iy, seed);
    let c = hash(ix, iy + 1, seed);
    let d = hash(ix + 1, iy + 1, seed);
    let top = a + (b - a) * sx;
    let bot = c + (d - c) * sx;
    top + (bot - top) * sy
}

/// Approximately standard normal sample: the Irwin–Hall sum of four 16-bit uniforms, rescaled to
/// unit variance. One RNG draw per sample keeps per-pixel sensor noise cheap; its tails stop at
/// ±3.46 σ, which sensor noise models do not need beyond.
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    let x: u64 = rng.gen();
    let s: f64 = (0..4)
        .map(|k| ((x >> (16 * k)) & 0xFFFF) as f64 / 65535.0)
        .sum();
    (s - 2.0) * 3f64.sqrt()
}

/// `x.round()` (half away from zero), exactly, without the libm call the default x86-64 target
/// makes for it (no SSE4.1 rounding instruction): a pixel's colour and depth are rounded four
/// times per pixel, and the call was a sixth of a frame's time. Values beyond ±2^52 are already
/// integers and NaN stays NaN.
#[inline]
pub fn round_half_away(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x;
    }
    let t = x as i64 as f64;
    // Exact: subtracting the truncation of a double from it loses nothing. Selects, not
    // branches: the fraction of a noisy pixel is a coin toss, which no predictor guesses.
    let f = x - t;
    let up = if f >= 0.5 { 1.0 } else { 0.0 };
    let down = if f <= -0.5 { 1.0 } else { 0.0 };
    // The sign of a zero result is the input's, as `round` gives it (-0.3 rounds to -0.0).
    (t + up - down).copysign(x)
}

/// Stereo baseline of the D435 (m).
pub const STEREO_BASELINE_M: f64 = 0.050;
/// Sub-pixel disparity noise of the D435's matcher (px), Intel's depth-quality white paper.
pub const SUBPIXEL_STD_PX: f64 = 0.08;

/// Depth noise standard deviation (m) at depth `z` for focal length `f_px`:
/// σ_z = z² · σ_d / (f · B), the stereo error model.
pub fn depth_std_m(z_m: f64, f_px: f64) -> f64 {
    z_m * z_m * SUBPIXEL_STD_PX / (f_px * STEREO_BASELINE_M)
}

/// Exact standard normal sample (Box–Muller), for callers that need true Gaussian tails, e.g.
/// weight initialisation.
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::round_half_away;
    use rand::{Rng, SeedableRng};

    #[test]
    fn round_half_away_matches_std_round_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let specials = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            0.49999999999999994,
            -0.49999999999999994,
            1.5,
            2.5,
            -2.5,
            254.5,
            255.49999999999997,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            9.1e18,
            -9.3e18,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ];
        let random = (0..200_000).map(|i| match i % 3 {
            0 => rng.gen_range(-300.0..300.0),
            1 => f64::from(rng.gen_range(-70_000i32..70_000)) + 0.5,
            _ => f64::from_bits(rng.gen()),
        });
        for x in specials.into_iter().chain(random) {
            let (a, b) = (round_half_away(x), x.round());
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{x:e}: {a:e} vs {b:e}"
            );
        }
    }
}
