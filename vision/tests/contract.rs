//! The anchor contract a manifest must declare: one input, the heatmaps, optionally the face
//! head's logits.

use agile_shared::manifest::{DType, ModelManifest, Normalization, TensorSpec};
use agile_vision::contract::{anchor_contract, face_contract, CheckAnchorContract};
use std::collections::BTreeMap;

fn with_outputs(outputs: Vec<TensorSpec>) -> ModelManifest {
    ModelManifest {
        version: "anchor-base-2".into(),
        parent_version: None,
        sha256: "ab".repeat(32),
        inputs: vec![anchor_contract().0],
        outputs,
        normalization: Normalization {
            channels: vec!["r".into(), "g".into(), "b".into(), "height".into()],
            scale: vec![255.0, 255.0, 255.0, 0.01],
            mean: vec![0.5, 0.5, 0.5, 0.0],
            std: vec![0.25, 0.25, 0.25, 1.0],
        },
        created_unix_s: 0,
        training_seed: None,
        training_parts: None,
        metrics: BTreeMap::new(),
        lineage: None,
    }
}

#[test]
fn the_heatmaps_alone_or_with_the_face_logits_meet_the_contract() {
    let maps = anchor_contract().1;
    assert_eq!(
        with_outputs(vec![maps.clone()]).check_anchor_contract(),
        Ok(())
    );
    assert_eq!(
        with_outputs(vec![maps, face_contract()]).check_anchor_contract(),
        Ok(())
    );
}

#[test]
fn a_wrong_or_extra_output_is_named() {
    let maps = anchor_contract().1;
    let mut three = face_contract();
    three.shape = vec![-1, 3];
    let err = with_outputs(vec![maps.clone(), three])
        .check_anchor_contract()
        .unwrap_err();
    assert!(err.contains("second output `face_logits` [-1, 3]"), "{err}");
    let err = with_outputs(vec![face_contract(), maps.clone()])
        .check_anchor_contract()
        .unwrap_err();
    assert!(err.contains("output `face_logits`"), "{err}");
    let err = with_outputs(vec![maps.clone(), face_contract(), maps])
        .check_anchor_contract()
        .unwrap_err();
    assert!(err.contains("3 outputs declared"), "{err}");
    let err = with_outputs(vec![]).check_anchor_contract().unwrap_err();
    assert!(err.contains("0 outputs declared"), "{err}");
    let mut m = with_outputs(vec![anchor_contract().1]);
    m.inputs[0].dtype = DType::F32;
    m.inputs[0].shape = vec![-1, 3, 120, 160];
    let err = m.check_anchor_contract().unwrap_err();
    assert!(err.contains("input `rgbd` [-1, 3, 120, 160]"), "{err}");
}

#[test]
fn a_manifest_without_training_parts_reads_and_writes_as_before() {
    // The shipped manifests predate the field: they must read, and write back byte-identical
    // (their signatures are over these bytes' fields).
    let m = with_outputs(vec![anchor_contract().1]);
    let text = serde_json::to_string(&m).unwrap();
    assert!(!text.contains("training_parts"), "{text}");
    let back: ModelManifest = serde_json::from_str(&text).unwrap();
    assert_eq!(back, m);
    let mut excluded = m.clone();
    excluded.training_parts = Some(agile_shared::manifest::TrainingParts {
        excluded_families: vec!["ring".into()],
        extra_catalogs: 0,
    });
    let text = serde_json::to_string(&excluded).unwrap();
    assert!(
        text.contains(r#""training_parts":{"excluded_families":["ring"],"extra_catalogs":0}"#),
        "{text}"
    );
    assert_eq!(
        serde_json::from_str::<ModelManifest>(&text).unwrap(),
        excluded
    );
}
