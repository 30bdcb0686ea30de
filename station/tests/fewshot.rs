//! Few-shot adaptation from the command line: COCO shots checked entry by entry (every bad
//! entry named by image and field, nothing trained on), and a good set adapted into a new,
//! signed registry version whose lineage names the parent and every shot's hash.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_learn::fewshot::shots::{self, ShotsError};
use agile_shared::signing::sha256_hex;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::scene::cell_camera;
use agile_station::registry::Registry;
use common::models::station;
use common::{test_dir, write};
use std::path::{Path, PathBuf};

/// `n` rendered shots of a held-out part, labeled with the renderer's truth, as a COCO folder.
fn shot_folder(dir: &Path, n: usize) -> PathBuf {
    let part = did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.split == Split::HeldOut && p.hard.is_empty())
        .unwrap();
    shots::write_simulated(dir, &part.part, n, 3).unwrap()
}

fn edit(labels: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(labels).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(labels, serde_json::to_vec(&v).unwrap()).unwrap();
}

fn problems(labels: &Path) -> Vec<String> {
    match shots::import(labels, &cell_camera()) {
        Err(ShotsError::Invalid { problems, .. }) => problems,
        Err(e) => panic!("expected named problems, got {e}"),
        Ok(s) => panic!("{} shots accepted", s.len()),
    }
}

#[test]
fn bad_labels_are_each_named_by_image_and_field() {
    let dir = test_dir("fewshot-bad");
    let labels = shot_folder(&dir, 4);
    assert_eq!(shots::import(&labels, &cell_camera()).unwrap().len(), 4);

    edit(&labels, |v| {
        // shot-0: a label outside the image; shot-1: an unknown category; shot-2: a label
        // where the camera sees only table.
        v["annotations"][0]["keypoints"] = serde_json::json!([700.0, 20.0, 2]);
        v["categories"]
            .as_array_mut()
            .unwrap()
            .push(serde_json::json!({"id": 9, "name": "side"}));
        v["annotations"][1]["category_id"] = serde_json::json!(9);
        v["annotations"][2]["keypoints"] = serde_json::json!([5.0, 5.0, 2]);
    });
    std::fs::remove_file(dir.join("shot-3.depth.png")).unwrap();
    let p = problems(&labels);
    let has = |needle: &str| p.iter().any(|l| l.contains(needle));
    assert!(
        has("image shot-0.png: keypoints: (700, 20) is outside the 640×480 image"),
        "{p:#?}"
    );
    assert!(
        has("category 9: name `side` is neither `front` nor `back`"),
        "{p:#?}"
    );
    assert!(
        has("image shot-1.png: category_id: 9 is not a `front` or `back` category"),
        "{p:#?}"
    );
    assert!(
        has("image shot-2.png: keypoints:") && has("the camera does not see a part there"),
        "{p:#?}"
    );
    assert!(has("image shot-3.png: file_name: its depth"), "{p:#?}");
    assert_eq!(p.len(), 5, "{p:#?}");

    // No shots at all.
    let empty = dir.join("empty.json");
    write(
        &empty,
        r#"{"images": [], "annotations": [], "categories": []}"#,
    );
    assert!(matches!(
        shots::import(&empty, &cell_camera()),
        Err(ShotsError::Empty(_))
    ));
    // Not COCO.
    let junk = dir.join("junk.json");
    write(&junk, "[1, 2");
    assert!(matches!(
        shots::import(&junk, &cell_camera()),
        Err(ShotsError::Json { .. })
    ));
}

#[test]
fn adapt_writes_a_signed_version_with_lineage_and_nothing_on_failure() {
    let dir = test_dir("fewshot-adapt");
    let cfg = dir.join("station.toml");
    write(
        &cfg,
        &format!(
            "[registry]\ndir = \"{}\"\nkey_path = \"{}\"\n",
            dir.join("registry").display(),
            dir.join("keys/station.ed25519").display()
        ),
    );
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    assert!(station(&["registry", "add", base], &cfg).status.success());
    let labels = shot_folder(&dir.join("shots"), 5);
    let labels_s = labels.to_str().unwrap();

    let out = station(
        &[
            "adapt",
            "--base",
            "anchor-base-5",
            "--shots",
            labels_s,
            "--out",
            "part-a-1",
            "--epochs",
            "3",
        ],
        &cfg,
    );
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("on 5 shots (4 trained on, 1 held for validation"),
        "{text}"
    );

    let reg = Registry::open(&dir.join("registry")).unwrap();
    let e = reg.get("part-a-1").unwrap(); // its signature verifies
    assert_eq!(e.manifest.parent_version.as_deref(), Some("anchor-base-5"));
    let lineage = e.manifest.lineage.as_ref().expect("lineage");
    assert_eq!(lineage.shots.len(), 5);
    for s in &lineage.shots {
        let color = std::fs::read(dir.join("shots").join(&s.file)).unwrap();
        assert_eq!(s.sha256, sha256_hex(&color), "{}", s.file);
    }
    assert_eq!(lineage.settings["epochs"], 3);
    // The adapted model reads back and runs.
    let model = e.read_model().unwrap();
    let imported = agile_learn::model::import::import(&model, &candle_core::Device::Cpu).unwrap();
    assert_eq!(imported.version.as_deref(), Some("part-a-1"));

    // The same name again is refused; so is a bad shot set — and nothing new appears.
    let again = station(
        &[
            "adapt",
            "--base",
            "anchor-base-5",
            "--shots",
            labels_s,
            "--out",
            "part-a-1",
        ],
        &cfg,
    );
    assert!(!again.status.success());
    edit(&labels, |v| {
        v["annotations"][0]["keypoints"] = serde_json::json!([-3.0, 9.0, 2])
    });
    let bad = station(
        &[
            "adapt",
            "--base",
            "anchor-base-5",
            "--shots",
            labels_s,
            "--out",
            "part-a-2",
        ],
        &cfg,
    );
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("image shot-0.png: keypoints"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let names: Vec<String> = std::fs::read_dir(reg.dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut names = names;
    names.sort();
    assert_eq!(names, ["anchor-base-5", "part-a-1"], "nothing half-written");
}
