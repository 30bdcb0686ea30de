//! Few-shot adaptation: a registry model fine-tuned on a handful of labeled shots of a new part.
//!
//! The backbone stays frozen and runs once per (augmented) shot; only the head — by default
//! `h1` and `out`, the layers after the decoder — learns, on the cached features, with AdamW
//! and the base training's loss. Frames of the base training distribution are mixed in
//! (rehearsal), so that shots of mostly one face do not make the head forget the other. With
//! three shots or more a share of them is held back as a validation split: training stops when
//! its loss has not improved for `patience` epochs and keeps the best epoch ([`head_adapt`]).
//! The face head adapts on a thread of its own meanwhile ([`face_adapt`]). The result is
//! exported to ONNX with a manifest whose lineage names the parent version, every shot's hash
//! and the settings.

use super::augment;
use super::face_adapt::{self, FaceAdaptReport};
use super::head_adapt;
pub use super::report::{AdaptReport, Phases};
pub use super::settings::{AdaptError, AdaptSettings};
use super::shots::Shot;
use crate::model::dataset::Sample;
use crate::model::export;
use crate::model::import::import;
use crate::model::net::{AnchorNet, Op};
use crate::model::onnx_proto;
use crate::model::train::{self, Metrics};
use agile_shared::manifest::{Lineage, ModelManifest};
use agile_shared::signing::sha256_hex;
use agile_vision::camera::MountedCamera;
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarBuilder;
use rand::seq::SliceRandom;
use rand_chacha::rand_core::SeedableRng;
use std::time::Instant;

/// An adapted model, not yet signed or stored.
pub struct Adapted {
    /// The ONNX file.
    pub onnx: Vec<u8>,
    /// Its manifest (sha256, lineage, metrics filled in).
    pub manifest: ModelManifest,
    /// What happened.
    pub report: AdaptReport,
}

/// `count` frames of the base model's training distribution (DID-127-sim training parts,
/// randomised looks, without the families the base's manifest says it left out), rendered from
/// `seed`: mixed into adaptation so that a few shots of one face do not make the head forget the
/// other (rehearsal). A family the base never saw stays unseen but for the shots.
pub fn rehearsal_set(
    count: usize,
    seed: u64,
    base: &ModelManifest,
) -> Result<Vec<Sample>, AdaptError> {
    if count == 0 {
        return Ok(Vec::new());
    }
    let parts =
        super::unseen::seen_parts(base).map_err(|e| AdaptError::Rehearsal(e.to_string()))?;
    let parts: Vec<&_> = parts.iter().collect();
    let renderer = agile_sim::scene::cell_renderer();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    crate::model::dataset::render_set(&renderer, &parts, seed, count, threads, &|| {})
        .map_err(|e| AdaptError::Rehearsal(e.to_string()))
}

/// Adapts the model `base_onnx` (manifest `base`) on `shots`, with `rehearsal` frames of the
/// base distribution mixed in, into version `version`. `on_epoch(epoch, epochs, train_loss)`
/// reports progress.
#[allow(clippy::too_many_arguments)] // the inputs of one adaptation, each named
pub fn adapt(
    base_onnx: &[u8],
    base: &ModelManifest,
    shots: &[Shot],
    rehearsal: &[Sample],
    version: &str,
    camera: &MountedCamera,
    s: &AdaptSettings,
    on_epoch: &mut dyn FnMut(usize, usize, f64),
) -> Result<Adapted, AdaptError> {
    let t0 = Instant::now();
    if shots.is_empty() {
        return Err(AdaptError::NoShots);
    }
    let dev = Device::Cpu;
    let imported = import(base_onnx, &dev)?;
    let vb = VarBuilder::from_varmap(&imported.vars, DType::F32, &dev);
    let net = AnchorNet::new(imported.net, vb)?;
    let mut split_at = usize::MAX;
    for name in &s.trainable {
        let i = net
            .op_index(name)
            .ok_or_else(|| AdaptError::UnknownLayer(name.clone()))?;
        split_at = split_at.min(i);
    }
    let n_ops = imported.net.ops().len();

    // The split: a seeded share of the shots, only with three or more.
    let mut order: Vec<usize> = (0..shots.len()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
    order.shuffle(&mut rng);
    let n_val = if shots.len() >= 3 {
        ((shots.len() as f64 * s.val_share).round() as usize).clamp(1, shots.len() - 1)
    } else {
        0
    };
    let (val_idx, train_idx) = order.split_at(n_val);
    let samples_of = |idx: &[usize], variants: usize, salt: u64| -> Vec<Sample> {
        idx.iter()
            .flat_map(|&i| {
                let shot = &shots[i];
                std::iter::once(augment::sample(shot, camera)).chain((0..variants as u64).map(
                    move |k| {
                        augment::variant(shot, camera, &s.augment, s.seed ^ salt ^ i as u64, k)
                    },
                ))
            })
            .flatten()
            .collect()
    };
    let mut lap = Lap::new(t0);
    let mut train_set = samples_of(train_idx, s.variants, 0x7a11);
    let from_shots = train_set.len();
    train_set.extend_from_slice(rehearsal);
    let val_set = samples_of(val_idx, 4, 0x0a1);
    if from_shots == 0 {
        return Err(AdaptError::NoSamples);
    }
    // What whole-face-head training sees: the same seeds give the first variants again.
    let (face_set, face_from_shots) = if s.face_train_epochs > 0 {
        let mut v = samples_of(train_idx, s.face_train_variants.min(s.variants), 0x7a11);
        let n = v.len();
        v.extend_from_slice(&rehearsal[..n.min(rehearsal.len())]);
        (v, n)
    } else {
        (Vec::new(), 0)
    };

    // The frozen backbone runs once per sample; when the head starts with a convolution, its
    // column extraction on the frozen features does too (and no gradient is made for them).
    let cols_mode = matches!(imported.net.ops().get(split_at), Some(Op::Conv { .. }));
    let mut feat_hw = (0, 0);
    let mut features = |set: &[Sample]| -> Result<Vec<Tensor>, AdaptError> {
        let refs: Vec<&Sample> = set.iter().collect();
        let mut out = Vec::new();
        for chunk in refs.chunks(32) {
            let x = train::input_tensor(chunk, &dev)?;
            let f = net.forward_ops(&x, 0..split_at)?.detach();
            let (_, _, h, w) = f.dims4()?;
            feat_hw = (h, w);
            out.push(match net.frozen_cols(&f, split_at)? {
                Some(cols) if cols_mode => cols,
                _ => f,
            });
        }
        Ok(out)
    };
    let samples_s = lap.next();
    let train_feats = Tensor::cat(&features(&train_set)?, 0)?;
    let val_feats = if val_set.is_empty() {
        None
    } else {
        Some(Tensor::cat(&features(&val_set)?, 0)?)
    };
    let head = |f: &Tensor| {
        if cols_mode {
            net.forward_on_cols(f, feat_hw, split_at..n_ops)
        } else {
            net.forward_ops(f, split_at..n_ops)
        }
    };
    let val_refs: Vec<&Sample> = val_set.iter().collect();
    // The face head is not adapted: its logits on the validation shots are computed once.
    let val_face = if val_refs.is_empty() {
        None
    } else {
        net.forward_face(&train::input_tensor(&val_refs, &dev)?)?
    };
    let evaluate = |f: &Tensor, face: Option<&Tensor>| -> Result<(f64, Metrics), AdaptError> {
        let out = head(f)?;
        let t = train::targets(&val_refs, 1.0);
        let l = f64::from(train::loss(&out, &t)?.to_scalar::<f32>()?);
        let preds = train::decode_batch_with_face(&out, face)?;
        Ok((l, train::metrics(&val_refs, &preds, 0.0)))
    };
    let val_before = match &val_feats {
        Some(f) => Some(evaluate(f, val_face.as_ref())?.1),
        None => None,
    };
    // Weighed against the base model, so before the face head adapts.
    let (memory, memory_report) = if s.face_memory {
        let (m, r) = super::face_memory::build(&net, shots, camera)?;
        (m, Some(r))
    } else {
        (None, None)
    };

    let trainable: Vec<Var> = {
        let data = imported
            .vars
            .data()
            .lock()
            .map_err(|_| AdaptError::Export("variables lock poisoned".into()))?;
        let mut named: Vec<(&String, &Var)> = data
            .iter()
            .filter(|(name, _)| {
                s.trainable.iter().any(|p| {
                    name.strip_prefix(p.as_str())
                        .is_some_and(|r| r.starts_with('.'))
                })
            })
            .collect();
        // A fixed order keeps the optimiser, and so adaptation, deterministic.
        named.sort_by(|a, b| a.0.cmp(b.0));
        named.into_iter().map(|(_, v)| v.clone()).collect()
    };
    let features_s = lap.next();
    let train_refs: Vec<&Sample> = train_set.iter().collect();
    // The face head shares no parameter with the heatmap head, so it adapts on a thread of its
    // own beside it. Both already spread their matrix products over the cores, so on two cores
    // this saves less than the shorter of the two (docs/fewshot.md); more cores, more saved.
    let face_job = || -> Result<(Option<FaceAdaptReport>, f64), AdaptError> {
        let t = Instant::now();
        let report = if s.face_train_epochs > 0 && net.has_face_head() {
            let cfg = crate::model::face_train::FaceTrainConfig {
                epochs: s.face_train_epochs,
                batch: s.batch,
                lr: s.face_train_lr,
                seed: s.seed,
                mirror: true,
                ..Default::default()
            };
            let face_refs: Vec<&Sample> = face_set[..face_from_shots].iter().collect();
            face_adapt::train_face_head(
                &net,
                imported.net,
                &imported.vars,
                &cfg,
                &face_set,
                &face_refs,
                &val_set,
            )?
        } else {
            face_adapt::adapt_face(
                &net,
                &imported.vars,
                &train_refs,
                &val_refs,
                s.face_steps,
                s.face_lr,
            )?
        };
        Ok((report, t.elapsed().as_secs_f64()))
    };
    let (eval_ref, val_face_ref) = (&evaluate, val_face.as_ref());
    let val_loss = val_feats
        .as_ref()
        .map(|f| move || Ok::<f64, AdaptError>(eval_ref(f, val_face_ref)?.0));
    let (run, head_s, (face, face_s)) = std::thread::scope(|scope| {
        let face = scope.spawn(face_job);
        let t = Instant::now();
        let run = head_adapt::train_head(
            &trainable,
            &train_feats,
            &train_refs,
            &head,
            val_loss
                .as_ref()
                .map(|l| l as &dyn Fn() -> Result<f64, AdaptError>),
            s,
            &mut rng,
            on_epoch,
        );
        let head_s = t.elapsed().as_secs_f64();
        let face = face
            .join()
            .map_err(|_| AdaptError::FaceThread("it panicked".into()))?;
        Ok::<_, AdaptError>((run?, head_s, face?))
    })?;
    let (epochs_run, best_epoch) = (run.epochs_run, run.best_epoch);
    lap.next();
    let val_face_after = if val_refs.is_empty() {
        None
    } else {
        net.forward_face(&train::input_tensor(&val_refs, &dev)?)?
    };
    let val_after = match &val_feats {
        Some(f) => Some(evaluate(f, val_face_after.as_ref())?.1),
        None => None,
    };

    // The exporter writes `agile.net`, which lets the adapted model be imported again (adapted
    // further, or evaluated).
    let mut metadata = vec![("agile.version", version.to_string())];
    if let Some(m) = &memory {
        metadata.push((agile_vision::face_memory::METADATA_KEY, m.to_json()));
    }
    let proto = export::export(&imported.net, &imported.vars, &metadata)
        .map_err(|e| AdaptError::Export(e.to_string()))?;
    let onnx = onnx_proto::encode(&proto);
    let report = AdaptReport {
        train_shots: train_idx.len(),
        val_shots: n_val,
        samples: from_shots,
        rehearsal: rehearsal.len(),
        epochs_run,
        best_epoch,
        val_before,
        val_after,
        seconds: t0.elapsed().as_secs_f64(),
        held_out: None,
        face,
        face_memory: memory_report,
        phases: Phases {
            samples: samples_s,
            features: features_s,
            head: head_s,
            face: face_s,
            export: lap.next(),
        },
    };
    let mut manifest = base.clone();
    manifest.version = version.to_string();
    manifest.parent_version = Some(base.version.clone());
    manifest.sha256 = sha256_hex(&onnx);
    manifest.created_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    manifest.training_seed = Some(s.seed);
    manifest.metrics.clear();
    manifest
        .metrics
        .insert("adapt_seconds".into(), report.seconds);
    manifest
        .metrics
        .insert("adapt_shots".into(), shots.len() as f64);
    if let Some(m) = &report.face_memory {
        manifest
            .metrics
            .insert("face_memory_kept".into(), f64::from(u8::from(m.kept)));
    }
    if let Some(m) = &report.val_after {
        manifest
            .metrics
            .insert("val_class_accuracy".into(), m.class_accuracy);
        manifest.metrics.insert("val_median_px".into(), m.median_px);
    }
    manifest.lineage = Some(Lineage {
        shots: shots.iter().map(Shot::record).collect(),
        settings: serde_json::to_value(s).unwrap_or(serde_json::Value::Null),
    });
    Ok(Adapted {
        onnx,
        manifest,
        report,
    })
}

/// Seconds between successive calls of [`Lap::next`], from a start.
struct Lap(Instant);

impl Lap {
    fn new(start: Instant) -> Self {
        Self(start)
    }

    fn next(&mut self) -> f64 {
        let now = Instant::now();
        let s = (now - self.0).as_secs_f64();
        self.0 = now;
        s
    }
}
