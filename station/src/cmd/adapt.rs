//! `agile-station adapt`: few-shot adaptation of a registry model on labeled shots, into a new
//! signed registry version.

use agile_learn::fewshot::cli::{adapt_with_progress, TuneArgs};
use agile_learn::fewshot::shots;
use agile_learn::fewshot::shots_camera::{folder_camera, CAMERA_FILE};
use agile_learn::memory::keep_freed_memory;
use agile_shared::config::StationConfig;
use agile_station::registry::key::StationKey;
use agile_station::registry::{check_version, Registry};
use anyhow::{bail, Result};
use std::path::PathBuf;

/// Arguments of `adapt`.
#[derive(clap::Args)]
pub struct Args {
    /// The registry version to start from.
    #[arg(long)]
    pub(crate) base: String,
    /// The labeled shots (COCO keypoints JSON; images and `.depth.png` beside it).
    #[arg(long)]
    pub(crate) shots: PathBuf,
    /// The new version's name.
    #[arg(long)]
    pub(crate) out: String,
    /// The station TOML file (`[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    pub(crate) config: PathBuf,
    #[command(flatten)]
    pub(crate) tune: TuneArgs,
}

/// The camera the shots were taken with: their folder's `camera.json` (written by `capture`
/// from the cell's frames), else the simulated cell's, said so.
pub fn shots_camera(labels: &std::path::Path) -> Result<agile_vision::camera::MountedCamera> {
    let dir = labels.parent().unwrap_or(std::path::Path::new("."));
    Ok(match folder_camera(dir)? {
        Some(c) => c,
        None => {
            tracing::info!(
                "{} has no {CAMERA_FILE}: reading the shots with the simulated cell's camera",
                dir.display()
            );
            agile_sim::scene::cell_camera()
        }
    })
}

pub fn run(a: &Args) -> Result<()> {
    keep_freed_memory();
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
    let camera = shots_camera(&a.shots)?;
    let shots = shots::import(&a.shots, &camera)?;
    let adapted =
        adapt_with_progress(&base_onnx, &base.manifest, &shots, &a.out, &camera, &a.tune)?;
    let entry = reg.add(&adapted.onnx, &adapted.manifest, &key)?;
    println!("{}", adapted.report.summary(&a.base, &a.out));
    println!(
        "registered {} at {} — deploy with `agile-station deploy --model {} --robot ID`",
        a.out,
        entry.dir.display(),
        a.out
    );
    Ok(())
}
