//! `agile-station train-base`: render DID-127-sim training frames, train the anchor network,
//! export ONNX and write its manifest.

use agile_learn::model::net::{init_face_params, AnchorNet, FaceConfig, NetConfig};
use agile_learn::model::{dataset, export, face_train, onnx_proto, train};
use agile_shared::manifest::{
    anchor_contract, face_contract, ModelManifest, Normalization, TrainingParts,
};
use agile_shared::signing::sha256_hex;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::scene::cell_renderer;
use agile_sim::workpiece::Family;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Arguments of `train-base`.
#[derive(clap::Args)]
pub struct Args {
    /// Where to write the model; the manifest goes beside it as `<stem>.json`.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    out: PathBuf,
    /// Training frames to render (from training parts only).
    #[arg(long, default_value_t = 6000)]
    frames: usize,
    /// Validation frames (training parts, unseen poses and looks).
    #[arg(long, default_value_t = 300)]
    val_frames: usize,
    /// Passes over the training frames.
    #[arg(long, default_value_t = 12)]
    epochs: usize,
    /// Batch size.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Learning rate.
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    /// Seed of the training data.
    #[arg(long, default_value_t = 1)]
    data_seed: u64,
    /// Seed of initialisation and shuffling.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Render threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Encoder widths at strides 2, 4, 8 (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [8usize, 16, 32])]
    widths: Vec<usize>,
    /// Decoder head width.
    #[arg(long, default_value_t = 8)]
    head: usize,
    /// Continue training from this exported model (its network widths win over --widths/--head).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Model version to write into the manifest.
    #[arg(long, default_value = "anchor-base-1")]
    version: String,
    /// Train only the face head (Front/Back logits from the whole frame) of the --init model,
    /// adding one when it has none (one it has goes on training); its heatmaps are left exactly
    /// as they are.
    #[arg(long, requires = "init")]
    face_only: bool,
    /// Face head widths at strides 2, 4, 8 when one is added (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [12usize, 24, 48])]
    face_widths: Vec<usize>,
    /// With --face-only: mirror each training frame at random, left–right and/or top–bottom
    /// (Front/Back does not change under a mirror).
    #[arg(long, requires = "face_only")]
    face_mirror: bool,
    /// Also train on every part of this many more procedurally generated catalogs (catalog
    /// seeds 128, 129, ...; DID-127-sim is seed 127): new parts of the same families, none of
    /// them DID-127-sim's held-out parts, so the network sees more shapes than 102.
    #[arg(long, default_value_t = 0)]
    extra_catalogs: u64,
    /// Leave every part of these families out of training (comma-separated, as part files
    /// spell them: `ring`, `phone_case`, `l_bracket`), in DID-127-sim and the extra catalogs:
    /// a base for which they are new parts. Recorded in the manifest; adapting from it
    /// rehearses without them too.
    #[arg(long, value_delimiter = ',')]
    exclude_family: Vec<Family>,
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_message(what.to_owned());
    pb
}

pub fn run(a: &Args) -> Result<()> {
    // Checked before minutes of rendering, not after. (clap's `num_args = 3` counted a
    // comma-separated list as one value and refused it: the count is checked here.)
    for (flag, widths) in [("--widths", &a.widths), ("--face-widths", &a.face_widths)] {
        anyhow::ensure!(
            widths.len() == 3,
            "{flag} {widths:?}: three widths expected, at strides 2, 4 and 8"
        );
        anyhow::ensure!(
            widths.iter().all(|&w| w > 0),
            "{flag} {widths:?}: every width must be at least 1"
        );
    }
    anyhow::ensure!(
        a.head > 0,
        "--head 0: the decoder head needs at least 1 channel"
    );
    if let Some(init) = &a.init {
        refuse_seen_families(init, &a.exclude_family)?;
    }
    let catalog = did127(DID127_SEED).context("generating DID-127-sim")?;
    let mut extra = Vec::new();
    for k in 0..a.extra_catalogs {
        let seed = DID127_SEED + 1 + k;
        extra.extend(
            did127(seed).with_context(|| format!("generating the catalog of seed {seed}"))?,
        );
    }
    let parts: Vec<_> = catalog
        .iter()
        .filter(|c| c.split == Split::Train)
        .chain(extra.iter())
        .map(|c| &c.part)
        .filter(|p| !a.exclude_family.contains(&p.def.family))
        .collect();
    anyhow::ensure!(
        !parts.is_empty(),
        "--exclude-family {:?} leaves no part to train on",
        family_names(&a.exclude_family)
    );
    tracing::info!(
        parts = parts.len(),
        excluded_families = ?family_names(&a.exclude_family),
        frames = a.frames,
        "rendering training frames from training parts only"
    );
    let renderer = cell_renderer();
    let pb = bar(a.frames + a.val_frames, "render");
    let tick = || pb.inc(1);
    let train_set = dataset::render_set(&renderer, &parts, a.data_seed, a.frames, a.threads, &tick)
        .context("rendering the training set")?;
    let val_set = dataset::render_set(
        &renderer,
        &parts,
        a.data_seed.wrapping_add(1_000_003),
        a.val_frames,
        a.threads,
        &tick,
    )
    .context("rendering the validation set")?;
    pb.finish();
    let mut net = NetConfig {
        widths: [a.widths[0], a.widths[1], a.widths[2]],
        head: a.head,
        face: None,
    };
    let mut parent_version = None;
    let init = match &a.init {
        Some(p) => {
            let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            let imported = agile_learn::model::import::import(&bytes, &candle_core::Device::Cpu)
                .with_context(|| format!("importing {}", p.display()))?;
            net = imported.net;
            if imported.version.as_deref() == Some(a.version.as_str()) {
                anyhow::bail!(
                    "--version {} is the version of the --init model; give the continued model a new one",
                    a.version
                );
            }
            parent_version = imported.version;
            Some(imported.vars)
        }
        None => None,
    };
    let cfg = train::TrainConfig {
        net,
        epochs: a.epochs,
        batch: a.batch,
        lr: a.lr,
        seed: a.seed,
        ..Default::default()
    };
    let (net, vars, metrics) = match (a.face_only, init) {
        (true, Some(vars)) => train_face_head(a, net, vars, &train_set, &val_set)?,
        (_, init) => train_all(&cfg, init, &train_set, &val_set)?,
    };
    write_model(a, &net, &vars, metrics, parent_version)
}

fn family_names(families: &[Family]) -> Vec<&'static str> {
    families.iter().map(|f| f.name()).collect()
}

/// What the manifest says about the parts trained on: absent for exactly DID-127-sim's
/// training split, as every manifest before the field was.
fn training_parts(a: &Args) -> Option<TrainingParts> {
    (a.extra_catalogs > 0 || !a.exclude_family.is_empty()).then(|| TrainingParts {
        excluded_families: family_names(&a.exclude_family)
            .into_iter()
            .map(str::to_owned)
            .collect(),
        extra_catalogs: a.extra_catalogs,
    })
}

/// A model continued from `init` has seen everything `init` saw: continuing it with a family
/// left out that `init` was trained on would record a model as new to parts it has learnt.
/// `init`'s manifest (`<stem>.json` beside it) says what it left out; none means nothing.
fn refuse_seen_families(init: &std::path::Path, excluded: &[Family]) -> Result<()> {
    if excluded.is_empty() {
        return Ok(());
    }
    let man_path = init.with_extension("json");
    let init_excluded: Vec<String> = match std::fs::read(&man_path) {
        Ok(bytes) => serde_json::from_slice::<ModelManifest>(&bytes)
            .with_context(|| format!("reading the --init model's manifest {}", man_path.display()))?
            .training_parts
            .map(|t| t.excluded_families)
            .unwrap_or_default(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", man_path.display())),
    };
    let seen: Vec<_> = family_names(excluded)
        .into_iter()
        .filter(|f| !init_excluded.iter().any(|e| e == f))
        .collect();
    anyhow::ensure!(
        seen.is_empty(),
        "--exclude-family {seen:?}: the --init model {} was trained on {} (its manifest excludes only {init_excluded:?}); start from a model that never saw them, or without --init",
        init.display(),
        if seen.len() == 1 { "that family" } else { "those families" },
    );
    Ok(())
}

/// Trains every parameter (from `init` or a seeded start); returns the manifest's metrics.
fn train_all(
    cfg: &train::TrainConfig,
    init: Option<candle_nn::VarMap>,
    train_set: &[dataset::Sample],
    val_set: &[dataset::Sample],
) -> Result<(NetConfig, candle_nn::VarMap, BTreeMap<String, f64>)> {
    let pb = bar(train_set.len().div_ceil(cfg.batch) * cfg.epochs, "train");
    let mut on_step = |l: f64| {
        pb.inc(1);
        pb.set_message(format!("loss {l:.3}"));
    };
    let mut on_epoch = |r: &train::EpochReport| {
        if let Some(v) = &r.val {
            let line = format!(
                "epoch {:>2}: loss {:.4}  val class {:.2}%  median {:.2} px  p95 {:.2} px",
                r.epoch,
                r.loss,
                v.class_accuracy * 100.0,
                v.median_px,
                v.p95_px
            );
            // A hidden bar (no terminal) would swallow the line.
            if pb.is_hidden() {
                eprintln!("{line}");
            } else {
                pb.println(line);
            }
        }
    };
    let (vars, _net, reports) =
        train::train(cfg, init, train_set, val_set, &mut on_step, &mut on_epoch)?;
    pb.finish();
    let mut metrics = BTreeMap::new();
    if let Some(v) = reports.last().and_then(|r| r.val) {
        metrics.insert("val_class_accuracy".into(), v.class_accuracy);
        metrics.insert("val_median_px".into(), v.median_px);
        metrics.insert("val_p95_px".into(), v.p95_px);
    }
    if let Some(r) = reports.last() {
        metrics.insert("train_loss".into(), r.loss);
    }
    Ok((cfg.net, vars, metrics))
}

/// Trains the face head of the imported model `vars` alone, adding one (seeded from `--seed`)
/// when `net` has none; returns the manifest's metrics, of the whole model with its new head.
fn train_face_head(
    a: &Args,
    mut net: NetConfig,
    vars: candle_nn::VarMap,
    train_set: &[dataset::Sample],
    val_set: &[dataset::Sample],
) -> Result<(NetConfig, candle_nn::VarMap, BTreeMap<String, f64>)> {
    let dev = candle_core::Device::Cpu;
    if net.face.is_none() {
        net.face = Some(FaceConfig {
            widths: [a.face_widths[0], a.face_widths[1], a.face_widths[2]],
        });
        init_face_params(&net, &vars, a.seed, &dev).context("initialising the face head")?;
    }
    let cfg = face_train::FaceTrainConfig {
        epochs: a.epochs,
        batch: a.batch,
        lr: a.lr,
        seed: a.seed,
        mirror: a.face_mirror,
        ..Default::default()
    };
    let pb = bar(train_set.len().div_ceil(a.batch) * a.epochs, "face");
    let mut on_step = |l: f64| {
        pb.inc(1);
        pb.set_message(format!("loss {l:.3}"));
    };
    let mut on_epoch = |r: &face_train::FaceEpoch| {
        let line = format!(
            "epoch {:>2}: loss {:.4}  val Front/Back {}",
            r.epoch,
            r.loss,
            r.val_accuracy
                .map_or("-".into(), |v| format!("{:.2}%", v * 100.0))
        );
        if pb.is_hidden() {
            eprintln!("{line}");
        } else {
            pb.println(line);
        }
    };
    let reports = face_train::train_face(
        &cfg,
        net,
        &vars,
        train_set,
        val_set,
        &mut on_step,
        &mut on_epoch,
    )?;
    pb.finish();
    let model = AnchorNet::new(
        net,
        candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &dev),
    )?;
    let val: Vec<&dataset::Sample> = val_set.iter().collect();
    let m = train::metrics(&val, &train::predict(&model, &val, &dev)?, 0.0);
    let mut metrics = BTreeMap::new();
    metrics.insert("val_class_accuracy".into(), m.class_accuracy);
    metrics.insert("val_median_px".into(), m.median_px);
    metrics.insert("val_p95_px".into(), m.p95_px);
    if let Some(r) = reports.last() {
        metrics.insert("face_train_loss".into(), r.loss);
    }
    Ok((net, vars, metrics))
}

/// Exports the model, writes it and its manifest beside it (the model last, by rename, so that
/// a reader never finds a model without its manifest).
fn write_model(
    a: &Args,
    net: &NetConfig,
    vars: &candle_nn::VarMap,
    metrics: BTreeMap<String, f64>,
    parent_version: Option<String>,
) -> Result<()> {
    let model = export::export(
        net,
        vars,
        &[
            ("agile.version", a.version.clone()),
            ("agile.net", serde_json::to_string(net)?),
        ],
    )?;
    let bytes = onnx_proto::encode(&model);
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let tmp = a.out.with_extension("onnx.part");
    std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
    let sha = sha256_hex(&bytes);
    let (contract_in, contract_out) = anchor_contract();
    let mut outputs = vec![contract_out];
    if net.face.is_some() {
        outputs.push(face_contract());
    }
    let manifest = ModelManifest {
        version: a.version.clone(),
        parent_version,
        sha256: sha,
        inputs: vec![contract_in],
        outputs,
        normalization: Normalization {
            channels: vec![
                "r".into(),
                "g".into(),
                "b".into(),
                "height_above_table".into(),
            ],
            scale: vec![255.0, 255.0, 255.0, agile_shared::anchor::HEIGHT_SCALE_M],
            mean: vec![0.5, 0.5, 0.5, 0.0],
            std: vec![0.25, 0.25, 0.25, 1.0],
        },
        created_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        training_seed: Some(a.data_seed),
        training_parts: training_parts(a),
        metrics,
        lineage: None,
    };
    let man_path = a.out.with_extension("json");
    std::fs::write(&man_path, serde_json::to_vec_pretty(&manifest)?)
        .with_context(|| format!("writing {}", man_path.display()))?;
    std::fs::rename(&tmp, &a.out)
        .with_context(|| format!("moving the model into {}", a.out.display()))?;
    println!(
        "wrote {} ({} bytes, sha256 {}) and {}",
        a.out.display(),
        bytes.len(),
        manifest.sha256,
        man_path.display()
    );
    Ok(())
}
