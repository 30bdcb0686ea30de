//! `agile-edge run` as a child process on loopback, and a Zenoh peer that talks to it: shared by
//! the tests that see the edge from outside, as a station would.

use agile_shared::keyexpr::{RobotId, Topic};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Session;

/// A loopback TCP port free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The running edge; killed if the test ends before it exits.
pub struct Edge(pub Child);

impl Drop for Edge {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Writes `config` to `dir/edge.toml` and starts `agile-edge run --config it` with `args`.
pub fn start_edge(dir: &std::path::Path, config: &str, args: &[&str]) -> Edge {
    let path = dir.join("edge.toml");
    std::fs::write(&path, config).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_agile-edge"))
        .args(["run", "--config", path.to_str().unwrap()])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    Edge(child)
}

/// The shipped base model, for a config's `perception.model`.
pub const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");

/// A peer that connects to the edge on `port` and listens nowhere, scouting off.
pub async fn peer(port: u16) -> Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).unwrap();
    c.insert_json5("connect/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#))
        .unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh::open(c).await.unwrap()
}

/// Waits (at most `secs`) for the child to exit.
#[allow(dead_code)] // not every test ends the edge itself
pub fn wait_exit(child: &mut Child, secs: f64) -> std::process::ExitStatus {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(
            Instant::now() < end,
            "the edge did not exit within {secs} s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits (at most 30 s) on `s` for `robot`'s liveliness token: the edge is serving.
#[allow(dead_code)] // realtime_link keeps its own token subscriber, to see the token go
pub async fn wait_alive(s: &Session, robot: &RobotId) {
    let alive = s
        .liveliness()
        .declare_subscriber(robot.key(Topic::Alive))
        .history(true)
        .await
        .unwrap();
    tokio::time::timeout(Duration::from_secs(30), alive.recv_async())
        .await
        .expect("the edge's liveliness token within 30 s")
        .unwrap();
}
