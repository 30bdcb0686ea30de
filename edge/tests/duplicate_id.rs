//! A second `agile-edge run` claiming the `robot_id` of one that is alive on the network is
//! refused before it brings its cell up, and the first keeps serving.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{RobotId, Topic};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common {
    pub mod edge_proc;
}
use common::edge_proc::{free_port, peer, start_edge, wait_alive, wait_exit, MODEL};

fn config(port: u16, connect: Option<u16>) -> String {
    let connect = connect.map_or(String::new(), |p| format!("\"tcp/127.0.0.1:{p}\""));
    format!(
        "robot_id = \"twin\"\n[perception]\nmodel = \"{MODEL}\"\n[zenoh]\n\
         listen = [\"tcp/127.0.0.1:{port}\"]\nconnect = [{connect}]\nmulticast_scouting = false\n"
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_edge_with_a_live_robot_id_is_refused() {
    let dir = std::env::temp_dir().join(format!("agile-twin-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("b")).unwrap();
    let (pa, pb) = (free_port(), free_port());
    let mut first = start_edge(&dir, &config(pa, None), &["--duration-s", "60"]);
    let robot = RobotId::new("twin").unwrap();
    let s = peer(pa).await;
    wait_alive(&s, &robot).await;

    let path = dir.join("b/edge.toml");
    std::fs::write(&path, config(pb, Some(pa))).unwrap();
    let started = Instant::now();
    let second = Command::new(env!("CARGO_BIN_EXE_agile-edge"))
        .args([
            "run",
            "--config",
            path.to_str().unwrap(),
            "--duration-s",
            "60",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = tokio::task::block_in_place(|| second.wait_with_output()).unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the second edge ran: {said}");
    assert!(
        said.contains("robot twin is already alive on the network"),
        "{said}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "refused only after {:?}",
        started.elapsed()
    );
    // It never brought its cell up (bring-up warns of the empty trusted key list).
    assert!(!said.contains("trusted_station_keys"), "{said}");

    // The first is untouched: still serving state.
    let states = s.declare_subscriber(robot.key(Topic::State)).await.unwrap();
    tokio::time::timeout(Duration::from_secs(5), states.recv_async())
        .await
        .expect("the first edge still publishes")
        .unwrap();
    assert!(
        first.0.try_wait().unwrap().is_none(),
        "the first edge exited"
    );
    // SAFETY: kill(2) on our own child's pid; no memory is touched.
    unsafe {
        libc::kill(first.0.id() as i32, libc::SIGINT);
    }
    assert!(wait_exit(&mut first.0, 20.0).success());
    s.close().await.unwrap();
}
