//! Render-time benchmark: frames of random DID-127-sim parts at random poses under randomised
//! looks, timed one by one. Run:
//!
//! ```text
//! cargo run -p agile-sim --example render_bench -- [FRAMES] [FRAMES_PER_LOOK]
//! ```
//!
//! `FRAMES_PER_LOOK` (default 1) renders that many frames under each randomised look, as an
//! episode does (one look for its whole run): the table's texture is then computed once per look.
//! The printed checksum covers every frame's colour, depth and mask, so a change meant to be only
//! faster shows here whether it changed a single pixel.

use agile_sim::catalog::{did127, DID127_SEED};
use agile_sim::render::Look;
use agile_sim::scene::{cell_renderer, random_pose};
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = match std::env::args().nth(1) {
        Some(s) => s
            .parse()
            .map_err(|e| format!("FRAMES must be a count ({s:?}): {e}"))?,
        None => 300,
    };
    let per_look: usize = match std::env::args().nth(2) {
        Some(s) => s
            .parse()
            .ok()
            .filter(|n| *n > 0)
            .ok_or_else(|| format!("FRAMES_PER_LOOK must be a count above 0 ({s:?})"))?,
        None => 1,
    };
    let cat = did127(DID127_SEED)?;
    let renderer = cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    // Warm caches and page in the ray table once.
    let look = Look::randomized(&mut rng);
    renderer.render(&cat[0].part, &random_pose(&mut rng, None), &look, &mut rng);
    let mut ms = Vec::with_capacity(frames);
    let mut pixels = 0usize;
    let mut checksum = Fnv::default();
    let mut look = Look::randomized(&mut rng);
    for i in 0..frames {
        let part = &cat[rng.gen_range(0..cat.len())].part;
        let pose = random_pose(&mut rng, None);
        if i % per_look == 0 {
            look = Look::randomized(&mut rng);
        }
        let t = Instant::now();
        let f = renderer.render(part, &pose, &look, &mut rng);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        pixels += f.truth.mask_pixels;
        checksum.feed(&f.color.data);
        checksum.feed(
            &f.depth
                .data
                .iter()
                .flat_map(|d| d.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        checksum.feed(&f.truth.mask);
    }
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    println!(
        "render 640x480 RGB-D, {frames} frames, {per_look} per look: p50 {:.2} ms  p95 {:.2} ms  p99 {:.2} ms  max {:.2} ms  ({:.0} frames/s at p50; mean part area {} px; checksum {:016x})",
        q(0.5),
        q(0.95),
        q(0.99),
        ms[ms.len() - 1],
        1e3 / q(0.5),
        pixels / frames.max(1),
        checksum.0
    );
    Ok(())
}

/// FNV-1a over every byte fed: a fingerprint of the frames, not a security hash.
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn feed(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
}
