//! System test: a cell secured with `agile-station certs` and `[zenoh.tls]` + `[zenoh.access]`,
//! the edge a separate process on a loopback `tls/` endpoint, each other party a real Zenoh
//! session with its own certificate (or none):
//! - the station commands the robot, rolls back its model and reads its telemetry;
//! - a viewer reads telemetry and cannot command, and so for PyPI `eclipse-zenoh` as a client;
//! - another robot's valid certificate cannot command, deploy or read;
//! - a peer without a certificate, or on plain TCP, gets nothing at all;
//! - a wildcard query reaches no robot, even from the station;
//! - on the station's side, a robot cannot publish under another robot's id.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::{free_port, Killed};

use agile_edge::net::client::{command, CmdError};
use agile_shared::config::{AccessConfig, TlsConfig, ZenohConfig};
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, CmdRequest, Command, Header, StateMsg, WireMessage};
use agile_station::certs::{self, Role};
use std::path::{Path, PathBuf};
use std::process::{Command as Proc, Stdio};
use std::time::Duration;
use zenoh::Session;

fn tls(dir: &Path, name: &str) -> TlsConfig {
    TlsConfig {
        ca: dir.join(certs::CA_CERT),
        cert: dir.join(format!("{name}.pem")),
        key: dir.join(format!("{name}.key")),
        verify_name: true,
    }
}

fn dialer(port: u16, tls: Option<TlsConfig>, proto: &str) -> ZenohConfig {
    ZenohConfig {
        connect: vec![format!("{proto}/127.0.0.1:{port}")],
        tls,
        ..ZenohConfig::default()
    }
}

async fn open(cfg: &ZenohConfig) -> Session {
    zenoh::open(agile_station::serve::zenoh_config(cfg).unwrap())
        .await
        .unwrap()
}

/// Whether `s` gets a reply to `c` from `robot` within 3 s.
async fn obeyed(s: &Session, robot: &RobotId, c: Command) -> Option<bool> {
    match command(s, robot, c, Duration::from_secs(3)).await {
        Ok(r) => Some(r.ok),
        Err(CmdError::NoReply { .. }) => None,
        Err(e) => panic!("{e}"),
    }
}

/// How many states `s` receives from `robot` in 2 s.
async fn states_seen(s: &Session, robot: &RobotId) -> usize {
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

fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/anchor-base.onnx")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_station_commands_a_secured_cell() {
    let dir = std::env::temp_dir().join(format!("agile-secure-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let certs_dir = dir.join("certs");
    certs::init(&certs_dir, "test-ca").unwrap();
    for (role, name) in [
        (Role::Robot, "cell-a"),
        (Role::Robot, "cell-b"),
        (Role::Station, "station"),
        (Role::Viewer, "viewer-1"),
    ] {
        certs::issue(&certs_dir, role, name, &[], 30).unwrap();
    }
    // Keys are the owner's only; nothing is overwritten.
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(certs_dir.join("cell-a.key"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600);
    assert!(matches!(
        certs::issue(&certs_dir, Role::Robot, "cell-a", &[], 30),
        Err(certs::CertError::Exists(_))
    ));

    // The edge: TLS only, stations and viewers named.
    let port = free_port();
    let t = tls(&certs_dir, "cell-a");
    let cfg = format!(
        "robot_id = \"cell-a\"\n[perception]\nmodel = \"{}\"\n[zenoh]\nlisten = [\"tls/127.0.0.1:{port}\"]\n\
         [zenoh.tls]\nca = \"{}\"\ncert = \"{}\"\nkey = \"{}\"\n\
         [zenoh.access]\nstations = [\"station\"]\nviewers = [\"viewer-1\"]\n",
        model().display(),
        t.ca.display(),
        t.cert.display(),
        t.key.display()
    );
    std::fs::write(dir.join("edge.toml"), cfg).unwrap();
    let _edge = Killed(
        Proc::new(Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-edge"))
            .args(["run", "--config", dir.join("edge.toml").to_str().unwrap()])
            .args(["--duration-s", "120"])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let robot = RobotId::new("cell-a").unwrap();

    // The station: up once the edge answers it (the edge loads its model first).
    let station_cfg = ZenohConfig {
        access: Some(AccessConfig {
            robots: vec!["cell-a".into()],
            ..AccessConfig::default()
        }),
        ..dialer(port, Some(tls(&certs_dir, "station")), "tls")
    };
    let station = open(&station_cfg).await;
    let mut answered = None;
    for _ in 0..40 {
        answered = obeyed(&station, &robot, Command::OpenGripper).await;
        if answered.is_some() {
            break;
        }
        // No route yet answers at once: the edge is still loading its model.
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    assert_eq!(answered, Some(true), "the station commands the robot");
    assert!(
        states_seen(&station, &robot).await > 20,
        "the station reads telemetry"
    );
    let r = agile_station::deploy::rollback(&station_cfg, &robot, Duration::from_secs(5))
        .await
        .expect("the robot answers the station's rollback");
    assert!(!r.ok, "nothing to roll back yet: {}", r.detail);

    // A wildcard query reaches no robot, even from the station.
    let req = CmdRequest {
        header: Header {
            schema: CmdRequest::SCHEMA,
            stamp_ns: 0,
            seq: 0,
        },
        command: Command::Home,
    };
    let replies = station
        .get("agile/robot/*/cmd")
        .payload(wire::encode(&req).unwrap())
        .timeout(Duration::from_secs(2))
        .await
        .unwrap();
    assert!(
        replies.recv_async().await.is_err(),
        "a wildcard cmd was answered"
    );

    // A viewer reads, and cannot command.
    let viewer = open(&dialer(port, Some(tls(&certs_dir, "viewer-1")), "tls")).await;
    assert!(
        states_seen(&viewer, &robot).await > 20,
        "the viewer reads telemetry"
    );
    assert_eq!(obeyed(&viewer, &robot, Command::Home).await, None);

    // A client we did not write (PyPI eclipse-zenoh) under the same rules: the viewer's
    // certificate reads and is not answered, the station's reads and commands.
    for (name, answered) in [("viewer-1", "null"), ("station", "true")] {
        let t = tls(&certs_dir, name);
        let out = Proc::new(env!("AGILE_VENV_PYTHON"))
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/zenoh_tls_client.py"))
            .arg(port.to_string())
            .args([&t.ca, &t.cert, &t.key])
            .arg("cell-a")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(v["states"].as_u64().unwrap() > 20, "{name}: {v}");
        assert_eq!(v["answered"].to_string(), answered, "{name}: {v}");
    }

    // Another robot's valid certificate: no command, no deployment, no telemetry.
    let other_cfg = dialer(port, Some(tls(&certs_dir, "cell-b")), "tls");
    let other = open(&other_cfg).await;
    assert_eq!(obeyed(&other, &robot, Command::Reset).await, None);
    assert_eq!(obeyed(&other, &robot, Command::Home).await, None);
    assert!(matches!(
        agile_station::deploy::rollback(&other_cfg, &robot, Duration::from_secs(3)).await,
        Err(agile_station::deploy::DeployError::NoReply { .. })
    ));
    assert_eq!(states_seen(&other, &robot).await, 0);

    // No certificate (only the CA, to trust the edge), or plain TCP: nothing at all.
    let mut anon = zenoh::Config::default();
    for (k, v) in [
        ("connect/endpoints", format!("[\"tls/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".into()),
        (
            "transport/link/tls/root_ca_certificate",
            format!("{:?}", certs_dir.join(certs::CA_CERT).display().to_string()),
        ),
    ] {
        anon.insert_json5(k, &v).unwrap();
    }
    let anon = zenoh::open(anon).await.unwrap();
    assert_eq!(obeyed(&anon, &robot, Command::Home).await, None);
    assert_eq!(states_seen(&anon, &robot).await, 0);
    let plain = open(&dialer(port, None, "tcp")).await;
    assert_eq!(obeyed(&plain, &robot, Command::Home).await, None);

    // The station's side: a robot publishes only under its own id.
    let sport = free_port();
    let recorder = open(&ZenohConfig {
        listen: vec![format!("tls/127.0.0.1:{sport}")],
        tls: Some(tls(&certs_dir, "station")),
        access: Some(AccessConfig {
            robots: vec!["cell-a".into(), "cell-b".into()],
            ..AccessConfig::default()
        }),
        ..ZenohConfig::default()
    })
    .await;
    let heard = recorder
        .declare_subscriber(agile_shared::keyexpr::all_robots())
        .await
        .unwrap();
    let b = open(&dialer(sport, Some(tls(&certs_dir, "cell-b")), "tls")).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    for _ in 0..5 {
        b.put("agile/robot/cell-a/state", "forged").await.unwrap();
        b.put("agile/robot/cell-b/state", "own").await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut keys = Vec::new();
    while let Ok(Some(s)) = heard.try_recv() {
        keys.push(s.key_expr().as_str().to_string());
    }
    assert!(
        keys.iter().any(|k| k == "agile/robot/cell-b/state"),
        "cell-b's own state arrives: {keys:?}"
    );
    assert!(
        !keys.iter().any(|k| k == "agile/robot/cell-a/state"),
        "cell-b forged cell-a's state: {keys:?}"
    );
    for s in [station, viewer, other, anon, plain, recorder, b] {
        s.close().await.unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
