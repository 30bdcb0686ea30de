//! `agile-edge adapt` (feature `adapt`): five labeled shots of a held-out part become a model
//! beside the base one whose manifest names its parent and every shot, which the edge's own
//! perception loads and runs; bad inputs are refused with nothing written.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::fewshot::shots;
use agile_shared::manifest::ModelManifest;
use agile_shared::signing::sha256_hex;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_vision::CheckAnchorContract;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn edge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agile-edge"))
        .args(args)
        .output()
        .unwrap()
}

/// `agile-edge adapt --base B --shots L --out O` with `extra` flags.
fn adapt(base: &Path, labels: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "adapt",
        "--base",
        base.to_str().unwrap(),
        "--shots",
        labels.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    edge(&args)
}

fn base() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx")
}

fn work(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("agile-edge-adapt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `n` rendered shots of the first easy held-out part, labeled with the renderer's truth.
fn shot_folder(dir: &Path, n: usize, seed: u64) -> PathBuf {
    let part = did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.split == Split::HeldOut && p.hard.is_empty())
        .unwrap();
    shots::write_simulated(dir, &part.part, n, seed).unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn adapt_on_the_edge_writes_a_model_with_lineage_that_its_perception_runs() {
    let dir = work("good");
    let labels = shot_folder(&dir.join("shots"), 5, 5);
    let held_out = shot_folder(&dir.join("held-out"), 3, 77);
    let out = dir.join("part-x.onnx");
    let o = adapt(
        &base(),
        &labels,
        &out,
        &[
            "--epochs",
            "3",
            "--rehearsal",
            "8",
            "--held-out",
            held_out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("held-out frames (3)"), "{}", text(&o));
    assert!(text(&o).contains("on 5 shots"), "{}", text(&o));

    let model = std::fs::read(&out).unwrap();
    let m: ModelManifest =
        serde_json::from_slice(&std::fs::read(dir.join("part-x.json")).unwrap()).unwrap();
    let parent: ModelManifest =
        serde_json::from_slice(&std::fs::read(base().with_extension("json")).unwrap()).unwrap();
    assert_eq!(m.version, "part-x");
    assert_eq!(m.parent_version.as_deref(), Some(parent.version.as_str()));
    assert_eq!(m.sha256, sha256_hex(&model));
    let lineage = m.lineage.as_ref().expect("lineage");
    assert_eq!(lineage.shots.len(), 5);
    let first = std::fs::read(dir.join("shots/shot-0.png")).unwrap();
    assert!(lineage.shots.iter().any(|s| s.sha256 == sha256_hex(&first)));
    assert_eq!(lineage.settings["epochs"], 3);
    assert_eq!(m.metrics["heldout_frames"], 3.0);
    for k in [
        "heldout_median_px",
        "base_heldout_median_px",
        "heldout_class_accuracy",
    ] {
        assert!(
            m.metrics[k].is_finite() && m.metrics[k] >= 0.0,
            "{k}: {:?}",
            m.metrics
        );
    }
    assert!(m.check_anchor_contract().is_ok());
    // Valid ONNX to the reference checker (full check: duplicate metadata keys fail it).
    let check = Command::new(env!("AGILE_VENV_PYTHON"))
        .args([
            "-c",
            "import onnx, sys; m = onnx.load(sys.argv[1]); onnx.checker.check_model(m, full_check=True); \
             print(sorted(p.key for p in m.metadata_props))",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(check.status.success(), "onnx.checker: {}", text(&check));
    assert!(
        String::from_utf8_lossy(&check.stdout).contains("['agile.net', 'agile.version']"),
        "{}",
        text(&check)
    );

    // The edge's own perception (ONNX Runtime) loads and runs the adapted model.
    let o = edge(&[
        "perceive",
        "--model",
        out.to_str().unwrap(),
        "--color",
        dir.join("shots/shot-0.png").to_str().unwrap(),
        "--depth",
        dir.join("shots/shot-0.depth.png").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let conf = v["raw"]["confidence"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&conf), "{v}");

    // The same name twice is refused; the first model is left as it was.
    let o = adapt(&base(), &labels, &out, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("already exists"), "{}", text(&o));
    assert_eq!(std::fs::read(&out).unwrap(), model);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn adapt_on_the_edge_refuses_bad_inputs_and_writes_nothing() {
    let dir = work("bad");
    let labels = shot_folder(&dir.join("shots"), 2, 5);
    let out = dir.join("bad.onnx");
    let run = |base: &Path, labels: &Path| {
        adapt(base, labels, &out, &["--epochs", "1", "--rehearsal", "0"])
    };
    let nothing_written = || {
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("bad."))
            .collect();
        assert!(names.is_empty(), "left behind: {names:?}");
    };

    // A base model whose manifest belongs to another file.
    let other = dir.join("other.onnx");
    std::fs::write(&other, b"not the base model").unwrap();
    std::fs::copy(base().with_extension("json"), dir.join("other.json")).unwrap();
    let o = run(&other, &labels);
    assert!(!o.status.success());
    assert!(text(&o).contains("do not belong together"), "{}", text(&o));
    nothing_written();

    // A label outside the image, named by image and field.
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&labels).unwrap()).unwrap();
    v["annotations"][1]["keypoints"][0] = serde_json::json!(700.0);
    let edited = dir.join("shots/edited.json");
    std::fs::write(&edited, serde_json::to_vec(&v).unwrap()).unwrap();
    let o = run(&base(), &edited);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("shot-1.png") && t.contains("keypoints"), "{t}");
    nothing_written();

    // A layer the network does not have.
    let o = adapt(
        &base(),
        &labels,
        &out,
        &["--rehearsal", "0", "--train-layers", "h1,fc9"],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains("layer `fc9` is not in the network"),
        "{}",
        text(&o)
    );
    nothing_written();

    // Zero shots.
    v["annotations"] = serde_json::json!([]);
    v["images"] = serde_json::json!([]);
    std::fs::write(&edited, serde_json::to_vec(&v).unwrap()).unwrap();
    let o = run(&base(), &edited);
    assert!(!o.status.success());
    assert!(text(&o).contains("no labeled shots"), "{}", text(&o));
    nothing_written();
    std::fs::remove_dir_all(&dir).unwrap();
}
