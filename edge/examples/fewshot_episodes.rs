//! Closed-loop success with few-shot adapted models (feature `adapt`): for parts held out of
//! base training, the base model and models adapted on N = 1, 5, 10 shots of that part (rendered
//! by agile-sim, labeled with the renderer's truth, written and read back as COCO) each drive the
//! same episodes of that part in virtual time — same rest poses, looks and noise seeds — judged
//! by `agile_sim::judge`. Before its episodes, each model is also measured frame by frame through
//! the edge's perception stage as deployed (ONNX Runtime, Back anchors from the depth outline):
//! Front/Back accuracy and anchor error over 50 unseen frames of the part, the same frames for
//! every model (`EPISODES` = 0 gives only that).
//!
//! `cargo run -p agile-edge --features adapt --example fewshot_episodes -- --help` lists the
//! flags. Where an adapted model carries a face memory, its Front/Back is followed by the model's
//! alone on the same frames, in brackets. The failures column ends with how many episodes were
//! rechecked at a third place, and how many of those succeeded.

use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::agent::TaskEvent;
use agile_edge::harness::frame_eval::{frame_eval, EVAL_FRAMES};
use agile_edge::harness::virtual_time::{run_episode, Episode};
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_learn::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
use agile_learn::fewshot::shots;
use agile_learn::fewshot::unseen::{unseen_parts, PartKind};
use agile_learn::model::file::read_model_with_manifest;
use agile_shared::config::{EdgeConfig, Override};
use agile_sim::judge::Outcome;
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Closed-loop success with few-shot adapted models.
#[derive(Parser)]
#[command(after_help = "Examples:
  cargo run -p agile-edge --features adapt --example fewshot_episodes -- --parts 4 --episodes 8 --kind easy
  cargo run -p agile-edge --features adapt --example fewshot_episodes -- \\
      --base models/no-ring/no-ring-2.onnx --parts 7 --episodes 4 --kind family:ring
  cargo run -p agile-edge --features adapt --example fewshot_episodes -- --part did-041 --events \\
      --set task.recheck=false
  cargo run -p agile-edge --features adapt --example fewshot_episodes -- \\
      --part-files 'configs/parts/real/*.toml' --parts 12 --episodes 3   # Table IV, outside the generator")]
struct Args {
    /// How many unseen parts (the first of those `--kind` takes).
    #[arg(long, default_value_t = 4)]
    parts: usize,
    /// Episodes per model and part (0: only the frame-by-frame measurement).
    #[arg(long, default_value_t = 8)]
    episodes: usize,
    /// Seed of the shots, frames and episodes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Which unseen parts: `any`, `easy` or `hard` held-out parts, or `family:NAME`, every part
    /// of a family the base was trained without.
    #[arg(long, default_value = "any")]
    kind: PartKind,
    /// The base model (its manifest beside it).
    #[arg(long)]
    base: Option<PathBuf>,
    /// Only this part of the ones asked for (with the shots and episodes it has among them).
    #[arg(long)]
    part: Option<String>,
    /// Parts from part files instead of the catalog's unseen ones (paths or globs, e.g.
    /// `configs/parts/real/*.toml`: parts the generator never drew); `--parts` takes the first
    /// of them, in file order. Repeatable.
    #[arg(long = "part-files", value_name = "GLOB")]
    part_files: Vec<String>,
    /// Train the whole face head this many epochs instead of refitting its dense layer, as
    /// `--face-train-epochs` of the `adapt` commands (0: refit).
    #[arg(long, default_value_t = 0)]
    face_train_epochs: usize,
    /// Adapt without the shots' face memory.
    #[arg(long)]
    no_face_memory: bool,
    /// Override an edge config value of the episodes, validated as in a config file
    /// (`task.recheck=false`, `perception.face_views=1`). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// Print every event of a failed episode, as `episodes --events` does.
    #[arg(long)]
    events: bool,
}

/// The parts to measure, with whether each is hard: the first `n` of the part files, or of the
/// catalog's parts the base never saw.
fn measured_parts(
    a: &Args,
    base: &agile_shared::manifest::ModelManifest,
) -> anyhow::Result<Vec<(agile_sim::workpiece::Workpiece, bool)>> {
    if a.part_files.is_empty() {
        return Ok(unseen_parts(base, a.kind)?
            .into_iter()
            .take(a.parts)
            .map(|p| {
                let hard = p.is_hard();
                (p.part, hard)
            })
            .collect());
    }
    let files = agile_sim::part_files::load_beside_catalog(&a.part_files)?;
    Ok(files
        .workpieces()
        .into_iter()
        .take(a.parts)
        .map(|p| {
            let hard = !p.hard_reasons().is_empty();
            (p, hard)
        })
        .collect())
}

fn main() -> anyhow::Result<()> {
    // As the `adapt` commands do.
    agile_learn::memory::keep_freed_memory();
    let a = Args::parse();
    let (episodes, seed) = (a.episodes, a.seed);
    let base_path = a.base.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx")
    });
    let (base_onnx, base) = read_model_with_manifest(&base_path)?;
    let cfg = EdgeConfig::defaults_with(Path::new("(defaults)"), &a.overrides)?;
    let camera = cell_camera();
    let renderer = Arc::new(cell_renderer());
    let settings = AdaptSettings {
        face_memory: !a.no_face_memory,
        face_train_epochs: a.face_train_epochs,
        ..Default::default()
    };
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, &base)?;
    let parts = measured_parts(&a, &base)?;
    let work = std::env::temp_dir().join(format!("fewshot-episodes-{}", std::process::id()));
    let mut totals: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    println!(
        "{:<8} {:<5} {:<6} {:>8} {:>12} {:>15} {:>15} {:>8} {:>9}  failures",
        "part",
        "kind",
        "model",
        "tune s",
        "F/B",
        "px med / p95",
        "px F / B med",
        "success",
        "mean s"
    );
    let only = a.part.clone();
    if let Some(name) = &only {
        anyhow::ensure!(
            parts.iter().any(|(p, _)| p.name() == name),
            "--part {name} is not among the {} parts asked for ({})",
            parts.len(),
            parts
                .iter()
                .map(|(p, _)| p.name().to_owned())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let show_events = a.events;
    for (pi, (part, hard)) in parts.iter().enumerate() {
        if only.as_ref().is_some_and(|n| n != part.name()) {
            continue;
        }
        let mut models = vec![("base".to_string(), base_onnx.clone(), 0.0, false)];
        let mut refused = None;
        for n in [1usize, 5, 10] {
            let dir = work.join(format!("{}-{n}", part.name()));
            let labels = shots::write_simulated(&dir, part, n, seed + 1000 * n as u64)?;
            // Shots the importer refuses (a part the camera cannot see in depth) are a result
            // for this part, not the end of the run.
            let shots = match shots::import(&labels, &camera) {
                Ok(s) => s,
                Err(e) => {
                    refused = Some(format!(
                        "N={n}: {}",
                        agile_shared::error_chain::one_line(&e)
                    ));
                    break;
                }
            };
            let t0 = std::time::Instant::now();
            let a = adapt(
                &base_onnx,
                &base,
                &shots,
                &rehearsal,
                &format!("{}-n{n}", part.name()),
                &camera,
                &settings,
                &mut |_, _, _| {},
            )?;
            let kept = a.report.face_memory.as_ref().is_some_and(|m| m.kept);
            models.push((format!("N={n}"), a.onnx, t0.elapsed().as_secs_f64(), kept));
        }
        if let Some(why) = refused {
            println!(
                "{:<8} {:<5} shots refused, not adapted: {why}",
                part.name(),
                if *hard { "hard" } else { "easy" }
            );
            continue;
        }
        for (name, onnx, tune_s, memory) in &models {
            // Front/Back by the model alone, on the same frames, where it carries a memory.
            let without = if *memory {
                let model = AnchorModel::from_bytes(onnx, SessionSettings::default())?;
                let mut alone =
                    Perception::configured(model, camera, &cfg.perception).with_face_memory(false);
                let e = frame_eval(
                    &mut alone,
                    part,
                    &renderer,
                    seed * 104_729 + pi as u64,
                    EVAL_FRAMES,
                )?;
                format!(" ({:.0} %)", e.front_back * 100.0)
            } else {
                String::new()
            };
            let model = AnchorModel::from_bytes(onnx, SessionSettings::default())?;
            let mut stage =
                PerceptionStage::new(Perception::configured(model, camera, &cfg.perception));
            let e = frame_eval(
                stage.perception_mut(),
                part,
                &renderer,
                seed * 104_729 + pi as u64,
                EVAL_FRAMES,
            )?;
            // The same episodes for every model of this part.
            let mut rng = ChaCha8Rng::seed_from_u64(seed * 7919 + pi as u64);
            let (mut ok, mut ok_s) = (0usize, 0.0);
            let mut fails: BTreeMap<String, usize> = BTreeMap::new();
            let (mut rechecked, mut rechecked_ok) = (0usize, 0usize);
            for _ in 0..episodes {
                let pose = random_pose(&mut rng, None);
                let look = Look::randomized(&mut rng);
                let r = run_episode(
                    &Episode {
                        cfg: &cfg,
                        part,
                        pose,
                        look,
                        seed: rng.gen(),
                        goal_yaw_rad: None,
                    },
                    &mut stage,
                    &renderer,
                );
                if show_events && r.verdict.outcome != Outcome::Success {
                    println!("    {name}: {:?}", r.verdict);
                    for (t, e) in &r.events {
                        println!("      {:7.3} s  {e:?}", *t as f64 / 1e9);
                    }
                }
                let won = r.verdict.outcome == Outcome::Success;
                if r.events
                    .iter()
                    .any(|(_, e)| matches!(e, TaskEvent::Rechecking { .. }))
                {
                    rechecked += 1;
                    rechecked_ok += usize::from(won);
                }
                if won {
                    ok += 1;
                    ok_s += r.log.duration_s;
                } else {
                    *fails.entry(format!("{:?}", r.verdict.outcome)).or_default() += 1;
                }
            }
            let t = totals.entry(name.clone()).or_default();
            t.0 += ok;
            t.1 += episodes;
            println!(
                "{:<8} {:<5} {:<6} {:>8} {:>12} {:>15} {:>15} {:>8} {:>9}  {}",
                part.name(),
                if *hard { "hard" } else { "easy" },
                name,
                if *tune_s > 0.0 {
                    format!("{tune_s:.1}")
                } else {
                    "-".into()
                },
                format!("{:.0} %{without}", e.front_back * 100.0),
                format!("{:.2} / {:.1}", e.median_px, e.p95_px),
                format!("{:.2} / {:.2}", e.front_median_px, e.back_median_px),
                format!("{ok}/{episodes}"),
                if ok > 0 {
                    format!("{:.1}", ok_s / ok as f64)
                } else {
                    "-".into()
                },
                fails
                    .iter()
                    .map(|(k, v)| format!("{v} {k}"))
                    .chain(
                        (rechecked > 0)
                            .then(|| format!("rechecked {rechecked} ({rechecked_ok} won)"))
                    )
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    for (name, (ok, n)) in totals.iter().filter(|(_, (_, n))| *n > 0) {
        println!(
            "all parts, {name}: {ok}/{n} ({:.0} %)",
            100.0 * *ok as f64 / *n as f64
        );
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}
