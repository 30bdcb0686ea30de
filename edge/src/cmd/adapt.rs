//! `agile-edge adapt` (feature `adapt`): few-shot adaptation on the edge itself, as the paper
//! does on its Jetson — the same library as `agile-station adapt`, written beside the base model
//! as `X.onnx` + `X.json` for `[perception] model` instead of into a signed registry.

use agile_learn::fewshot::cli::{adapt_with_progress, TuneArgs};
use agile_learn::fewshot::shots;
use agile_learn::memory::keep_freed_memory;
use agile_learn::model::file::read_model_with_manifest;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Arguments of `adapt`.
#[derive(clap::Args)]
pub struct Args {
    /// The model to start from; its manifest is beside it (`X.onnx` → `X.json`).
    #[arg(long, default_value = "models/anchor-base.onnx")]
    base: PathBuf,
    /// The labeled shots (COCO keypoints JSON; images and `.depth.png` beside it).
    #[arg(long)]
    shots: PathBuf,
    /// Where the adapted model goes (`.onnx`; its manifest is written beside it as `.json`).
    #[arg(long)]
    out: PathBuf,
    /// The adapted model's version (default: the file stem of `--out`).
    #[arg(long)]
    version: Option<String>,
    /// Camera position above the table origin `x,y,z` (m), looking straight down.
    #[arg(long, value_delimiter = ',', default_values_t = [0.45, 0.0, 0.70])]
    camera_m: Vec<f64>,
    #[command(flatten)]
    tune: TuneArgs,
}

pub fn run(a: &Args) -> Result<()> {
    keep_freed_memory();
    if a.out.extension().and_then(|e| e.to_str()) != Some("onnx") {
        bail!("--out {} must name a .onnx file", a.out.display());
    }
    let out_manifest = a.out.with_extension("json");
    for p in [&a.out, &out_manifest] {
        if p.exists() {
            bail!("{} already exists: pick a new --out", p.display());
        }
    }
    let version = match &a.version {
        Some(v) => v.clone(),
        None => a
            .out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .context("--out has no file name")?,
    };
    let (base_onnx, base_manifest) = read_model_with_manifest(&a.base)?;
    let camera = crate::cmd::camera_arg::overhead(&a.camera_m)?;
    let shots = shots::import(&a.shots, &camera)?;
    let adapted = adapt_with_progress(
        &base_onnx,
        &base_manifest,
        &shots,
        &version,
        &camera,
        &a.tune,
    )?;
    let manifest_json = serde_json::to_vec_pretty(&adapted.manifest)?;
    write_pair(&a.out, &adapted.onnx, &out_manifest, &manifest_json)?;
    println!(
        "{}",
        adapted.report.summary(&base_manifest.version, &version)
    );
    println!(
        "wrote {} and {} — run it with `[perception] model = \"{}\"`",
        a.out.display(),
        out_manifest.display(),
        a.out.display()
    );
    Ok(())
}

/// Writes the model and its manifest whole or not at all: both go to temporary names first, and
/// the model's rename comes last, so a model file that exists always has its manifest.
fn write_pair(model: &Path, bytes: &[u8], manifest: &Path, json: &[u8]) -> Result<()> {
    let tmp = |p: &Path| {
        let mut name = p.as_os_str().to_owned();
        name.push(format!(".tmp-{}", std::process::id()));
        PathBuf::from(name)
    };
    let (tm, tj) = (tmp(model), tmp(manifest));
    let result = (|| -> Result<()> {
        std::fs::write(&tm, bytes).with_context(|| format!("writing {}", tm.display()))?;
        std::fs::write(&tj, json).with_context(|| format!("writing {}", tj.display()))?;
        std::fs::rename(&tj, manifest)
            .with_context(|| format!("renaming into {}", manifest.display()))?;
        std::fs::rename(&tm, model).with_context(|| format!("renaming into {}", model.display()))
    })();
    if result.is_err() {
        for p in [&tm, &tj] {
            let _ = std::fs::remove_file(p);
        }
        if !model.exists() {
            let _ = std::fs::remove_file(manifest);
        }
    }
    result
}
