//! Few-shot adaptation benchmark: for parts held out of base training, N = 1, 5, 10 labeled
//! shots (rendered by agile-sim, labeled with the renderer's ground truth as a person would
//! click them, written and read back as COCO) adapt the base model; anchor error and Front/Back
//! accuracy on 50 unseen frames of the same part, before and after, and the tuning time.
//!
//! `cargo run -p agile-learn --example fewshot_bench -- --help` lists the flags. `head s` and
//! `face s` are the heatmap head's and the face head's training, which run side by side (both
//! within `tune s`). Where an adapted model carries the shots' face memory, its Front/Back is
//! decided as the edge decides it (each frame's part segmented at its true anchor), and the
//! network's own follows in brackets. The last two columns split the medians by face (Front:
//! the centroid; Back: the rim point), base | adapted.

use agile_learn::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
use agile_learn::fewshot::evaluate::{evaluate_samples as eval, evaluate_with_memory};
use agile_learn::fewshot::shots;
use agile_learn::fewshot::unseen::unseen_parts;
use agile_learn::model::dataset::render_frame;
use agile_learn::model::file::read_model_with_manifest;
use agile_sim::scene::{cell_camera, cell_renderer};
use agile_vision::face_memory::describe_at;
use clap::Parser;
use std::path::PathBuf;

#[path = "common/base.rs"]
mod base;

/// Few-shot adaptation on unseen parts: anchor error, Front/Back and tuning time, N shots each.
#[derive(Parser)]
#[command(after_help = "Examples:
  cargo run -p agile-learn --example fewshot_bench -- --parts 4 --kind easy
  cargo run -p agile-learn --example fewshot_bench -- --base models/no-ring/no-ring-2.onnx \\
      --parts 7 --kind family:ring --reference models/anchor-base.onnx --shots 5,50
  cargo run -p agile-learn --example fewshot_bench -- --part-files 'configs/parts/real/*.toml' \\
      --parts 12 --seed 20261224   # Table IV, outside the generator")]
struct Args {
    #[command(flatten)]
    set: base::PartsArgs,
    /// Shot counts to adapt on.
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 5, 10])]
    shots: Vec<usize>,
    /// Layers that learn, a suffix of the network (default the adaptation's).
    #[arg(long, value_delimiter = ',')]
    train_layers: Option<Vec<String>>,
    /// Refits of the face head's dense layer (0: leave it as the base has it).
    #[arg(long)]
    face_steps: Option<usize>,
    /// Train the whole face head this many epochs instead of refitting its dense layer.
    #[arg(long)]
    face_train_epochs: Option<usize>,
    /// Augmented variants per shot when the whole face head trains.
    #[arg(long)]
    face_train_variants: Option<usize>,
    /// Also measure this model on each part's unseen frames (one trained on the part's family,
    /// say: what the network can do on it).
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Parts from part files instead of the catalog's unseen ones (paths or globs, e.g.
    /// `configs/parts/real/*.toml`: parts the generator never drew); `--parts` takes the first
    /// of them, in file order. Repeatable.
    #[arg(long = "part-files", value_name = "GLOB")]
    part_files: Vec<String>,
}

/// The parts measured: the first `n` of the part files (numbered in file order, as the seeds
/// of their shots), or of the catalog's parts the base never saw.
fn measured_parts(
    a: &Args,
    base: &agile_shared::manifest::ModelManifest,
    n: usize,
) -> anyhow::Result<Vec<agile_sim::catalog::CatalogPart>> {
    if a.part_files.is_empty() {
        return Ok(unseen_parts(base, a.set.kind)?
            .into_iter()
            .take(n)
            .collect());
    }
    let files = agile_sim::part_files::load_beside_catalog(&a.part_files)?;
    Ok(files
        .workpieces()
        .into_iter()
        .take(n)
        .enumerate()
        .map(|(index, part)| agile_sim::catalog::CatalogPart {
            index,
            hard: part.hard_reasons(),
            part,
            // Never trained on: held out by construction.
            split: agile_sim::catalog::Split::HeldOut,
        })
        .collect())
}

fn main() -> anyhow::Result<()> {
    // As the `adapt` commands do.
    agile_learn::memory::keep_freed_memory();
    let a = Args::parse();
    let n_parts = a.set.parts.unwrap_or(3);
    let seed = a.set.seed;
    let (base_onnx, base) = read_model_with_manifest(&a.set.base_path())?;
    let camera = cell_camera();
    let renderer = cell_renderer();
    let parts = measured_parts(&a, &base, n_parts)?;
    let mut settings = AdaptSettings::default();
    if let Some(layers) = &a.train_layers {
        settings.trainable = layers.clone();
    }
    if let Some(steps) = a.face_steps {
        settings.face_steps = steps;
    }
    if let Some(epochs) = a.face_train_epochs {
        settings.face_train_epochs = epochs;
    }
    if let Some(v) = a.face_train_variants {
        settings.face_train_variants = v;
    }
    println!(
        "trainable layers: {:?}; face head refit steps: {}; whole face head epochs: {} on {} variants per shot",
        settings.trainable, settings.face_steps, settings.face_train_epochs, settings.face_train_variants
    );
    let t0 = std::time::Instant::now();
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, &base)?;
    let rehearsal_s = t0.elapsed().as_secs_f64();
    println!(
        "{} rehearsal frames rendered in {rehearsal_s:.1} s (once here; added to every tuning time below, as `adapt` renders them each run)",
        rehearsal.len()
    );
    anyhow::ensure!(
        a.shots.iter().all(|&n| n > 0),
        "--shots {:?}: every shot count must be at least 1",
        a.shots
    );
    let shot_counts = a.shots.clone();
    let reference = match &a.reference {
        Some(path) => {
            let bytes = std::fs::read(path)
                .map_err(|e| anyhow::anyhow!("--reference {}: {e}", path.display()))?;
            Some((path.clone(), bytes))
        }
        None => None,
    };
    let work = std::env::temp_dir().join(format!("fewshot-bench-{}", std::process::id()));
    println!(
        "{:<8} {:<5} {:>3} {:>9} {:>9} {:>8} {:>9} {:>9} {:>8} {:>8} {:>7} {:>7} {:>13} {:>13}",
        "part",
        "kind",
        "N",
        "base med",
        "base p95",
        "base F/B",
        "adapt med",
        "adapt p95",
        "adapt F/B",
        "tune s",
        "head s",
        "face s",
        "F med b|a",
        "B med b|a"
    );
    for p in &parts {
        let kind = if p.hard.is_empty() { "easy" } else { "hard" };
        // 50 unseen frames of this part (their own seed).
        let frames: Vec<_> = (0..50)
            .map(|i| render_frame(&renderer, &[&p.part], seed ^ 0xe7a1, i))
            .collect::<Result<_, _>>()?;
        // Each frame's part described where it lies, for a model carrying a face memory.
        let descriptors: Vec<_> = frames
            .iter()
            .map(|(f, _)| describe_at(&f.color.data, &f.depth.data, &camera, f.truth.anchor_px))
            .collect();
        let eval_set: Vec<_> = frames.into_iter().map(|(_, s)| s).collect();
        let before = eval(&base_onnx, &eval_set)?;
        if let Some((path, reference)) = &reference {
            let r = eval(reference, &eval_set)?;
            println!(
                "{:<8} reference {}: median {:.2} px, p95 {:.2} px, Front/Back {:.0} %",
                p.part.name(),
                path.display(),
                r.median_px,
                r.p95_px,
                r.class_accuracy * 100.0
            );
        }
        for &n in &shot_counts {
            let dir = work.join(format!("{}-{n}", p.part.name()));
            let labels = shots::write_simulated(&dir, &p.part, n, seed ^ (p.index as u64) << 8)?;
            // Shots the importer refuses (a part the camera cannot see in depth) are a result
            // for this part, not the end of the run.
            let shots = match shots::import(&labels, &camera) {
                Ok(s) => s,
                Err(e) => {
                    println!(
                        "{:<8} {:<5} {:>3} shots refused, not adapted: {}",
                        p.part.name(),
                        kind,
                        n,
                        agile_shared::error_chain::one_line(&e)
                    );
                    continue;
                }
            };
            let adapted = adapt(
                &base_onnx,
                &base,
                &shots,
                &rehearsal,
                &format!("{}-n{n}", p.part.name()),
                &camera,
                &settings,
                &mut |_, _, _| {},
            )?;
            let after = evaluate_with_memory(&adapted.onnx, &eval_set, &descriptors)?;
            let memory = adapted.report.face_memory.as_ref().is_some_and(|m| m.kept);
            // Front/Back by the network alone, where the memory decided.
            let alone = if memory {
                format!(
                    " ({:.0} %)",
                    eval(&adapted.onnx, &eval_set)?.class_accuracy * 100.0
                )
            } else {
                String::new()
            };
            println!(
                "{:<8} {:<5} {:>3} {:>9.2} {:>9.2} {:>7.0}% {:>9.2} {:>9.2} {:>8.0}%{alone} {:>8.1} {:>7.1} {:>7.1} {:>6.2}|{:<6.2} {:>6.2}|{:<6.2}",
                p.part.name(),
                kind,
                n,
                before.median_px,
                before.p95_px,
                before.class_accuracy * 100.0,
                after.median_px,
                after.p95_px,
                after.class_accuracy * 100.0,
                adapted.report.seconds + rehearsal_s,
                adapted.report.phases.head,
                adapted.report.phases.face,
                before.front_median_px,
                after.front_median_px,
                before.back_median_px,
                after.back_median_px
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}
