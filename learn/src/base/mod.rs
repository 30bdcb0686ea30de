//! Base training: the anchor model from simulator frames of DID-127-sim's training parts (and,
//! when asked, parts of more generated catalogs), every parameter or the face head alone, then
//! exported to ONNX with its manifest. `agile-station train-base` is its command (feature `cli`,
//! [`cli`]); few-shot adaptation of a base is [`crate::fewshot`].

#[cfg(feature = "cli")]
pub mod cli;

use crate::model::net::{init_face_params, AnchorNet, FaceConfig, NetConfig};
use crate::model::{dataset, export, face_train, import, onnx_proto, train};
use agile_shared::manifest::{ModelManifest, Normalization, TrainingParts};
use agile_shared::signing::sha256_hex;
use agile_sim::catalog::{did127, CatalogError, Split, DID127_SEED};
use agile_sim::scene::cell_renderer;
use agile_sim::workpiece::Family;
use agile_vision::contract::{anchor_contract, face_contract};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a base training run does.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseSettings {
    /// Training frames to render (from training parts only).
    pub frames: usize,
    /// Validation frames (training parts, unseen poses and looks).
    pub val_frames: usize,
    /// Passes over the training frames.
    pub epochs: usize,
    /// Batch size.
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// Seed of the training data.
    pub data_seed: u64,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
    /// Render threads.
    pub threads: usize,
    /// Encoder widths at strides 2, 4, 8.
    pub widths: [usize; 3],
    /// Decoder head width.
    pub head: usize,
    /// Continue from this exported model (its network widths win over `widths` / `head`).
    pub init: Option<PathBuf>,
    /// Model version written into the manifest.
    pub version: String,
    /// Train only the face head of the `init` model, adding one when it has none.
    pub face_only: bool,
    /// Face head widths at strides 2, 4, 8 when one is added.
    pub face_widths: [usize; 3],
    /// With `face_only`: mirror each training frame at random.
    pub face_mirror: bool,
    /// Also train on every part of this many more generated catalogs (seeds 128, 129, …).
    pub extra_catalogs: u64,
    /// Leave every part of these families out, recorded in the manifest.
    pub exclude_family: Vec<Family>,
}

/// Why base training failed.
#[derive(Debug, thiserror::Error)]
pub enum BaseError {
    /// A setting is unusable; named as its command-line flag.
    #[error("{flag} {message}")]
    Setting {
        /// The flag (`--widths`, `--exclude-family`, …).
        flag: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A catalog could not be generated.
    #[error("generating the catalog of seed {seed}: {source}")]
    Catalog {
        /// Its seed.
        seed: u64,
        /// Why.
        #[source]
        source: CatalogError,
    },
    /// Rendering a frame set failed.
    #[error("rendering the {which} set: {source}")]
    Render {
        /// `training` or `validation`.
        which: &'static str,
        /// Why.
        #[source]
        source: dataset::DatasetError,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The `init` model could not be imported.
    #[error("importing {path}: {source}")]
    Import {
        /// The model.
        path: PathBuf,
        /// Why.
        #[source]
        source: import::ImportError,
    },
    /// The `init` model's manifest is not a manifest.
    #[error("reading the --init model's manifest {path}: {source}")]
    Manifest {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// Training failed.
    #[error("training: {0}")]
    Train(#[from] train::TrainError),
    /// candle failed outside the training loop (the face head's set-up, the final metrics).
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// The ONNX export failed.
    #[error("exporting ONNX: {0}")]
    Export(#[from] export::ExportError),
    /// JSON encoding failed.
    #[error("encoding JSON: {0}")]
    Json(#[source] serde_json::Error),
}

/// What a training run reports as it goes: a bar per stage, a line per epoch.
pub trait Progress: Send {
    /// A stage of `len` steps starts (`render`, `train`, `face`).
    fn stage(&mut self, what: &str, len: usize);
    /// One step done, with the running loss when there is one.
    fn step(&mut self, loss: Option<f64>);
    /// An epoch's summary line.
    fn line(&mut self, line: String);
    /// The stage is over.
    fn finish_stage(&mut self);
}

/// A trained network, before it is written.
pub struct Trained {
    /// Its description.
    pub net: NetConfig,
    /// Its parameters.
    pub vars: candle_nn::VarMap,
    /// The manifest's metrics.
    pub metrics: BTreeMap<String, f64>,
    /// The `init` model's version, when continued from one.
    pub parent_version: Option<String>,
}

fn setting(flag: &'static str, message: String) -> BaseError {
    BaseError::Setting { flag, message }
}

/// Checks the settings that need no rendering, before minutes of it.
pub fn check(s: &BaseSettings) -> Result<(), BaseError> {
    for (flag, widths) in [("--widths", &s.widths), ("--face-widths", &s.face_widths)] {
        if widths.contains(&0) {
            return Err(setting(
                flag,
                format!("{widths:?}: every width must be at least 1"),
            ));
        }
    }
    if s.head == 0 {
        return Err(setting(
            "--head",
            "0: the decoder head needs at least 1 channel".into(),
        ));
    }
    if let Some(init) = &s.init {
        refuse_seen_families(init, &s.exclude_family)?;
    }
    Ok(())
}

/// Renders the frames and trains as `s` says.
pub fn train_base(s: &BaseSettings, progress: &mut dyn Progress) -> Result<Trained, BaseError> {
    check(s)?;
    let catalog = did127(DID127_SEED).map_err(|source| BaseError::Catalog {
        seed: DID127_SEED,
        source,
    })?;
    let mut extra = Vec::new();
    for k in 0..s.extra_catalogs {
        let seed = DID127_SEED + 1 + k;
        extra.extend(did127(seed).map_err(|source| BaseError::Catalog { seed, source })?);
    }
    let parts: Vec<_> = catalog
        .iter()
        .filter(|c| c.split == Split::Train)
        .chain(extra.iter())
        .map(|c| &c.part)
        .filter(|p| !s.exclude_family.contains(&p.def.family))
        .collect();
    if parts.is_empty() {
        return Err(setting(
            "--exclude-family",
            format!(
                "{:?} leaves no part to train on",
                family_names(&s.exclude_family)
            ),
        ));
    }
    tracing::info!(
        parts = parts.len(),
        excluded_families = ?family_names(&s.exclude_family),
        frames = s.frames,
        "rendering training frames from training parts only"
    );
    let renderer = cell_renderer();
    progress.stage("render", s.frames + s.val_frames);
    let (train_set, val_set) = {
        let ticks = std::sync::Mutex::new(&mut *progress);
        let tick = || {
            if let Ok(mut p) = ticks.lock() {
                p.step(None);
            }
        };
        let train_set =
            dataset::render_set(&renderer, &parts, s.data_seed, s.frames, s.threads, &tick)
                .map_err(|source| BaseError::Render {
                    which: "training",
                    source,
                })?;
        let val_set = dataset::render_set(
            &renderer,
            &parts,
            s.data_seed.wrapping_add(1_000_003),
            s.val_frames,
            s.threads,
            &tick,
        )
        .map_err(|source| BaseError::Render {
            which: "validation",
            source,
        })?;
        (train_set, val_set)
    };
    progress.finish_stage();
    let mut net = NetConfig {
        widths: s.widths,
        head: s.head,
        face: None,
    };
    let mut parent_version = None;
    let init = match &s.init {
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|source| BaseError::Io {
                path: p.clone(),
                source,
            })?;
            let imported = import::import(&bytes, &candle_core::Device::Cpu).map_err(|source| {
                BaseError::Import {
                    path: p.clone(),
                    source,
                }
            })?;
            net = imported.net;
            if imported.version.as_deref() == Some(s.version.as_str()) {
                return Err(setting(
                    "--version",
                    format!(
                        "{} is the version of the --init model; give the continued model a new one",
                        s.version
                    ),
                ));
            }
            parent_version = imported.version;
            Some(imported.vars)
        }
        None => None,
    };
    let cfg = train::TrainConfig {
        net,
        epochs: s.epochs,
        batch: s.batch,
        lr: s.lr,
        seed: s.seed,
        ..Default::default()
    };
    let (net, vars, metrics) = match (s.face_only, init) {
        (true, Some(vars)) => train_face_head(s, net, vars, &train_set, &val_set, progress)?,
        (_, init) => train_all(&cfg, init, &train_set, &val_set, progress)?,
    };
    Ok(Trained {
        net,
        vars,
        metrics,
        parent_version,
    })
}

fn family_names(families: &[Family]) -> Vec<&'static str> {
    families.iter().map(|f| f.name()).collect()
}

/// What the manifest says about the parts trained on: absent for exactly DID-127-sim's
/// training split, as every manifest before the field was.
fn training_parts(s: &BaseSettings) -> Option<TrainingParts> {
    (s.extra_catalogs > 0 || !s.exclude_family.is_empty()).then(|| TrainingParts {
        excluded_families: family_names(&s.exclude_family)
            .into_iter()
            .map(str::to_owned)
            .collect(),
        extra_catalogs: s.extra_catalogs,
    })
}

/// A model continued from `init` has seen everything `init` saw: continuing it with a family
/// left out that `init` was trained on would record a model as new to parts it has learnt.
/// `init`'s manifest (`<stem>.json` beside it) says what it left out; none means nothing.
fn refuse_seen_families(init: &Path, excluded: &[Family]) -> Result<(), BaseError> {
    if excluded.is_empty() {
        return Ok(());
    }
    let man_path = init.with_extension("json");
    let init_excluded: Vec<String> = match std::fs::read(&man_path) {
        Ok(bytes) => serde_json::from_slice::<ModelManifest>(&bytes)
            .map_err(|source| BaseError::Manifest {
                path: man_path.clone(),
                source,
            })?
            .training_parts
            .map(|t| t.excluded_families)
            .unwrap_or_default(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(source) => {
            return Err(BaseError::Io {
                path: man_path,
                source,
            })
        }
    };
    let seen: Vec<_> = family_names(excluded)
        .into_iter()
        .filter(|f| !init_excluded.iter().any(|e| e == f))
        .collect();
    if seen.is_empty() {
        return Ok(());
    }
    Err(setting(
        "--exclude-family",
        format!(
            "{seen:?}: the --init model {} was trained on {} (its manifest excludes only \
             {init_excluded:?}); start from a model that never saw them, or without --init",
            init.display(),
            if seen.len() == 1 {
                "that family"
            } else {
                "those families"
            },
        ),
    ))
}

type Outcome = (NetConfig, candle_nn::VarMap, BTreeMap<String, f64>);

/// Trains every parameter (from `init` or a seeded start); returns the manifest's metrics.
fn train_all(
    cfg: &train::TrainConfig,
    init: Option<candle_nn::VarMap>,
    train_set: &[dataset::Sample],
    val_set: &[dataset::Sample],
    progress: &mut dyn Progress,
) -> Result<Outcome, BaseError> {
    progress.stage("train", train_set.len().div_ceil(cfg.batch) * cfg.epochs);
    let reports = {
        let progress = std::cell::RefCell::new(&mut *progress);
        let mut on_step = |l: f64| progress.borrow_mut().step(Some(l));
        let mut on_epoch = |r: &train::EpochReport| {
            if let Some(v) = &r.val {
                progress.borrow_mut().line(format!(
                    "epoch {:>2}: loss {:.4}  val class {:.2}%  median {:.2} px  p95 {:.2} px",
                    r.epoch,
                    r.loss,
                    v.class_accuracy * 100.0,
                    v.median_px,
                    v.p95_px
                ));
            }
        };
        let (vars, _net, reports) =
            train::train(cfg, init, train_set, val_set, &mut on_step, &mut on_epoch)?;
        (vars, reports)
    };
    progress.finish_stage();
    let (vars, reports) = reports;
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

/// Trains the face head of the imported model `vars` alone, adding one (seeded from `seed`)
/// when `net` has none; returns the manifest's metrics, of the whole model with its new head.
fn train_face_head(
    s: &BaseSettings,
    mut net: NetConfig,
    vars: candle_nn::VarMap,
    train_set: &[dataset::Sample],
    val_set: &[dataset::Sample],
    progress: &mut dyn Progress,
) -> Result<Outcome, BaseError> {
    let dev = candle_core::Device::Cpu;
    if net.face.is_none() {
        net.face = Some(FaceConfig {
            widths: s.face_widths,
        });
        init_face_params(&net, &vars, s.seed, &dev)?;
    }
    let cfg = face_train::FaceTrainConfig {
        epochs: s.epochs,
        batch: s.batch,
        lr: s.lr,
        seed: s.seed,
        mirror: s.face_mirror,
        ..Default::default()
    };
    progress.stage("face", train_set.len().div_ceil(s.batch) * s.epochs);
    let reports = {
        let progress = std::cell::RefCell::new(&mut *progress);
        let mut on_step = |l: f64| progress.borrow_mut().step(Some(l));
        let mut on_epoch = |r: &face_train::FaceEpoch| {
            progress.borrow_mut().line(format!(
                "epoch {:>2}: loss {:.4}  val Front/Back {}",
                r.epoch,
                r.loss,
                r.val_accuracy
                    .map_or("-".into(), |v| format!("{:.2}%", v * 100.0))
            ));
        };
        face_train::train_face(
            &cfg,
            net,
            &vars,
            train_set,
            val_set,
            &mut on_step,
            &mut on_epoch,
        )?
    };
    progress.finish_stage();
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

/// Exports `t`, writes it to `out` and its manifest beside it as `<stem>.json` (the model last,
/// by rename, so that a reader never finds a model without its manifest); returns the manifest
/// and the model's size in bytes.
pub fn write_model(
    s: &BaseSettings,
    t: &Trained,
    out: &Path,
) -> Result<(ModelManifest, usize), BaseError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| BaseError::Io { path, source }
    };
    let model = export::export(&t.net, &t.vars, &[("agile.version", s.version.clone())])?;
    let bytes = onnx_proto::encode(&model);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let tmp = out.with_extension("onnx.part");
    std::fs::write(&tmp, &bytes).map_err(io(&tmp))?;
    let (contract_in, contract_out) = anchor_contract();
    let mut outputs = vec![contract_out];
    if t.net.face.is_some() {
        outputs.push(face_contract());
    }
    let manifest = ModelManifest {
        version: s.version.clone(),
        parent_version: t.parent_version.clone(),
        sha256: sha256_hex(&bytes),
        inputs: vec![contract_in],
        outputs,
        normalization: Normalization {
            channels: vec![
                "r".into(),
                "g".into(),
                "b".into(),
                "height_above_table".into(),
            ],
            scale: vec![255.0, 255.0, 255.0, agile_vision::anchor::HEIGHT_SCALE_M],
            mean: vec![0.5, 0.5, 0.5, 0.0],
            std: vec![0.25, 0.25, 0.25, 1.0],
        },
        created_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        training_seed: Some(s.data_seed),
        training_parts: training_parts(s),
        metrics: t.metrics.clone(),
        lineage: None,
    };
    let man_path = out.with_extension("json");
    let json = serde_json::to_vec_pretty(&manifest).map_err(BaseError::Json)?;
    std::fs::write(&man_path, json).map_err(io(&man_path))?;
    std::fs::rename(&tmp, out).map_err(io(out))?;
    Ok((manifest, bytes.len()))
}
