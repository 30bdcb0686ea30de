//! `agile-edge run` ends cleanly on SIGTERM, what systemd, docker and podman send: it exits 0
//! and writes its run report, as on Ctrl-C.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn sigterm_stops_the_run_with_its_report() {
    let dir = std::env::temp_dir().join(format!("agile-sigterm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let cfg = dir.join("edge.toml");
    std::fs::write(
        &cfg,
        format!(
            "robot_id = \"sigterm-test\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\n\
             listen = [\"tcp/127.0.0.1:{port}\"]\nmulticast_scouting = false\n"
        ),
    )
    .unwrap();
    let report = dir.join("report.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_agile-edge"))
        .args(["run", "--config", cfg.to_str().unwrap(), "--report"])
        .arg(&report)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Up once it serves on Zenoh (the log line), at most a minute.
    let (tx, rx) = std::sync::mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            eprintln!("edge: {line}");
            if line.contains("on zenoh") {
                let _ = tx.send(());
            }
        }
    });
    let serving = rx.recv_timeout(Duration::from_secs(60)).is_ok();
    // Let a couple of metrics windows close.
    std::thread::sleep(Duration::from_secs(2));
    // SAFETY: kill(2) on our own child's pid.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(serving, "the edge never said it serves on zenoh");
    let status = status.expect("the edge did not exit within 30 s of SIGTERM");
    assert!(status.success(), "{status:?}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(r["control"]["cycles"].as_u64().unwrap() > 50, "{r}");
    assert!(r["published"]["state"].as_u64().unwrap() > 50, "{r}");
    std::fs::remove_dir_all(&dir).unwrap();
}
