//! System test: the edge on the real drivers (`backend.kind = "real"`) against `agile sim-serve`
//! as three things a real cell has — a UR controller on RTDE / script port / dashboard, a
//! 2F-85 behind the URCap socket, an RGB-D camera on Zenoh — in separate processes, one task.
//!
//! Real time on a shared machine can fault a task (docs/real-cell.md, known limits), so this
//! asserts that every link of the chain works — the rate asked over RTDE, the program sent and
//! ended, the gripper activated, camera frames through perception, a task started and ended
//! with a logged outcome — and the task's success only when the host let it succeed (then the
//! judge must agree); an outcome other than the known real-time faults fails it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::{free_port, sim_serve};

use std::path::Path;
use std::process::Command;

/// UR's ports on a loopback address of this test's own.
const IP: &str = "127.0.0.41";

fn dashboard(cmd: &str) -> std::io::Result<String> {
    sim_serve::dashboard(IP, cmd)
}

#[test]
fn the_edge_on_the_real_drivers_runs_a_task_on_the_simulated_cell_in_another_process() {
    let agile = env!("CARGO_BIN_EXE_agile");
    let edge = Path::new(agile).with_file_name("agile-edge");
    assert!(
        edge.exists(),
        "{} missing: cargo test --workspace builds it",
        edge.display()
    );
    let dir = std::env::temp_dir().join(format!("agile-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (camera_port, zenoh_port) = (free_port(), free_port());

    let (_serve, start) = sim_serve::spawn(
        IP,
        camera_port,
        &["--seed", "7", "--unlock-delay-s", "0"],
        &dir.join("serve.log"),
    );
    let part = start.split_whitespace().nth(1).unwrap().to_owned();

    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/anchor-base.onnx");
    let cfg = format!(
        r#"robot_id = "real-test"
[perception]
model = "{model}"
[control]
lock_memory = false
[zenoh]
listen = ["tcp/127.0.0.1:{zenoh_port}"]
multicast_scouting = false
[backend]
kind = "real"
[backend.ur]
host = "{IP}"
timeout_s = 5.0
[backend.camera]
connect = ["tcp/127.0.0.1:{camera_port}"]
"#
    );
    let cfg_path = dir.join("edge.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let run = Command::new(&edge)
        .args(["run", "--config"])
        .arg(&cfg_path)
        .args([
            "--auto-task",
            "--part",
            &part,
            "--max-tasks",
            "1",
            "--duration-s",
            "100",
        ])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&run.stderr).into_owned() + &String::from_utf8_lossy(&run.stdout);
    let judged = dashboard("sim judge 0.45 0.0").unwrap_or_default();
    let end = dashboard("sim part").unwrap_or_default();
    let serve = std::fs::read_to_string(dir.join("serve.log")).unwrap_or_default();
    let context =
        format!("start: {start}\nend: {end}\n{judged}\n--- edge\n{log}\n--- serve\n{serve}");
    assert!(run.status.success(), "{context}");
    // RTDE: the rate asked of the controller, the program sent to the script port and ended
    // on the way out.
    assert!(log.contains("RTDE v2 at 500 Hz"), "{context}");
    assert!(serve.contains("program agile_servo started"), "{context}");
    assert!(
        serve.contains("program stopped: stop command (255)"),
        "the edge ends its program on the way out\n{context}"
    );
    // The gripper: activated over the URCap socket (gSTA 3), no fault.
    let gripper = dashboard("sim gripper").unwrap_or_default();
    assert!(
        gripper.starts_with("gripper sta 3 ") && gripper.ends_with("flt 0"),
        "{gripper}\n{context}"
    );
    // The camera: frames came over Zenoh, through perception, out as JPEG telemetry.
    let jpegs: u64 = log
        .split("\"camera/color\": ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(jpegs > 0, "camera frames reached the agent\n{context}");
    // The task: started, ended with an outcome. On a quiet host it succeeds; under host steal
    // the known real-time faults end it (docs/real-cell.md); anything else is a regression.
    assert!(
        log.contains(&format!("auto task on {part}: task 1 started")),
        "{context}"
    );
    let outcome = log
        .split("task 1: ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_default();
    assert!(
        ["success", "joint_limit", "watchdog", "backend"].contains(&outcome),
        "outcome {outcome:?}\n{context}"
    );
    if outcome == "success" {
        assert!(judged.starts_with("judge success"), "{context}");
        assert!(serve.contains(&format!("part {part} held")), "{context}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
