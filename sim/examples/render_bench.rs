//! Render-time benchmark: frames of random DID-127-sim parts at random poses under randomised
//! looks, timed one by one. Run:
//!
//! ```text
//! cargo run -p agile-sim --example render_bench -- [FRAMES]
//! ```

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
    let cat = did127(DID127_SEED)?;
    let renderer = cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    // Warm caches and page in the ray table once.
    let look = Look::randomized(&mut rng);
    renderer.render(&cat[0].part, &random_pose(&mut rng, None), &look, &mut rng);
    let mut ms = Vec::with_capacity(frames);
    let mut pixels = 0usize;
    for _ in 0..frames {
        let part = &cat[rng.gen_range(0..cat.len())].part;
        let pose = random_pose(&mut rng, None);
        let look = Look::randomized(&mut rng);
        let t = Instant::now();
        let f = renderer.render(part, &pose, &look, &mut rng);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        pixels += f.truth.mask_pixels;
    }
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    println!(
        "render 640x480 RGB-D, {frames} frames: p50 {:.2} ms  p95 {:.2} ms  p99 {:.2} ms  max {:.2} ms  ({:.0} frames/s at p50; mean part area {} px)",
        q(0.5),
        q(0.95),
        q(0.99),
        ms[ms.len() - 1],
        1e3 / q(0.5),
        pixels / frames.max(1)
    );
    Ok(())
}
