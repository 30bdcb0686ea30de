//! Few-shot adaptation's face memory: built from the shots as the edge segments them, weighed
//! against the base model on the shots, and written into the adapted model only when it wins.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
use agile_learn::fewshot::shots;
use agile_learn::fewshot::unseen::{unseen_parts, PartKind};
use agile_learn::model::file::read_model_with_manifest;
use agile_shared::Face;
use agile_vision::face_memory::{FaceMemory, METADATA_KEY};
use agile_vision::onnx_proto::decode;

/// The face memory an ONNX model carries, if any.
fn carried(onnx: &[u8]) -> Option<FaceMemory> {
    decode(onnx)
        .unwrap()
        .metadata_props
        .iter()
        .find(|p| p.key == METADATA_KEY)
        .map(|p| FaceMemory::from_json(&p.value).unwrap())
}

/// Quick settings: one epoch on two variants a shot, four rehearsal frames.
fn quick() -> AdaptSettings {
    AdaptSettings {
        epochs: 1,
        variants: 2,
        rehearsal: 4,
        ..Default::default()
    }
}

/// `base_onnx` adapted on `shots` with `settings`.
fn adapted(
    base_onnx: &[u8],
    base: &agile_shared::manifest::ModelManifest,
    shots: &[shots::Shot],
    settings: &AdaptSettings,
) -> agile_learn::fewshot::adapt::Adapted {
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, base).unwrap();
    adapt(
        base_onnx,
        base,
        shots,
        &rehearsal,
        "t",
        &agile_sim::scene::cell_camera(),
        settings,
        &mut |_, _, _| {},
    )
    .unwrap()
}

#[test]
fn shots_of_a_new_family_leave_their_memory_in_the_model_and_only_when_asked() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (base_onnx, base) =
        read_model_with_manifest(&root.join("models/no-ring/no-ring-2.onnx")).unwrap();
    let camera = agile_sim::scene::cell_camera();
    // A ring: the no-ring base reads its faces little better than chance.
    let ring = unseen_parts(&base, PartKind::Family(agile_sim::workpiece::Family::Ring))
        .unwrap()
        .remove(0);
    let dir = std::env::temp_dir().join(format!("agile-face-memory-{}", std::process::id()));
    let labels = shots::write_simulated(&dir, &ring.part, 10, 21).unwrap();
    let shots = shots::import(&labels, &camera).unwrap();
    let fronts = shots.iter().filter(|s| s.class == Face::Front).count();
    assert!(
        fronts > 0 && fronts < shots.len(),
        "both faces among the shots"
    );
    let settings = quick();
    let a = adapted(&base_onnx, &base, &shots, &settings);
    let r = a.report.face_memory.clone().expect("built by default");
    assert_eq!(r.described, shots.len(), "every shot's part segmented");
    assert_eq!(r.front, fronts);
    assert!(r.compared >= shots.len() - 1);
    assert!(r.memory_right > r.model_right, "{r:?}");
    assert!(r.kept);
    let memory = carried(&a.onnx).expect("the kept memory is in the model");
    assert_eq!(memory.shots.len(), shots.len());
    assert!(memory
        .shots
        .iter()
        .zip(&shots)
        .all(|(m, s)| m.face == s.class));
    assert_eq!(a.manifest.metrics.get("face_memory_kept"), Some(&1.0));
    assert!(a.report.summary("b", "t").contains("face memory: 10 shots"));

    // Asked not to, adaptation builds none and the model carries none.
    let off = adapted(
        &base_onnx,
        &base,
        &shots,
        &AdaptSettings {
            face_memory: false,
            ..settings.clone()
        },
    );
    assert!(off.report.face_memory.is_none());
    assert!(carried(&off.onnx).is_none());
    assert!(!off.manifest.metrics.contains_key("face_memory_kept"));

    // One shot shows one face: nothing to weigh, nothing kept.
    let one = adapted(&base_onnx, &base, &shots[..1], &settings);
    let r1 = one.report.face_memory.unwrap();
    assert_eq!((r1.described, r1.compared, r1.kept), (1, 0, false));
    assert!(carried(&one.onnx).is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shots_the_base_already_reads_keep_no_memory() {
    // A held-out part of the shipped base, whose faces it reads on every shot: the memory
    // cannot do better, and a tie keeps the model.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (base_onnx, base) =
        read_model_with_manifest(&root.join("models/anchor-base.onnx")).unwrap();
    let camera = agile_sim::scene::cell_camera();
    let part = unseen_parts(&base, PartKind::Easy).unwrap().remove(0);
    let dir = std::env::temp_dir().join(format!("agile-face-memory-b-{}", std::process::id()));
    let labels = shots::write_simulated(&dir, &part.part, 5, 5005).unwrap();
    let shots = shots::import(&labels, &camera).unwrap();
    let a = adapted(&base_onnx, &base, &shots, &quick());
    let r = a.report.face_memory.unwrap();
    assert!(r.compared >= 3, "both faces among the shots: {r:?}");
    assert_eq!(r.model_right, r.compared, "{r:?}");
    assert!(!r.kept);
    assert!(carried(&a.onnx).is_none());
    assert_eq!(a.manifest.metrics.get("face_memory_kept"), Some(&0.0));
    let _ = std::fs::remove_dir_all(&dir);
}
