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
use common::cell::{dialer, obeyed, once_up, open, spawn_edge, states_seen, tls};
use common::free_port;

use agile_shared::config::{AccessConfig, ZenohConfig};
use agile_shared::keyexpr::RobotId;
use agile_shared::wire::{self, CmdRequest, Command, Header, WireMessage};
use agile_station::certs::{self, Role};
use std::path::Path;
use std::process::Command as Proc;
use std::time::Duration;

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
        (Role::Operator, "pendant-1"),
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
    let _edge = spawn_edge(
        &dir,
        "cell-a",
        &tls(&certs_dir, "cell-a"),
        &format!(
            "listen = [\"tls/127.0.0.1:{port}\"]\n[zenoh.access]\nstations = [\"station\"]\n\
             viewers = [\"viewer-1\"]\noperators = [\"pendant-1\"]"
        ),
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
    let answered = once_up(&station, &robot, Command::OpenGripper).await;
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
    assert_eq!(obeyed(&viewer, &robot, Command::EStop).await, None);

    // An operator e-stops the robot (its own `estop` key), and cannot command or reset it.
    let operator = open(&dialer(port, Some(tls(&certs_dir, "pendant-1")), "tls")).await;
    assert_eq!(obeyed(&operator, &robot, Command::Home).await, None);
    assert_eq!(obeyed(&operator, &robot, Command::EStop).await, Some(true));
    assert_eq!(obeyed(&operator, &robot, Command::Reset).await, None);
    assert!(
        states_seen(&operator, &robot).await > 20,
        "the operator reads telemetry"
    );
    // The station resets it (and may e-stop too).
    assert_eq!(obeyed(&station, &robot, Command::Home).await, Some(false));
    assert_eq!(obeyed(&station, &robot, Command::Reset).await, Some(true));
    assert_eq!(obeyed(&station, &robot, Command::EStop).await, Some(true));
    assert_eq!(obeyed(&station, &robot, Command::Reset).await, Some(true));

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
    for s in [station, viewer, operator, other, anon, plain, recorder, b] {
        s.close().await.unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
