//! Face-head training: it learns, and it touches nothing but the face head.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::model::dataset::render_set;
use agile_learn::model::face_train::{train_face, FaceTrainConfig};
use agile_learn::model::net::{init_face_params, init_params, AnchorNet, FaceConfig, NetConfig};
use agile_learn::model::train::TrainError;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use candle_core::Device;
use candle_nn::VarMap;
use std::collections::BTreeMap;

fn snapshot(vars: &VarMap) -> BTreeMap<String, Vec<f32>> {
    vars.data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| {
            let t = v
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            (k.clone(), t)
        })
        .collect()
}

/// `n` frames of training parts rendered from `seed`.
fn training_frames(seed: u64, n: usize) -> Vec<agile_learn::model::dataset::Sample> {
    let catalog = did127(DID127_SEED).unwrap();
    let parts: Vec<_> = catalog
        .iter()
        .filter(|c| c.split == Split::Train)
        .map(|c| &c.part)
        .collect();
    render_set(
        &agile_sim::scene::cell_renderer(),
        &parts,
        seed,
        n,
        2,
        &|| {},
    )
    .unwrap()
}

/// A small anchor network with a face head, initialised from `seed`: its configuration,
/// variables and candle network.
fn small_net_with_face_head(seed: u64) -> (NetConfig, VarMap, AnchorNet) {
    let dev = Device::Cpu;
    let net_cfg = NetConfig {
        face: Some(FaceConfig { widths: [4, 8, 8] }),
        ..Default::default()
    };
    let vars = VarMap::new();
    init_params(&net_cfg, &vars, seed, &dev).unwrap();
    let net = AnchorNet::new(
        net_cfg,
        candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &dev),
    )
    .unwrap();
    (net_cfg, vars, net)
}

/// `set` labelled the other way round.
fn with_faces_swapped(
    set: &[agile_learn::model::dataset::Sample],
) -> Vec<agile_learn::model::dataset::Sample> {
    set.iter()
        .map(|s| {
            let mut s = s.clone();
            s.class = match s.class {
                agile_shared::Face::Front => agile_shared::Face::Back,
                agile_shared::Face::Back => agile_shared::Face::Front,
            };
            s
        })
        .collect()
}

#[test]
fn face_training_lowers_its_loss_and_leaves_the_heatmaps_alone() {
    let dev = Device::Cpu;
    let set = training_frames(3, 40);
    // An anchor network without a face head, which then gains one.
    let mut net = NetConfig::default();
    let vars = VarMap::new();
    init_params(&net, &vars, 1, &dev).unwrap();
    net.face = Some(FaceConfig { widths: [4, 8, 8] });
    init_face_params(&net, &vars, 2, &dev).unwrap();
    let before = snapshot(&vars);
    let cfg = FaceTrainConfig {
        epochs: 12,
        batch: 8,
        lr: 1e-2,
        ..Default::default()
    };
    let reports = train_face(&cfg, net, &vars, &set, &set[..16], &mut |_| {}, &mut |_| {}).unwrap();
    assert_eq!(reports.len(), 12);
    let (first, last) = (reports[0].loss, reports[11].loss);
    assert!(last < first * 0.8, "loss {first:.3} → {last:.3}");
    assert!(reports[11].val_accuracy.is_some());
    let after = snapshot(&vars);
    let mut moved = 0;
    for (name, v) in &before {
        if name.starts_with("face") {
            moved += usize::from(after[name] != *v);
        } else {
            assert_eq!(after[name], *v, "{name} changed");
        }
    }
    assert_eq!(
        moved, 12,
        "every face parameter (5 convs + dense, weight and bias) trained"
    );

    // Without a face head there is nothing to train.
    let plain = NetConfig::default();
    let err = train_face(&cfg, plain, &vars, &set, &[], &mut |_| {}, &mut |_| {}).unwrap_err();
    assert!(matches!(err, TrainError::NoFaceHead), "{err}");
}

#[test]
fn few_shot_face_refit_fits_the_shots_and_is_undone_when_validation_gets_worse() {
    use agile_learn::fewshot::face_adapt::adapt_face;
    let set = training_frames(5, 24);
    let (_, vars, net) = small_net_with_face_head(3);
    let train: Vec<_> = set.iter().collect();
    // Validation shots labelled the other way round: fitting the training labels can only
    // make them worse, so the refit must be undone.
    let flipped = with_faces_swapped(&set);
    let before = snapshot(&vars);
    let r = adapt_face(
        &net,
        &vars,
        &train,
        &flipped.iter().collect::<Vec<_>>(),
        300,
        2e-2,
    )
    .unwrap()
    .unwrap();
    assert!(r.train_after > r.train_before, "{r:?}");
    assert!(!r.kept, "{r:?}");
    assert_eq!(
        snapshot(&vars),
        before,
        "the base layer is restored exactly"
    );

    // Validation that agrees with the training labels keeps the refit.
    let r = adapt_face(&net, &vars, &train, &train, 300, 2e-2)
        .unwrap()
        .unwrap();
    assert!(r.kept, "{r:?}");
    let after = snapshot(&vars);
    assert_ne!(after["face_fc.weight"], before["face_fc.weight"]);
    assert_eq!(
        after["face5.weight"], before["face5.weight"],
        "convolutions stay frozen"
    );

    // No steps, no refit.
    assert_eq!(adapt_face(&net, &vars, &train, &[], 0, 2e-2).unwrap(), None);
}

#[test]
fn few_shot_whole_face_head_training_is_undone_when_validation_gets_worse() {
    use agile_learn::fewshot::face_adapt::train_face_head;
    let set = training_frames(7, 24);
    let (net_cfg, vars, net) = small_net_with_face_head(4);
    let cfg = FaceTrainConfig {
        epochs: 10,
        batch: 8,
        lr: 1e-2,
        ..Default::default()
    };
    let shots: Vec<_> = set.iter().collect();
    // Validation labelled the other way round: learning the training labels can only make it
    // worse, so the base head must come back, bit for bit.
    let flipped = with_faces_swapped(&set);
    let before = snapshot(&vars);
    let r = train_face_head(&net, net_cfg, &vars, &cfg, &set, &shots, &flipped)
        .unwrap()
        .unwrap();
    assert_eq!(r.epochs, Some(10));
    assert_eq!(r.steps, 10 * 3, "24 samples in batches of 8, ten epochs");
    assert!(r.train_after > r.train_before, "{r:?}");
    assert!(!r.kept, "{r:?}");
    assert_eq!(snapshot(&vars), before, "the base head is restored exactly");

    // Validation that agrees with the training labels keeps what was learnt, convolutions too.
    let r = train_face_head(&net, net_cfg, &vars, &cfg, &set, &shots, &set)
        .unwrap()
        .unwrap();
    assert!(r.kept, "{r:?}");
    let after = snapshot(&vars);
    assert_ne!(after["face1.weight"], before["face1.weight"]);
    assert_eq!(
        after["e1.weight"], before["e1.weight"],
        "the backbone stays"
    );

    // No epochs, nothing.
    let none = FaceTrainConfig { epochs: 0, ..cfg };
    assert_eq!(
        train_face_head(&net, net_cfg, &vars, &none, &set, &shots, &set).unwrap(),
        None
    );
}

#[test]
fn few_shot_whole_face_head_training_moves_its_convolutions_and_only_when_asked() {
    use agile_learn::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
    use agile_learn::fewshot::shots;
    use agile_learn::model::file::read_model_with_manifest;
    use agile_learn::model::import::import;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (base_onnx, base) =
        read_model_with_manifest(&root.join("models/no-ring/no-ring-2.onnx")).unwrap();
    let camera = agile_sim::scene::cell_camera();
    let ring = agile_learn::fewshot::unseen::unseen_parts(
        &base,
        agile_learn::fewshot::unseen::PartKind::Family(agile_sim::workpiece::Family::Ring),
    )
    .unwrap()
    .remove(0);
    let dir = std::env::temp_dir().join(format!("agile-face-epochs-{}", std::process::id()));
    let labels = shots::write_simulated(&dir, &ring.part, 1, 3).unwrap();
    let shots = shots::import(&labels, &camera).unwrap();
    let dev = Device::Cpu;
    let weights = |onnx: &[u8]| snapshot(&import(onnx, &dev).unwrap().vars);
    let base_w = weights(&base_onnx);
    let mut settings = AdaptSettings {
        epochs: 1,
        variants: 3,
        rehearsal: 4,
        ..Default::default()
    };
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, &base).unwrap();
    let run = |s: &AdaptSettings| {
        let a = adapt(
            &base_onnx,
            &base,
            &shots,
            &rehearsal,
            "t",
            &camera,
            s,
            &mut |_, _, _| {},
        )
        .unwrap();
        (weights(&a.onnx), a.report.face.unwrap())
    };
    // The default refits the dense layer alone, on every training sample: the shot, its three
    // variants, the four rehearsal frames.
    let (refit, r) = run(&settings);
    assert_eq!(refit["face1.weight"], base_w["face1.weight"]);
    assert_eq!((r.epochs, r.samples), (None, 8), "{r:?}");
    settings.face_train_epochs = 1;
    settings.face_train_variants = 2;
    let (trained, r) = run(&settings);
    // The whole head sees the shot and its first two variants, and as many rehearsal frames.
    assert_eq!((r.epochs, r.samples), (Some(1), 6), "{r:?}");
    assert_ne!(trained["face1.weight"], base_w["face1.weight"]);
    assert_ne!(trained["face_fc.weight"], base_w["face_fc.weight"]);
    // The heatmap backbone stays frozen either way.
    assert_eq!(trained["e1.weight"], base_w["e1.weight"]);
    let _ = std::fs::remove_dir_all(&dir);
}
