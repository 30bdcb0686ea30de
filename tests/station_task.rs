//! System test: the station's operator commands against a simulated cell, each a separate
//! process on loopback — `agile-edge health` (the containers' healthcheck), `agile-station
//! task` (start a task, follow it to its outcome; a refusal is an error naming the robot's
//! reason) and `agile-station status` (the cell's mode).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::{free_port, text, Killed};

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name(name)
}

fn run(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).output().unwrap()
}

#[test]
fn the_station_tasks_a_cell_and_follows_it_to_its_outcome() {
    let dir = std::env::temp_dir().join(format!("agile-station-task-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/anchor-base.onnx");
    let edge_cfg = dir.join("edge.toml");
    std::fs::write(
        &edge_cfg,
        format!(
            "robot_id = \"cell-t\"\n[perception]\nmodel = \"{}\"\n\
             [zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n",
            model.display()
        ),
    )
    .unwrap();
    let station_cfg = dir.join("station.toml");
    std::fs::write(
        &station_cfg,
        format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{}\"\n",
            dir.join("rec").display()
        ),
    )
    .unwrap();
    let (edge_cfg, station_cfg) = (edge_cfg.to_str().unwrap(), station_cfg.to_str().unwrap());
    let _edge = Killed(
        Command::new(bin("agile-edge"))
            .args(["run", "--config", edge_cfg, "--duration-s", "150"])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );

    // Healthy once its token answers (the edge loads its model first).
    let start = Instant::now();
    let healthy = loop {
        let o = run(
            "agile-edge",
            &["health", "--config", edge_cfg, "--timeout-s", "1"],
        );
        if o.status.success() {
            break o;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "never healthy: {}",
            text(&o)
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    assert!(
        text(&healthy).contains("robot cell-t is alive"),
        "{}",
        text(&healthy)
    );
    // Another id on the same network is not alive: the check fails, by name.
    let o = run(
        "agile-edge",
        &[
            "health",
            "--config",
            edge_cfg,
            "--set",
            "robot_id=cell-x",
            "--timeout-s",
            "1",
        ],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains("robot cell-x is not alive"),
        "{}",
        text(&o)
    );

    let task = |extra: &[&str]| {
        let mut args = vec!["task", "--config", station_cfg, "--robot", "cell-t"];
        args.extend_from_slice(extra);
        run("agile-station", &args)
    };
    // A part the cell does not know: refused, with the robot's own reason.
    let o = task(&["--part", "no-such-part"]);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("robot cell-t refused the task"),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("no-such-part"), "{}", text(&o));
    // A goal outside the workspace: refused before anything moves.
    let o = task(&["--part", "did-003", "--goal", "2.0,0.0"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("outside the workspace"), "{}", text(&o));

    // A real task, followed to its outcome.
    let o = task(&["--part", "did-003", "--wait-s", "120"]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("cell-t: task 1 started on did-003"), "{out}");
    assert!(out.contains("cell-t: task 1 ended: success after"), "{out}");

    // Back to idle, as the station's status shows it.
    let o = run(
        "agile-station",
        &["status", "--config", station_cfg, "--listen-s", "1.5"],
    );
    let out = text(&o);
    let row = out
        .lines()
        .find(|l| l.starts_with("cell-t "))
        .unwrap_or_else(|| panic!("no cell-t row: {out}"));
    assert!(row.split_whitespace().nth(1) == Some("idle"), "{row}");
    let _ = std::fs::remove_dir_all(&dir);
}
