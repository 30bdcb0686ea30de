//! `agile-edge` answers `--help` and validates configs, naming the bad key.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::path::Path;
use std::process::Command;

fn edge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_agile-edge"))
}

#[test]
fn help_lists_only_existing_commands_with_an_example() {
    let out = edge().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.contains("check-config") && text.contains("Example:"),
        "{text}"
    );
    let commands: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    let mut want = vec!["check-config", "perceive", "run", "health", "calibrate"];
    if cfg!(feature = "adapt") {
        want.push("adapt");
    }
    want.push("help");
    assert_eq!(commands, want, "{text}");
}

#[test]
fn check_config_accepts_the_shipped_file_and_names_bad_keys() {
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/edge.toml");
    let out = edge()
        .args(["check-config", "--config", shipped])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("rate_hz = 50.0"));

    let bad = std::env::temp_dir().join(format!("agile-edge-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "[control]\nrate_hz = 0.5\n").unwrap();
    let out = edge()
        .arg("check-config")
        .arg("--config")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("control.rate_hz") && err.contains("agile-edge-bad"),
        "{err}"
    );
    std::fs::remove_file(&bad).unwrap();
}

fn write_frame(
    dir: &std::path::Path,
    face: agile_shared::Face,
) -> (std::path::PathBuf, std::path::PathBuf) {
    use rand::SeedableRng;
    let cat = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED).unwrap();
    let pose = agile_sim::pose::PartPose {
        x_m: 0.47,
        y_m: 0.02,
        yaw_rad: 0.3,
        face,
    };
    let f = agile_sim::scene::cell_renderer().render(
        &cat[4].part,
        &pose,
        &agile_sim::render::Look::default(),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
    );
    std::fs::create_dir_all(dir).unwrap();
    let (c, d) = (dir.join("color.png"), dir.join("depth.png"));
    f.color.save_png(&c).unwrap();
    f.depth.save_png(&d).unwrap();
    (c, d)
}

/// `agile-edge perceive --model MODEL EXTRA… --color COLOR --depth DEPTH`.
fn perceive(
    model: impl AsRef<std::ffi::OsStr>,
    extra: &[&str],
    color: &Path,
    depth: &Path,
) -> std::process::Output {
    edge()
        .args(["perceive", "--model"])
        .arg(model)
        .args(extra)
        .arg("--color")
        .arg(color)
        .arg("--depth")
        .arg(depth)
        .output()
        .unwrap()
}

#[test]
fn perceive_prints_the_anchor_of_a_rendered_frame_as_json() {
    let dir = std::env::temp_dir().join(format!("agile-edge-perceive-{}", std::process::id()));
    let (c, d) = write_frame(&dir, agile_shared::Face::Back);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let out = perceive(model, &[], &c, &d);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["t_inf_us"].as_u64().unwrap() > 0);
    let raw = &v["raw"];
    assert!(raw["class"] == "front" || raw["class"] == "back", "{v}");
    assert_eq!(raw["anchor_px"].as_array().unwrap().len(), 2);
    // The camera position as its help gives it, comma-separated: the same answer.
    let out = perceive(model, &["--camera-m", "0.45,0.0,0.70"], &c, &d);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let w: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(w["raw"], v["raw"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn perceive_names_bad_inputs() {
    let dir = std::env::temp_dir().join(format!("agile-edge-perceive-bad-{}", std::process::id()));
    let (c, d) = write_frame(&dir, agile_shared::Face::Front);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    // Depth given as colour: wrong PNG format.
    let out = perceive(model, &[], &d, &d);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected 8-bit RGB"));
    // A corrupt model file.
    let bad = dir.join("bad.onnx");
    std::fs::write(&bad, b"garbage").unwrap();
    let out = perceive(&bad, &[], &c, &d);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("loading model") && err.contains("bad.onnx") && err.contains("refused"),
        "{err}"
    );
    // A camera position with two values, or below the table.
    for (arg, want) in [
        ("0.45,0.0", "three values expected"),
        ("0.45,0.0,-0.7", "camera above the table"),
    ] {
        let out = perceive(model, &["--camera-m", arg], &c, &d);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(want), "{arg}: {err}");
    }
    // A missing frame.
    let out = perceive(model, &[], Path::new("/nonexistent.png"), &d);
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.png"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn check_config_defaults_to_the_shipped_config_and_names_it_when_missing() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let cases = [
        (root, true, "# configs/edge.toml is valid"),
        ("/", false, "cannot read config configs/edge.toml"),
    ];
    for (dir, ok, says) in cases {
        let out = edge()
            .current_dir(dir)
            .arg("check-config")
            .output()
            .unwrap();
        let mut said = String::from_utf8_lossy(&out.stdout).into_owned();
        said += &String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.success(), ok, "in {dir}: {said}");
        assert!(said.contains(says), "in {dir}: {said}");
    }
}
