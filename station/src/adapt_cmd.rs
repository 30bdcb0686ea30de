//! `agile-station adapt`: few-shot adaptation of a registry model on labeled shots, into a new
//! signed registry version.

use agile_shared::config::StationConfig;
use agile_station::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
use agile_station::fewshot::shots;
use agile_station::registry::key::StationKey;
use agile_station::registry::{check_version, Registry};
use anyhow::{bail, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `adapt`.
#[derive(clap::Args)]
pub struct Args {
    /// The registry version to start from.
    #[arg(long)]
    base: String,
    /// The labeled shots (COCO keypoints JSON; images and `.depth.png` beside it).
    #[arg(long)]
    shots: PathBuf,
    /// The new version's name.
    #[arg(long)]
    out: String,
    /// The station TOML file (`[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    /// Most epochs.
    #[arg(long, default_value_t = AdaptSettings::default().epochs)]
    epochs: usize,
    /// Seed of the split, augmentation and shuffling.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames of the base training distribution mixed in (0: none).
    #[arg(long, default_value_t = AdaptSettings::default().rehearsal)]
    rehearsal: usize,
}

pub fn run(a: &Args) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    check_version(&a.out)?;
    let key = StationKey::load_or_create(&cfg.registry.key_path)?;
    let reg = Registry::open(&cfg.registry.dir)?;
    if reg.versions()?.contains(&a.out) {
        bail!(
            "version {} is already in the registry {}: pick a new name",
            a.out,
            reg.dir().display()
        );
    }
    let base = reg.get(&a.base)?;
    let base_onnx = base.read_model()?;
    let camera = agile_sim::scene::cell_camera();
    let shots = shots::import(&a.shots, &camera)?;
    let settings = AdaptSettings {
        epochs: a.epochs,
        seed: a.seed,
        rehearsal: a.rehearsal,
        ..AdaptSettings::default()
    };
    eprintln!(
        "rendering {} rehearsal frames of the base training distribution …",
        settings.rehearsal
    );
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed)?;
    let pb = ProgressBar::new(settings.epochs as u64);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} epoch {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let adapted = adapt(
        &base_onnx,
        &base.manifest,
        &shots,
        &rehearsal,
        &a.out,
        &camera,
        &settings,
        &mut |epoch, _, loss| {
            pb.set_position(epoch as u64);
            pb.set_message(format!("loss {loss:.3}"));
        },
    )?;
    pb.finish_and_clear();
    let r = &adapted.report;
    let entry = reg.add(&adapted.onnx, &adapted.manifest, &key)?;
    println!(
        "adapted {} → {} on {} shots ({} trained on, {} held for validation; {} samples, {} rehearsal) \
         in {:.1} s: {} epochs, kept epoch {}",
        a.base,
        a.out,
        shots.len(),
        r.train_shots,
        r.val_shots,
        r.samples,
        r.rehearsal,
        r.seconds,
        r.epochs_run,
        r.best_epoch
    );
    if let (Some(b), Some(v)) = (&r.val_before, &r.val_after) {
        println!(
            "validation shots: median {:.2} px → {:.2} px, Front/Back {:.0} % → {:.0} %",
            b.median_px,
            v.median_px,
            b.class_accuracy * 100.0,
            v.class_accuracy * 100.0
        );
    }
    println!(
        "registered {} at {} — deploy with `agile-station deploy --model {} --robot ID`",
        a.out,
        entry.dir.display(),
        a.out
    );
    Ok(())
}
