//! Training and evaluation frames rendered by agile-sim with domain randomisation, turned into
//! model inputs and targets. Frame `i` of a set depends only on `(seed, i)`, so a set is the same
//! whatever the thread count.

use agile_shared::Face;
use agile_sim::render::{Frame, Look, Renderer};
use agile_sim::scene::random_pose;
use agile_sim::workpiece::Workpiece;
use agile_vision::anchor::{self, encode_target};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One frame ready for the network.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Model input `[4, 120, 160]`.
    pub input: Vec<f32>,
    /// Ground-truth class.
    pub class: Face,
    /// Ground-truth anchor (camera px).
    pub anchor_px: [f64; 2],
    /// Target cell `(row, col)`.
    pub cell: (usize, usize),
    /// Target in-cell offset `(x, y)`.
    pub offset: (f32, f32),
    /// Index of the part in the list the set was drawn from.
    pub part: usize,
}

/// Why a set could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// No parts to draw from.
    #[error("no parts to render")]
    NoParts,
    /// A frame kept coming out unusable (part out of view): a scene bug, not looped on.
    #[error("frame {index}: no usable pose after {tries} tries (part `{part}`)")]
    NoUsablePose {
        /// Frame index.
        index: usize,
        /// Tries.
        tries: usize,
        /// Part.
        part: String,
    },
    /// Preprocessing refused a rendered frame.
    #[error("frame {index}: {source}")]
    Preprocess {
        /// Frame index.
        index: usize,
        /// Why.
        #[source]
        source: anchor::PreprocessError,
    },
}

fn frame_rng(seed: u64, index: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Renders frame `index` of the set `(seed, parts)`.
pub fn render_sample(
    renderer: &Renderer,
    parts: &[&Workpiece],
    seed: u64,
    index: usize,
) -> Result<Sample, DatasetError> {
    Ok(render_frame(renderer, parts, seed, index)?.1)
}

/// Frame `index` of the set `(seed, parts)` as rendered, with the sample
/// [`render_sample`] makes of it: for measurements that need the full-resolution frame too.
pub fn render_frame(
    renderer: &Renderer,
    parts: &[&Workpiece],
    seed: u64,
    index: usize,
) -> Result<(Frame, Sample), DatasetError> {
    if parts.is_empty() {
        return Err(DatasetError::NoParts);
    }
    let mut rng = frame_rng(seed, index);
    let part_i = rng.gen_range(0..parts.len());
    let part = parts[part_i];
    const TRIES: usize = 50;
    for _ in 0..TRIES {
        let pose = random_pose(&mut rng, None);
        let look = Look::randomized(&mut rng);
        let frame = renderer.render(part, &pose, &look, &mut rng);
        let t = &frame.truth;
        let Some((gy, gx, ox, oy)) = encode_target(t.anchor_px) else {
            continue;
        };
        if !t.fully_visible {
            continue;
        }
        let intr = &renderer.camera().intrinsics;
        let input = anchor::preprocess(
            &frame.color.data,
            &frame.depth.data,
            intr.width as usize,
            intr.height as usize,
            intr.depth_unit_m,
        )
        .map_err(|source| DatasetError::Preprocess { index, source })?;
        let sample = Sample {
            input,
            class: t.face,
            anchor_px: t.anchor_px,
            cell: (gy, gx),
            offset: (ox, oy),
            part: part_i,
        };
        return Ok((frame, sample));
    }
    Err(DatasetError::NoUsablePose {
        index,
        tries: TRIES,
        part: part.name().to_owned(),
    })
}

/// Renders frames `0..count` on `threads` threads, calling `progress` after each.
pub fn render_set(
    renderer: &Renderer,
    parts: &[&Workpiece],
    seed: u64,
    count: usize,
    threads: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Sample>, DatasetError> {
    let threads = threads.clamp(1, 16);
    let mut slots: Vec<Option<Result<Sample, DatasetError>>> = (0..count).map(|_| None).collect();
    std::thread::scope(|s| {
        for (t, chunk) in slots.chunks_mut(count.div_ceil(threads).max(1)).enumerate() {
            let base = t * count.div_ceil(threads).max(1);
            s.spawn(move || {
                for (k, slot) in chunk.iter_mut().enumerate() {
                    *slot = Some(render_sample(renderer, parts, seed, base + k));
                    progress();
                }
            });
        }
    });
    slots
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            s.unwrap_or(Err(DatasetError::NoUsablePose {
                index: i,
                tries: 0,
                part: String::new(),
            }))
        })
        .collect()
}
