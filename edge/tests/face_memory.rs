//! The shots' face memory in the perception stage: a model carrying one has its Front/Back
//! decided by it (and re-measured for that face), `perception.face_memory = false` leaves the
//! decision to the model, and a model whose memory is unreadable is refused.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::perception::{AnchorModel, ModelError, Perception, SessionSettings};
use agile_shared::config::PerceptionConfig;
use agile_shared::Face;
use agile_sim::render::{Frame, Look};
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use agile_sim::workpiece::Workpiece;
use agile_vision::face_memory::{describe_at, FaceMemory, Remembered, METADATA_KEY};
use agile_vision::onnx_proto::{decode, encode, StringStringEntryProto};
use rand::SeedableRng;
use std::path::Path;

/// A ring (DID-127-sim's first), a family the no-ring base never saw.
fn ring() -> Workpiece {
    agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.part.def.family == agile_sim::workpiece::Family::Ring)
        .unwrap()
        .part
}

/// `n` fully visible frames of `part` from `seed`.
fn frames(part: &Workpiece, n: usize, seed: u64) -> Vec<Frame> {
    let renderer = cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let pose = random_pose(&mut rng, None);
        let look = Look::randomized(&mut rng);
        let f = renderer.render(part, &pose, &look, &mut rng);
        if f.truth.fully_visible {
            out.push(f);
        }
    }
    out
}

/// The memory of `shots`, each remembered with the face `label` gives it; every shot's part is
/// segmented at its label (a depth speck in a ring's hole, where a Front label lies, once
/// seeded the segmentation and lost a shot; specks are passed over since).
fn memory_of(shots: &[Frame], label: impl Fn(Face) -> Face) -> FaceMemory {
    let cam = cell_camera();
    FaceMemory::new(
        shots
            .iter()
            .enumerate()
            .map(|(i, f)| Remembered {
                face: label(f.truth.face),
                descriptor: describe_at(&f.color.data, &f.depth.data, &cam, f.truth.anchor_px)
                    .unwrap_or_else(|| panic!("shot {i}: no part segmented at its label")),
            })
            .collect(),
    )
}

/// The no-ring base with `value` under the memory's metadata key.
fn base_with(value: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/no-ring/no-ring-2.onnx");
    let mut model = decode(&std::fs::read(path).unwrap()).unwrap();
    model.metadata_props.push(StringStringEntryProto {
        key: METADATA_KEY.into(),
        value: value.into(),
    });
    encode(&model)
}

/// The stage on `onnx` with the default settings, the memory used or not.
fn stage(onnx: &[u8], use_memory: bool) -> Perception {
    let model = AnchorModel::from_bytes(onnx, SessionSettings::default()).unwrap();
    Perception::configured(model, cell_camera(), &PerceptionConfig::default())
        .with_face_memory(use_memory)
}

/// Of `frames`, how many `stage` detects, and of those how many with the true face.
fn faces_right(stage: &mut Perception, frames: &[Frame]) -> (usize, usize) {
    let (mut seen, mut right) = (0, 0);
    for f in frames {
        let out = stage.perceive(&f.color.data, &f.depth.data).unwrap();
        if let Some(d) = out.detection {
            seen += 1;
            right += usize::from(d.class == f.truth.face);
            // The detection's face is the memory's whenever it read one.
            if let Some(m) = out.memory_face {
                assert_eq!(d.class, m);
            }
        }
    }
    (seen, right)
}

#[test]
fn a_carried_memory_decides_the_face_and_the_switch_gives_it_back_to_the_model() {
    let part = ring();
    let shots = frames(&part, 10, 11);
    let truthful = memory_of(&shots, |f| f);
    assert!(
        truthful.shots.len() >= 8,
        "{} of 10 shots described",
        truthful.shots.len()
    );
    assert!(truthful.knows_both_faces(), "ten shots show both faces");
    let unseen = frames(&part, 20, 12);

    let mut alone = stage(&base_with(&truthful.to_json()), false);
    let (seen_alone, right_alone) = faces_right(&mut alone, &unseen);
    let mut with = stage(&base_with(&truthful.to_json()), true);
    let (seen, right) = faces_right(&mut with, &unseen);
    assert_eq!(seen, unseen.len(), "every frame has its part detected");
    assert_eq!(seen_alone, unseen.len());
    // The base never saw a ring: its face head guesses; the shots' memory reads them.
    assert!(right >= 18, "with the memory {right}/{seen} faces right");
    assert!(
        right > right_alone,
        "memory {right}/{seen} against the model alone {right_alone}/{seen}"
    );

    // A memory with every label the other way round: the stage follows it, so it decides.
    let swapped = memory_of(&shots, Face::flipped);
    let mut liar = stage(&base_with(&swapped.to_json()), true);
    let (seen, right) = faces_right(&mut liar, &unseen);
    assert!(right <= 2, "{right}/{seen} right after a swapped memory");
}

#[test]
fn a_memory_of_one_face_decides_nothing() {
    let part = ring();
    let fronts: Vec<Frame> = frames(&part, 12, 13)
        .into_iter()
        .filter(|f| f.truth.face == Face::Front)
        .collect();
    assert!(!fronts.is_empty());
    let memory = memory_of(&fronts, |f| f);
    let mut s = stage(&base_with(&memory.to_json()), true);
    for f in frames(&part, 4, 14) {
        let out = s.perceive(&f.color.data, &f.depth.data).unwrap();
        assert_eq!(out.memory_face, None);
        if let Some(d) = out.detection {
            assert_eq!(d.class, out.raw.class);
        }
    }
}

#[test]
fn a_model_whose_memory_is_unreadable_is_refused_with_the_key_named() {
    let err = AnchorModel::from_bytes(&base_with("{\"shots\": 3}"), SessionSettings::default())
        .err()
        .expect("refused");
    assert!(matches!(err, ModelError::FaceMemory(_)), "{err}");
    assert!(err.to_string().contains(METADATA_KEY), "{err}");
}
