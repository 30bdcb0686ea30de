//! The labeling page: driven in headless Debian Chromium (selenium + chromedriver, from the
//! project venv) by clicks and keys on a captured-shots folder, it writes COCO keypoints that
//! the few-shot importer reads back with the clicked faces and anchors; its API refuses bad
//! labels and serves nothing but the folder's images; a folder reopens where labeling stopped.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_learn::fewshot::shots::{self, Coco};
use agile_shared::Face;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::scene::cell_camera;
use agile_station::label::server::route;
use agile_station::label::{Label, LabelSet, LABELS_FILE, UNLABELED_FILE};
use common::{test_dir, Proc};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A folder as `capture` leaves it — `n` rendered frames of a held-out part and
/// `unlabeled.json` — and the renderer's truth for each, in page order.
fn captured(dir: &Path, n: usize) -> Vec<(String, Face, [f64; 2])> {
    let part = did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.split == Split::HeldOut && p.hard.is_empty())
        .unwrap();
    let labels = shots::write_simulated(dir, &part.part, n, 15).unwrap();
    let truth = shots::import(&labels, &cell_camera()).unwrap();
    let mut coco: Coco = serde_json::from_slice(&std::fs::read(&labels).unwrap()).unwrap();
    coco.annotations.clear();
    std::fs::write(dir.join(UNLABELED_FILE), serde_json::to_vec(&coco).unwrap()).unwrap();
    std::fs::remove_file(&labels).unwrap();
    truth
        .iter()
        .map(|s| (s.record().file, s.class, s.record().anchor_px))
        .collect()
}

fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx")
}

fn station_label(dir: &Path) -> (Proc, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["label", dir.to_str().unwrap(), "--port", "0", "--model"])
        .arg(model())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();
    (Proc(child), url)
}

#[test]
fn clicks_and_keys_in_headless_chromium_write_coco_that_adapt_imports() {
    for bin in ["/usr/bin/chromium", "/usr/bin/chromedriver"] {
        assert!(
            Path::new(bin).exists(),
            "{bin} missing: run scripts/setup-chromium.sh (make test does)"
        );
    }
    let dir = test_dir("label-page");
    let truth = captured(&dir, 3);
    // Both faces, so the page's toggle is exercised (fixed by the render seed).
    assert!(
        truth.iter().any(|t| t.1 == Face::Front) && truth.iter().any(|t| t.1 == Face::Back),
        "{truth:?}"
    );
    let truth_json: Vec<_> = truth
        .iter()
        .map(|(file, face, px)| serde_json::json!({"file": file, "face": face, "anchor_px": px}))
        .collect();
    let truth_path = dir.join("truth.json");
    std::fs::write(&truth_path, serde_json::to_vec(&truth_json).unwrap()).unwrap();
    let (_server, url) = station_label(&dir);

    // AGILE_LABEL_SCREENSHOT keeps the page's last screenshot somewhere to look at.
    let screenshot = std::env::var_os("AGILE_LABEL_SCREENSHOT")
        .map_or_else(|| dir.join("page.png"), PathBuf::from);
    let out = Command::new(env!("AGILE_VENV_PYTHON"))
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/browser/label_page.py"
        ))
        .args([
            &url,
            truth_path.to_str().unwrap(),
            screenshot.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "browser script: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::metadata(&screenshot).unwrap().len() > 10_000);

    // What the page wrote is what `adapt` reads: every shot, with the clicked face and anchor.
    let got = shots::import(&dir.join(LABELS_FILE), &cell_camera()).unwrap();
    assert_eq!(got.len(), truth.len());
    for (g, (file, face, px)) in got.iter().zip(&truth) {
        let r = g.record();
        assert_eq!(&r.file, file);
        assert_eq!(g.class, *face, "{file}");
        let err = ((r.anchor_px[0] - px[0]).powi(2) + (r.anchor_px[1] - px[1]).powi(2)).sqrt();
        assert!(
            err <= 1.0,
            "{file}: clicked {:?}, truth {px:?}",
            r.anchor_px
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_api_refuses_bad_labels_and_serves_only_the_folders_images() {
    let dir = test_dir("label-api");
    let truth = captured(&dir, 2);
    let mut set = LabelSet::open(&dir, cell_camera()).unwrap();
    assert_eq!(set.entries().len(), 2);
    assert_eq!(set.labeled(), 0);
    let (file, face, px) = truth[0].clone();

    let page = route(&mut set, "GET", "/", b"");
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("id=\"view\""));
    let img = route(&mut set, "GET", &format!("/img/{file}"), b"");
    assert_eq!((img.status, img.content_type), (200, "image/png"));
    assert_eq!(img.body, std::fs::read(dir.join(&file)).unwrap());

    let refused =
        |set: &mut LabelSet, method: &str, url: &str, body: &str, status: u16, says: &str| {
            let r = route(set, method, url, body.as_bytes());
            let text = String::from_utf8_lossy(&r.body).to_string();
            assert_eq!(r.status, status, "{method} {url} {body}: {text}");
            assert!(text.contains(says), "{method} {url} {body}: {text}");
        };
    for name in [
        "../truth.json",
        "..%2F..%2Fetc%2Fpasswd",
        "unlabeled.json",
        "/etc/passwd",
    ] {
        refused(
            &mut set,
            "GET",
            &format!("/img/{name}"),
            "",
            404,
            "no image",
        );
    }
    refused(&mut set, "GET", "/api/nothing", "", 404, "nothing at");
    refused(
        &mut set,
        "GET",
        &format!("/api/proposal/{file}"),
        "",
        404,
        "start the page with `--model X.onnx`",
    );
    refused(&mut set, "DELETE", "/api/label", "", 405, "not answered");
    let label = |file: &str, face: &str, x: f64, y: f64| {
        serde_json::json!({"file": file, "face": face, "anchor_px": [x, y]}).to_string()
    };
    refused(
        &mut set,
        "POST",
        "/api/label",
        &label(&file, "front", 640.0, 10.0),
        400,
        "outside the 640×480 image",
    );
    refused(
        &mut set,
        "POST",
        "/api/label",
        &label(&file, "front", -1.0, 10.0),
        400,
        "outside",
    );
    refused(
        &mut set,
        "POST",
        "/api/label",
        &label(&file, "side", 10.0, 10.0),
        400,
        "unknown variant `side`",
    );
    refused(
        &mut set,
        "POST",
        "/api/label",
        &label("other.png", "back", 10.0, 10.0),
        400,
        "no image `other.png`",
    );
    refused(
        &mut set,
        "POST",
        "/api/label",
        "{not json",
        400,
        "expected {file, face, anchor_px}",
    );
    refused(&mut set, "POST", "/api/clear", "{}", 400, "expected {file}");
    // Nothing refused was written.
    assert!(!dir.join(LABELS_FILE).exists());

    // A click on the bare table is taken, with the importer's refusal as a warning …
    let table = route(
        &mut set,
        "POST",
        "/api/label",
        label(&file, "front", 3.0, 3.0).as_bytes(),
    );
    assert_eq!(table.status, 200);
    let v: serde_json::Value = serde_json::from_slice(&table.body).unwrap();
    assert_eq!(
        (v["labeled"].clone(), v["refused"].clone()),
        (1.into(), 1.into())
    );
    let warning = v["shots"][0]["warning"].as_str().unwrap().to_string();
    let import = shots::import(&dir.join(LABELS_FILE), &cell_camera()).unwrap_err();
    assert!(
        warning.contains("adapt would refuse")
            && warning.contains("the camera does not see a part there"),
        "{warning}"
    );
    assert!(import
        .to_string()
        .contains("the camera does not see a part there"));
    // … and reopening the folder still says so.
    let reopened = LabelSet::open(&dir, cell_camera()).unwrap();
    assert_eq!(
        reopened.entries()[0].warning.as_deref(),
        Some(warning.as_str())
    );

    let ok = route(
        &mut set,
        "POST",
        "/api/label",
        label(&file, "back", px[0], px[1]).as_bytes(),
    );
    assert_eq!(ok.status, 200);
    let v: serde_json::Value = serde_json::from_slice(&ok.body).unwrap();
    assert_eq!(v["labeled"], 1);
    assert_eq!(v["shots"][0]["label"]["face"], "back");
    assert_eq!(v["proposes"], false);
    // The click on the part clears the warning.
    assert_eq!(v["refused"], 0);
    assert!(v["shots"][0]["warning"].is_null(), "{v}");

    // With a model, each image gets its reading: the face and an anchor on the image.
    let proposer =
        agile_learn::fewshot::propose::Proposer::new(&std::fs::read(model()).unwrap()).unwrap();
    let mut with_model = LabelSet::open(&dir, cell_camera())
        .unwrap()
        .with_proposer(proposer);
    let r = route(
        &mut with_model,
        "GET",
        &format!("/api/proposal/{file}"),
        b"",
    );
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let p: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert_eq!(p["face"], serde_json::json!(face), "{p}");
    let (x, y) = (
        p["anchor_px"][0].as_f64().unwrap(),
        p["anchor_px"][1].as_f64().unwrap(),
    );
    assert!(
        (x - px[0]).hypot(y - px[1]) < 12.0,
        "{p} vs the truth {px:?}"
    );
    assert!((0.0..=1.0).contains(&p["confidence"].as_f64().unwrap()));
    refused(
        &mut with_model,
        "GET",
        "/api/proposal/../truth.json",
        "",
        404,
        "no image",
    );
    let state: serde_json::Value =
        serde_json::from_slice(&route(&mut with_model, "GET", "/api/shots", b"").body).unwrap();
    assert_eq!(state["proposes"], true);

    // Reopened, the folder goes on from labels.json.
    let again = LabelSet::open(&dir, cell_camera()).unwrap();
    assert_eq!(again.labeled(), 1);
    assert_eq!(
        again.entries()[0].label,
        Some(Label {
            face: Face::Back,
            anchor_px: px
        })
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_folder_without_images_is_a_clear_error() {
    let dir: PathBuf = test_dir("label-empty");
    let e = LabelSet::open(&dir, cell_camera()).unwrap_err().to_string();
    assert!(e.contains("has no colour images"), "{e}");
    std::fs::write(dir.join(LABELS_FILE), b"[1, 2]").unwrap();
    let e = LabelSet::open(&dir, cell_camera()).unwrap_err().to_string();
    assert!(e.contains("labels.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
