//! `agile-station cmd` against an edge process over Zenoh: each operator command reaches the
//! robot and its answer comes back — accepted, or refused with the robot's reason and exit 1.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use common::{edge_binary, free_port, test_dir, write, Proc};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const ROBOT: &str = "cell-op";

fn cmd(config: &Path, robot: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["cmd", "--robot", robot, "--timeout-s", "2", "--config"])
        .arg(config)
        .args(args)
        .output()
        .unwrap()
}

fn said(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn operator_commands_reach_the_robot_and_a_refusal_is_an_error_with_its_reason() {
    let dir = test_dir("operate");
    let port = free_port();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"{ROBOT}\"\n[perception]\nmodel = \"{model}\"\n\
             [zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n"
        ),
    );
    let station = dir.join("station.toml");
    write(
        &station,
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{}\"\n\
             [rerun]\nmode = \"off\"\n",
            dir.join("rec").display()
        ),
    );
    let _edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args(["--duration-s", "120"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // The edge answers once it is up (model loaded, cell started).
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        let o = cmd(&station, ROBOT, &["reset"]);
        if o.status.success() {
            assert!(said(&o).contains("e-stop cleared"), "{}", said(&o));
            break;
        }
        assert!(
            Instant::now() < end,
            "the edge never answered: {}",
            said(&o)
        );
        std::thread::sleep(Duration::from_millis(500));
    }

    let o = cmd(&station, ROBOT, &["e-stop"]);
    assert!(o.status.success(), "{}", said(&o));
    assert!(said(&o).contains("e-stop engaged"), "{}", said(&o));

    // Homing while the e-stop holds is refused, by the robot, in its words.
    let o = cmd(&station, ROBOT, &["home"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(
        said(&o).contains("refused: e-stop engaged: send reset first"),
        "{}",
        said(&o)
    );

    let o = cmd(&station, ROBOT, &["reset"]);
    assert!(o.status.success(), "{}", said(&o));
    let o = cmd(&station, ROBOT, &["open-gripper"]);
    assert!(o.status.success(), "{}", said(&o));
    assert!(said(&o).contains("opening the gripper"), "{}", said(&o));

    // The in-process simulated cell has no arm controller to recover, and says so.
    let o = cmd(&station, ROBOT, &["recover", "unlock-protective-stop"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(
        said(&o).contains("no controller to recover"),
        "{}",
        said(&o)
    );

    // A recovery step that does not exist never leaves the station.
    let o = cmd(&station, ROBOT, &["recover", "shutdown"]);
    assert_eq!(o.status.code(), Some(2), "{}", said(&o));
    assert!(said(&o).contains("unlock-protective-stop"), "{}", said(&o));

    // A robot nobody runs: no answer, named.
    let o = cmd(&station, "cell-nobody", &["stop"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("cell-nobody"), "{}", said(&o));
}
