//! The shots importer's "can the camera see a part there" check: labeled frames of the
//! catalog's thinnest held-out parts (0.8–1.8 mm sheet metal) are accepted, the same label
//! moved onto bare table is refused.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::fewshot::shots;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::scene::cell_camera;

#[test]
fn thin_sheet_parts_are_seen_and_bare_table_is_not() {
    let thin: Vec<_> = did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .filter(|p| p.split == Split::HeldOut && p.part.thickness_m() < 0.002)
        .take(2)
        .collect();
    assert!(!thin.is_empty(), "the catalog holds thin held-out parts");
    for p in &thin {
        let dir = std::env::temp_dir().join(format!(
            "agile-shots-thin-{}-{}",
            std::process::id(),
            p.index
        ));
        let _ = std::fs::remove_dir_all(&dir);
        // The seed the few-shot benchmark used when did-089 (1.7 mm) was refused by a 3 mm check.
        let labels = shots::write_simulated(&dir, &p.part, 6, 1 ^ ((p.index as u64) << 8)).unwrap();
        let got = shots::import(&labels, &cell_camera()).unwrap_or_else(|e| {
            panic!(
                "{} ({:.1} mm): {e}",
                p.part.name(),
                p.part.thickness_m() * 1e3
            )
        });
        assert_eq!(got.len(), 6);

        // The first label moved to the image corner farthest from the part.
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&labels).unwrap()).unwrap();
        let kp = &mut v["annotations"][0]["keypoints"];
        let (x, y) = (kp[0].as_f64().unwrap(), kp[1].as_f64().unwrap());
        kp[0] = serde_json::json!(if x > 320.0 { 20.0 } else { 619.0 });
        kp[1] = serde_json::json!(if y > 240.0 { 20.0 } else { 459.0 });
        std::fs::write(&labels, serde_json::to_vec(&v).unwrap()).unwrap();
        let e = shots::import(&labels, &cell_camera())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("image shot-0.png: keypoints") && e.contains("does not see a part"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn mutated_labels_files_are_refused_with_a_typed_error_never_a_panic() {
    use agile_shared::mutate::Mutator;
    let dir = std::env::temp_dir().join(format!("agile-coco-bent-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut coco = shots::Coco::with_face_categories(vec![shots::CocoImage {
        id: 1,
        file_name: "shot-0.png".into(),
        width: 640,
        height: 480,
    }]);
    coco.push_anchor(1, agile_shared::Face::Front, [320.0, 240.0]);
    let seed = serde_json::to_vec(&coco).unwrap();
    let labels = dir.join("labels.json");
    let camera = cell_camera();
    let mut m = Mutator::new(1616);
    let mut parsed_far = 0;
    for _ in 0..100_000 {
        std::fs::write(&labels, m.mutate(&seed)).unwrap();
        // No image exists beside the file: nothing bent can import.
        let e = shots::import(&labels, &camera).unwrap_err();
        parsed_far += usize::from(!matches!(e, shots::ShotsError::Json { .. }));
    }
    // Some bent files parse and are refused further on (a category, an id, the image).
    assert!(parsed_far > 100, "{parsed_far} got past the JSON");
    std::fs::remove_dir_all(&dir).unwrap();
}
