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
            "fewshot",
            "adapt",
            "certs",
            "router-config",
            "task",
            "cmd",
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
fn certs_make_a_ca_and_node_certificates_with_private_keys_and_never_overwrite() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("agile-certs-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let run = |args: &[&str]| {
        let out = station().args(args).output().unwrap();
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), said)
    };
    let (ok, said) = run(&["certs", "init", "--dir", d]);
    assert!(ok, "{said}");
    let (ok, said) = run(&[
        "certs",
        "issue",
        "--dir",
        d,
        "--robot",
        "cell-1",
        "--san",
        "10.0.0.21,cell-1.local",
    ]);
    assert!(ok && said.contains("cell-1.pem"), "{said}");
    for f in ["ca.key", "cell-1.key"] {
        let mode = std::fs::metadata(dir.join(f)).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "{f}");
    }
    let pem = std::fs::read_to_string(dir.join("cell-1.pem")).unwrap();
    assert!(pem.starts_with("-----BEGIN CERTIFICATE-----"));
    // Nothing is overwritten; bad names and addresses are refused, naming them.
    let (ok, said) = run(&["certs", "init", "--dir", d]);
    assert!(!ok && said.contains("exists"), "{said}");
    let (ok, said) = run(&["certs", "issue", "--dir", d, "--robot", "cell-1"]);
    assert!(!ok && said.contains("exists"), "{said}");
    let (ok, said) = run(&["certs", "issue", "--dir", d, "--station", "a b"]);
    assert!(!ok && said.contains("\"a b\" cannot name a node"), "{said}");
    let (ok, said) = run(&[
        "certs",
        "issue",
        "--dir",
        d,
        "--viewer",
        "v1",
        "--san",
        "no_such host",
    ]);
    assert!(!ok && said.contains("--san"), "{said}");
    let (ok, said) = run(&[
        "certs",
        "issue",
        "--dir",
        "/nonexistent/certs",
        "--robot",
        "x",
    ]);
    assert!(
        !ok && said.contains("no CA in /nonexistent/certs"),
        "{said}"
    );
    let _ = std::fs::remove_dir_all(&dir);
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

#[test]
fn a_base_trained_without_a_family_records_it_and_its_extra_catalogs_and_no_continuation_hides_it()
{
    let err = |out: std::process::Output| {
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = err(station()
        .args(["train-base", "--exclude-family", "ring,donut"])
        .output()
        .unwrap());
    assert!(e.contains("unknown part family `donut`"), "{e}");
    // The shipped base was trained on rings: a continuation of it is not new to them.
    let e = err(station()
        .args([
            "train-base",
            "--init",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx"),
            "--exclude-family",
            "ring",
            "--out",
            "/nonexistent/never-written.onnx",
        ])
        .output()
        .unwrap());
    assert!(e.contains("was trained on that family"), "{e}");
    assert!(e.contains("[\"ring\"]"), "{e}");

    let dir = std::env::temp_dir().join(format!("agile-no-ring-{}", std::process::id()));
    // Trains (a few frames: what is checked is the record) and returns the manifest written.
    let train = |out: &std::path::Path, args: &[&str]| -> serde_json::Value {
        let run = station()
            .args([
                "train-base",
                "--exclude-family",
                "ring",
                "--val-frames",
                "2",
            ])
            .args(args)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        serde_json::from_slice(&std::fs::read(out.with_extension("json")).unwrap()).unwrap()
    };
    let first = dir.join("no-ring.onnx");
    let manifest = train(
        &first,
        &[
            "--version",
            "no-ring-t",
            "--frames",
            "4",
            "--epochs",
            "1",
            "--batch",
            "2",
            "--extra-catalogs",
            "1",
        ],
    );
    assert_eq!(
        manifest["training_parts"],
        serde_json::json!({"excluded_families": ["ring"], "extra_catalogs": 1})
    );
    // Continuing it without rings is fine; the record carries on.
    let init = first.to_string_lossy().into_owned();
    let manifest = train(
        &dir.join("no-ring-2.onnx"),
        &[
            "--version",
            "no-ring-t2",
            "--frames",
            "2",
            "--epochs",
            "0",
            "--init",
            &init,
        ],
    );
    assert_eq!(manifest["parent_version"], "no-ring-t");
    assert_eq!(
        manifest["training_parts"],
        serde_json::json!({"excluded_families": ["ring"], "extra_catalogs": 0})
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_config_defaults_to_the_shipped_config_like_the_other_commands() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = station()
        .current_dir(root)
        .arg("check-config")
        .output()
        .unwrap();
    let said =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && said.starts_with("# configs/station.toml is valid"),
        "{said}"
    );
}
