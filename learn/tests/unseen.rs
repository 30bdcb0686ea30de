//! Which parts are new to a base: the held-out split, and a family its manifest excludes —
//! and rehearsal never shows the model that family.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::fewshot::unseen::{
    excluded_families, seen_parts, unseen_parts, BadKind, PartKind, UnseenError,
};
use agile_shared::manifest::{ModelManifest, TrainingParts};
use agile_sim::catalog::Split;
use agile_sim::workpiece::Family;
use std::path::Path;

fn shipped_manifest() -> ModelManifest {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.json");
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn without(families: &[&str]) -> ModelManifest {
    let mut m = shipped_manifest();
    m.version = "no-ring-test".into();
    m.training_parts = Some(TrainingParts {
        excluded_families: families.iter().map(|f| f.to_string()).collect(),
        extra_catalogs: 0,
    });
    m
}

#[test]
fn an_excluded_family_is_unseen_in_both_splits_and_absent_from_rehearsal() {
    let base = without(&["ring"]);
    assert_eq!(excluded_families(&base).unwrap(), vec![Family::Ring]);
    let rings = unseen_parts(&base, PartKind::Family(Family::Ring)).unwrap();
    // DID-127-sim has 7 rings, every one of them in the training split.
    assert_eq!(rings.len(), 7);
    assert!(rings.iter().all(|p| p.part.def.family == Family::Ring));
    assert!(rings.iter().all(|p| p.split == Split::Train));
    let seen = seen_parts(&base).unwrap();
    assert_eq!(seen.len(), 102 - 7);
    assert!(seen.iter().all(|p| p.def.family != Family::Ring));
    // The shipped base saw every training part, rings included.
    let all = seen_parts(&shipped_manifest()).unwrap();
    assert_eq!(all.len(), 102);
    assert!(all.iter().any(|p| p.def.family == Family::Ring));
}

#[test]
fn a_family_the_base_trained_on_is_not_offered_as_new() {
    let err = unseen_parts(&shipped_manifest(), PartKind::Family(Family::Ring)).unwrap_err();
    assert!(matches!(
        err,
        UnseenError::NotExcluded { family: "ring", .. }
    ));
    assert!(err.to_string().contains("--exclude-family ring"), "{err}");
}

#[test]
fn held_out_kinds_split_easy_from_hard() {
    let base = shipped_manifest();
    let easy = unseen_parts(&base, PartKind::Easy).unwrap();
    let hard = unseen_parts(&base, PartKind::Hard).unwrap();
    let any = unseen_parts(&base, PartKind::Any).unwrap();
    assert_eq!((easy.len(), hard.len(), any.len()), (15, 10, 25));
    assert!(easy
        .iter()
        .all(|p| !p.is_hard() && p.split == Split::HeldOut));
    assert!(hard
        .iter()
        .all(|p| p.is_hard() && p.split == Split::HeldOut));
    assert_eq!(easy[0].part.name(), "did-004");
}

#[test]
fn kinds_parse_and_bad_ones_say_what_is_expected() {
    assert_eq!("hard".parse::<PartKind>(), Ok(PartKind::Hard));
    assert_eq!(
        "family:phone_case".parse::<PartKind>(),
        Ok(PartKind::Family(Family::PhoneCase))
    );
    let err = "rings".parse::<PartKind>().unwrap_err();
    assert!(matches!(err, BadKind::Unknown(_)));
    assert!(err.to_string().contains("family:NAME"), "{err}");
    let err = "family:donut".parse::<PartKind>().unwrap_err();
    assert!(err.to_string().contains("`donut`"), "{err}");
}

#[test]
fn a_manifest_excluding_an_unknown_family_is_refused_by_name() {
    let err = excluded_families(&without(&["ring", "donut"])).unwrap_err();
    assert!(matches!(err, UnseenError::UnknownExcluded { .. }));
    let text = err.to_string();
    assert!(
        text.contains("no-ring-test") && text.contains("donut"),
        "{text}"
    );
    let text = format!("{:?}", std::error::Error::source(&err));
    assert!(text.contains("donut"), "{text}");
}

#[test]
fn the_shipped_bases_without_rings_say_so_and_belong_to_their_manifests() {
    use agile_learn::model::file::{read_model_with_manifest, ModelFileError};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/no-ring");
    for name in ["no-ring-1", "no-ring-2"] {
        let (_, manifest) = read_model_with_manifest(&dir.join(format!("{name}.onnx"))).unwrap();
        assert_eq!(manifest.version, name);
        assert_eq!(excluded_families(&manifest).unwrap(), vec![Family::Ring]);
        assert_eq!(
            unseen_parts(&manifest, PartKind::Family(Family::Ring))
                .unwrap()
                .len(),
            7
        );
    }
    // A model beside another model's manifest is refused, naming both files.
    let tmp = std::env::temp_dir().join(format!("agile-mismatch-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    std::fs::copy(dir.join("no-ring-1.onnx"), tmp.join("m.onnx")).unwrap();
    std::fs::copy(dir.join("no-ring-2.json"), tmp.join("m.json")).unwrap();
    let err = read_model_with_manifest(&tmp.join("m.onnx")).unwrap_err();
    assert!(matches!(err, ModelFileError::Mismatch { .. }));
    assert!(err.to_string().contains("do not belong together"), "{err}");
    std::fs::remove_file(tmp.join("m.json")).unwrap();
    let err = read_model_with_manifest(&tmp.join("m.onnx")).unwrap_err();
    assert!(matches!(err, ModelFileError::Read { .. }));
    assert!(err.to_string().contains("m.json"), "{err}");
    let _ = std::fs::remove_dir_all(&tmp);
}
