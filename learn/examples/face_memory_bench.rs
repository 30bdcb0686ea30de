//! The shots' face memory alone (`agile_vision::face_memory`), no model: for each part of a
//! set, N labeled shots (rendered, the renderer's truth) make a memory, and it reads 50 unseen
//! frames of the part (each part segmented from depth at its true anchor, as adaptation
//! segments shots). Reports, per N, on how many parts the shots showed both faces and the
//! memory's Front/Back accuracy over the frames of those parts; then the median, over the
//! parts' faces, of each descriptor number's spread over one face's frames (what the look and
//! pose alone move it by: `SPREAD_FLOOR` in `agile_vision::face_memory` is this on the first
//! 40 training parts, `… -- --set train --parts 40`).
//!
//! `cargo run -p agile-learn --example face_memory_bench -- --set train` (`--help` lists the
//! flags).

use agile_shared::Face;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use agile_sim::workpiece::{Family, Workpiece};
use agile_vision::face_memory::{describe_at, FaceMemory, Remembered};
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Unseen frames per part.
const FRAMES: usize = 50;
/// Shot counts.
const NS: [usize; 3] = [2, 5, 10];

/// `n` fully visible frames of `part` from `seed`, each with its face and (if segmented) its
/// descriptor.
fn described(part: &Workpiece, n: usize, seed: u64) -> Vec<(Face, Option<[f64; 7]>)> {
    let renderer = cell_renderer();
    let camera = cell_camera();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n * 50 {
        if out.len() == n {
            break;
        }
        let pose = random_pose(&mut rng, None);
        let look = Look::randomized(&mut rng);
        let f = renderer.render(part, &pose, &look, &mut rng);
        if f.truth.fully_visible {
            let d = describe_at(&f.color.data, &f.depth.data, &camera, f.truth.anchor_px);
            out.push((f.truth.face, d));
        }
    }
    out
}

/// The shots' face memory alone, no model, on a set of parts.
#[derive(Parser)]
struct Args {
    /// `train` (DID-127-sim's training parts but the rings: what a design of the memory may be
    /// chosen on), `held-out` (its held-out parts) or `family:ring` (the rings).
    #[arg(long, default_value = "train")]
    set: String,
    /// Seed of the shots and frames.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Only the first this many parts of the set.
    #[arg(long)]
    parts: Option<usize>,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let set = a.set.as_str();
    let seed = a.seed;
    let take = a.parts.unwrap_or(usize::MAX);
    let parts: Vec<_> = did127(DID127_SEED)?
        .into_iter()
        .filter(|p| match set {
            "train" => p.split == Split::Train && p.part.def.family != Family::Ring,
            "held-out" => p.split == Split::HeldOut,
            "family:ring" => p.part.def.family == Family::Ring,
            _ => false,
        })
        .take(take)
        .collect();
    anyhow::ensure!(
        !parts.is_empty(),
        "no parts in set {set:?} (train, held-out or family:ring)"
    );
    // Per N: parts with both faces among the shots, frames read, frames right.
    let mut totals = [(0usize, 0usize, 0usize); NS.len()];
    let mut worst: Vec<(f64, String, usize)> = Vec::new();
    let mut spreads: Vec<Vec<f64>> = vec![Vec::new(); 7];
    for p in &parts {
        let unseen = described(&p.part, FRAMES, seed * 104_729 + p.index as u64);
        // Each face's spread of each number over the part's frames (the look and pose alone).
        for face in [Face::Front, Face::Back] {
            let ds: Vec<[f64; 7]> = unseen
                .iter()
                .filter(|(f, _)| *f == face)
                .filter_map(|(_, d)| *d)
                .collect();
            if ds.len() < 5 {
                continue;
            }
            for (k, s) in spreads.iter_mut().enumerate() {
                let m = ds.iter().map(|d| d[k]).sum::<f64>() / ds.len() as f64;
                let v = ds.iter().map(|d| (d[k] - m).powi(2)).sum::<f64>() / ds.len() as f64;
                s.push(v.sqrt());
            }
        }
        for (k, &n) in NS.iter().enumerate() {
            let shots = described(&p.part, n, seed + 1000 * n as u64 + p.index as u64);
            let memory = FaceMemory::new(
                shots
                    .iter()
                    .filter_map(|(face, d)| {
                        d.map(|descriptor| Remembered {
                            face: *face,
                            descriptor,
                        })
                    })
                    .collect(),
            );
            if !memory.knows_both_faces() {
                continue;
            }
            let right = unseen
                .iter()
                .filter(|(face, d)| d.and_then(|d| memory.classify(&d)) == Some(*face))
                .count();
            totals[k].0 += 1;
            totals[k].1 += unseen.len();
            totals[k].2 += right;
            worst.push((
                right as f64 / unseen.len() as f64,
                p.part.name().to_owned(),
                n,
            ));
        }
    }
    println!("{} parts of set {set}, seed {seed}", parts.len());
    for (k, &n) in NS.iter().enumerate() {
        let (np, frames, right) = totals[k];
        println!(
            "N = {n:>2}: both faces among the shots on {np} parts; memory right on {right}/{frames} frames ({:.1} %)",
            100.0 * right as f64 / frames.max(1) as f64
        );
    }
    let medians: Vec<String> = spreads
        .iter_mut()
        .map(|s| {
            s.sort_by(f64::total_cmp);
            format!("{:.4}", s.get(s.len() / 2).copied().unwrap_or(f64::NAN))
        })
        .collect();
    println!(
        "median within-face spread of each number over a part's frames: [{}]",
        medians.join(", ")
    );
    worst.sort_by(|a, b| a.0.total_cmp(&b.0));
    let list: Vec<String> = worst
        .iter()
        .take(8)
        .map(|(a, name, n)| format!("{name} N={n} {:.0} %", a * 100.0))
        .collect();
    println!("worst: {}", list.join(", "));
    Ok(())
}
