//! A secured cell's parties as Zenoh sessions, for the system tests that check who may do what:
//! certificates from a test CA, a session per party, a command and its answer, states heard.
// Each test uses the helpers it needs.
#![allow(dead_code)]

use agile_edge::net::client::{command, CmdError};
use agile_shared::config::{TlsConfig, ZenohConfig};
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, Command, StateMsg};
use agile_station::certs;
use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::Session;

/// `name`'s certificate and key in `dir`, with the CA there.
pub fn tls(dir: &Path, name: &str) -> TlsConfig {
    TlsConfig {
        ca: dir.join(certs::CA_CERT),
        cert: dir.join(format!("{name}.pem")),
        key: dir.join(format!("{name}.key")),
        verify_name: true,
    }
}

/// A peer that dials `proto/127.0.0.1:port` and listens nowhere.
pub fn dialer(port: u16, tls: Option<TlsConfig>, proto: &str) -> ZenohConfig {
    ZenohConfig {
        connect: vec![format!("{proto}/127.0.0.1:{port}")],
        tls,
        ..ZenohConfig::default()
    }
}

/// Opens `cfg` as the station opens its sessions.
pub async fn open(cfg: &ZenohConfig) -> Session {
    zenoh::open(agile_station::serve::zenoh_config(cfg).unwrap())
        .await
        .unwrap()
}

/// Whether `s` gets a reply to `c` from `robot` within 3 s.
pub async fn obeyed(s: &Session, robot: &RobotId, c: Command) -> Option<bool> {
    match command(s, robot, c, Duration::from_secs(3)).await {
        Ok(r) => Some(r.ok),
        Err(CmdError::NoReply { .. }) => None,
        Err(e) => panic!("{e}"),
    }
}

/// `obeyed`, asked again every 0.5 s (for 20 s at most) until an answer comes: an edge just
/// started answers nothing while it loads its model.
pub async fn once_up(s: &Session, robot: &RobotId, c: Command) -> Option<bool> {
    for _ in 0..40 {
        if let Some(ok) = obeyed(s, robot, c.clone()).await {
            return Some(ok);
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    None
}

/// How many states `s` receives from `robot` in 2 s.
pub async fn states_seen(s: &Session, robot: &RobotId) -> usize {
    let sub = s.declare_subscriber(robot.key(Topic::State)).await.unwrap();
    let mut n = 0;
    let end = tokio::time::Instant::now() + Duration::from_secs(2);
    while let Ok(Ok(sample)) = tokio::time::timeout_at(end, sub.recv_async()).await {
        if wire::decode::<StateMsg>(&sample.payload().to_bytes()).is_ok() {
            n += 1;
        }
    }
    n
}

/// Starts `agile-edge run` (120 s at most) as robot `robot` with the shipped model, mutual TLS
/// from `tls`, and `zenoh` (the `[zenoh]` section's other lines) in `dir/edge.toml`.
pub fn spawn_edge(dir: &Path, robot: &str, tls: &TlsConfig, zenoh: &str) -> super::Killed {
    let cfg = format!(
        "robot_id = \"{robot}\"\n[perception]\nmodel = \"{}\"\n[zenoh]\n{zenoh}\n\
         [zenoh.tls]\nca = \"{}\"\ncert = \"{}\"\nkey = \"{}\"\n",
        model().display(),
        tls.ca.display(),
        tls.cert.display(),
        tls.key.display()
    );
    std::fs::write(dir.join("edge.toml"), cfg).unwrap();
    super::Killed(
        std::process::Command::new(
            Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-edge"),
        )
        .args(["run", "--config", dir.join("edge.toml").to_str().unwrap()])
        .args(["--duration-s", "120"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap(),
    )
}

/// The shipped base model.
pub fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/anchor-base.onnx")
}
