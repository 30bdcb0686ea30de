//! Face-head training: it learns, and it touches nothing but the face head.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::model::dataset::render_set;
use agile_learn::model::face_train::{train_face, FaceTrainConfig};
use agile_learn::model::net::{init_face_params, init_params, FaceConfig, NetConfig};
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
    use agile_learn::model::net::AnchorNet;
    let dev = Device::Cpu;
    let set = training_frames(5, 24);
    let net_cfg = NetConfig {
        face: Some(FaceConfig { widths: [4, 8, 8] }),
        ..Default::default()
    };
    let vars = VarMap::new();
    init_params(&net_cfg, &vars, 3, &dev).unwrap();
    let net = AnchorNet::new(
        net_cfg,
        candle_nn::VarBuilder::from_varmap(&vars, candle_core::DType::F32, &dev),
    )
    .unwrap();
    let train: Vec<_> = set.iter().collect();
    // Validation shots labelled the other way round: fitting the training labels can only
    // make them worse, so the refit must be undone.
    let flipped: Vec<_> = set
        .iter()
        .map(|s| {
            let mut s = s.clone();
            s.class = match s.class {
                agile_shared::Face::Front => agile_shared::Face::Back,
                agile_shared::Face::Back => agile_shared::Face::Front,
            };
            s
        })
        .collect();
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
