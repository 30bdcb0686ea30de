//! System test: `agile-edge calibrate` on the real drivers (UR RTDE and the Zenoh camera)
//! against `agile sim-serve --calibration-board` in another process: the arm streamed over
//! RTDE through the planned views, the board found in the camera node's frames, the camera's
//! pose solved within the issue's 2 mm / 0.2° of where the simulated camera is, and the pose
//! written into the edge config.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::{free_port, sim_serve};

use std::path::Path;
use std::process::Command;

/// UR's ports on a loopback address of this test's own.
const IP: &str = "127.0.0.42";

#[test]
fn calibrate_through_rtde_and_the_zenoh_camera_finds_the_served_camera_within_2_mm_and_0_2_deg() {
    let agile = env!("CARGO_BIN_EXE_agile");
    let edge = Path::new(agile).with_file_name("agile-edge");
    assert!(
        edge.exists(),
        "{} missing: cargo test --workspace builds it",
        edge.display()
    );
    let dir = std::env::temp_dir().join(format!("agile-cal-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let camera_port = free_port();
    let (_serve, _) = sim_serve::spawn(
        IP,
        camera_port,
        &["--seed", "3", "--calibration-board"],
        &dir.join("serve.log"),
    );
    // Link loss and the watchdog at 10 control periods (200 ms): the calibration's stream is
    // not a task, and a shared test host stalls for tens of milliseconds.
    let cfg = format!(
        r#"robot_id = "cal-real"
[control]
lock_memory = false
[zenoh]
multicast_scouting = false
[backend]
kind = "real"
[backend.ur]
host = "{IP}"
timeout_s = 5.0
watchdog_periods = 10.0
lost_after_periods = 10.0
[backend.camera]
connect = ["tcp/127.0.0.1:{camera_port}"]
"#
    );
    let cfg_path = dir.join("edge.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let report = dir.join("calibration.toml");
    let run = Command::new(&edge)
        .args(["calibrate", "--views", "8", "--write", "--config"])
        .arg(&cfg_path)
        .arg("--out")
        .arg(&report)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&run.stderr).into_owned() + &String::from_utf8_lossy(&run.stdout);
    let serve = std::fs::read_to_string(dir.join("serve.log")).unwrap_or_default();
    let context = format!("--- calibrate\n{log}\n--- serve\n{serve}");
    assert!(run.status.success(), "{context}");
    assert!(log.contains("RTDE v2 at 500 Hz"), "{context}");
    assert!(serve.contains("calibration board mounted"), "{context}");
    assert!(log.contains("calibrated from 8 of 8 views"), "{context}");
    let cfg = agile_shared::config::EdgeConfig::load(&cfg_path).unwrap();
    let got = cfg.camera.base_from_camera().unwrap().unwrap();
    let truth = agile_sim::scene::cell_camera().world_from_camera;
    let mm = (got.translation.vector - truth.translation.vector).norm() * 1e3;
    let deg = got.rotation.angle_to(&truth.rotation).to_degrees();
    eprintln!("through the real drivers: {mm:.3} mm, {deg:.4}° off the served camera\n{log}");
    assert!(mm < 2.0 && deg < 0.2, "{mm} mm, {deg}°\n{context}");
    // The arm is back at rest and the controller's program ended.
    assert!(serve.contains("program stopped"), "{context}");
    std::fs::remove_dir_all(&dir).unwrap();
}
