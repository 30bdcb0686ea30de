//! System test: `agile sim-show` renders a catalog part and a user's part file end to end.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::path::Path;
use std::process::Command;

fn agile() -> Command {
    Command::new(env!("CARGO_BIN_EXE_agile"))
}

fn png_header(path: &Path) -> (u32, u32, u8, u8) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20), bytes[24], bytes[25])
}

#[test]
fn sim_show_writes_images_and_truth_for_both_faces() {
    let dir = std::env::temp_dir().join(format!("agile-sim-show-{}", std::process::id()));
    let out = agile()
        .args(["sim-show", "--part", "100", "--randomize", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for face in ["front", "back"] {
        assert_eq!(
            png_header(&dir.join(format!("color_{face}.png"))),
            (640, 480, 8, 2)
        );
        assert_eq!(
            png_header(&dir.join(format!("depth_{face}.png"))),
            (640, 480, 16, 0)
        );
        assert_eq!(
            png_header(&dir.join(format!("overlay_{face}.png"))),
            (640, 480, 8, 2)
        );
    }
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["part"], "did-100");
    assert!(
        !truth["hard_reasons"].as_array().unwrap().is_empty(),
        "part 100 is in the hard subset"
    );
    let front = &truth["frames"]["front"];
    let back = &truth["frames"]["back"];
    assert_eq!(front["anchor_px"], front["centroid_px"]);
    assert_eq!(back["anchor_px"], back["rim_px"]);
    assert!(front["mask_pixels"].as_u64().unwrap() > 500);
    assert!(truth["flip"]["pivot_on_table"]["feasible"].is_boolean());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sim_show_accepts_a_users_part_file_and_rejects_bad_input() {
    let dir = std::env::temp_dir().join(format!("agile-sim-show-file-{}", std::process::id()));
    let part = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/parts/example-bracket.toml");
    let out = agile()
        .args(["sim-show", "--part-file"])
        .arg(&part)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.join("truth.json").exists());
    std::fs::remove_dir_all(&dir).unwrap();

    let out = agile()
        .args(["sim-show", "--part", "500", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--part 500 is out of range"), "{err}");

    let bad = std::env::temp_dir().join(format!("agile-bad-part-{}.toml", std::process::id()));
    std::fs::write(&bad, "name = \"x\"\nfamily = \"ring\"\n").unwrap();
    let out = agile()
        .args(["sim-show", "--part-file"])
        .arg(&bad)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("missing field") && err.contains("agile-bad-part"),
        "{err}"
    );
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn agile_help_lists_sim_show_with_an_example() {
    let out = agile().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("sim-show") && text.contains("Example:"),
        "{text}"
    );
    let out = agile().args(["sim-show", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--part-file") && text.contains("Example:"),
        "{text}"
    );
}
