//! `agile-station` answers `--help` and validates configs, naming the bad key.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::process::Command;

fn station() -> Command {
    Command::new(env!("CARGO_BIN_EXE_agile-station"))
}

#[test]
fn help_lists_only_existing_commands_with_an_example() {
    let out = station().arg("--help").output().unwrap();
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
    assert_eq!(
        commands,
        [
            "check-config",
            "train-base",
            "serve",
            "sessions",
            "status",
            "replay",
            "key",
            "registry",
            "deploy",
            "capture",
            "label",
            "adapt",
            "rollback",
            "help"
        ],
        "{text}"
    );
    for c in &commands[..commands.len() - 1] {
        let out = station().args([c, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(
            help.contains("Example"),
            "{c} --help has an example:\n{help}"
        );
    }
}

#[test]
fn check_config_accepts_the_shipped_file_and_names_bad_keys() {
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/station.toml");
    let out = station()
        .args(["check-config", "--config", shipped])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("flush_ms = 1000"));

    let bad = std::env::temp_dir().join(format!("agile-station-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "[recorder]\nflush_ms = 1\n").unwrap();
    let out = station()
        .arg("check-config")
        .arg("--config")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("recorder.flush_ms") && err.contains("agile-station-bad"),
        "{err}"
    );
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn train_base_refuses_bad_face_head_flags_before_rendering() {
    // Without --init there is no network to give a face head.
    let out = station()
        .args(["train-base", "--face-only"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--init"), "{err}");
    // Mirroring is an augmentation of face-head training only.
    let out = station()
        .args(["train-base", "--face-mirror"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--face-only"), "{err}");
    // A zero width is refused at once (not after minutes of rendering).
    let t = std::time::Instant::now();
    let out = station()
        .args([
            "train-base",
            "--init",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx"),
            "--face-only",
            "--face-widths",
            "12,0,48",
            "--out",
            "/nonexistent/never-written.onnx",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--face-widths [12, 0, 48]: every width must be at least 1"),
        "{err}"
    );
    assert!(t.elapsed().as_secs() < 20, "refused before rendering");
    // Two widths where three are needed.
    let out = station()
        .args([
            "train-base",
            "--widths",
            "8,16",
            "--out",
            "/nonexistent/x.onnx",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--widths [8, 16]: three widths expected"),
        "{err}"
    );
}
