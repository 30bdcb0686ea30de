//! System test: a fleet behind one router holds "only the station commands a cell". The router
//! runs the configuration `agile-station router-config` generates (router mode, mutual TLS,
//! default-deny access per certificate name) as a Zenoh session of its own; the edge is a
//! separate process, a client of it; every other party is a client with its own certificate:
//! - the station commands the cell and reads its telemetry through the router;
//! - a viewer reads and cannot command;
//! - another cell's valid certificate can neither command it nor forge its telemetry;
//! - a certificate of another CA is not let in at all.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::cell::{obeyed, once_up, open, spawn_edge, states_seen, tls};
use common::free_port;

use agile_shared::config::{AccessConfig, RouterSpec, ZenohConfig, ZenohMode};
use agile_shared::keyexpr::RobotId;
use agile_shared::wire::Command;
use agile_station::certs::{self, Role};
use std::path::Path;
use std::process::Command as Proc;
use std::time::Duration;

fn client(port: u16, tls: agile_shared::config::TlsConfig) -> ZenohConfig {
    ZenohConfig {
        mode: ZenohMode::Client,
        connect: vec![format!("tls/127.0.0.1:{port}")],
        tls: Some(tls),
        ..ZenohConfig::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn behind_the_router_only_the_station_commands_a_cell() {
    let dir = std::env::temp_dir().join(format!("agile-router-acl-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let certs_dir = dir.join("certs");
    certs::init(&certs_dir, "test-ca").unwrap();
    for (role, name) in [
        (Role::Router, "router"),
        (Role::Station, "station"),
        (Role::Viewer, "viewer-1"),
        (Role::Operator, "pendant-1"),
        (Role::Robot, "cell-a"),
        (Role::Robot, "cell-b"),
    ] {
        certs::issue(&certs_dir, role, name, &[], 30).unwrap();
    }
    let rogue_dir = dir.join("rogue");
    certs::init(&rogue_dir, "rogue-ca").unwrap();
    certs::issue(&rogue_dir, Role::Station, "station", &[], 30).unwrap();

    // The router, as generated for this fleet.
    let port = free_port();
    let spec = RouterSpec {
        listen: vec![format!("tls/127.0.0.1:{port}")],
        tls: tls(&certs_dir, "router"),
        access: AccessConfig {
            stations: vec!["station".into()],
            robots: vec!["cell-a".into(), "cell-b".into()],
            viewers: vec!["viewer-1".into()],
            operators: vec!["pendant-1".into()],
            ..AccessConfig::default()
        },
    };
    spec.validate().unwrap();
    let router_cfg = zenoh::Config::from_json5(&spec.zenohd_config().to_string()).unwrap();
    let _router = zenoh::open(router_cfg).await.unwrap();

    // The cell: a client of the router, with its own certificate.
    let _edge = spawn_edge(
        &dir,
        "cell-a",
        &tls(&certs_dir, "cell-a"),
        &format!("mode = \"client\"\nconnect = [\"tls/127.0.0.1:{port}\"]"),
    );
    let robot = RobotId::new("cell-a").unwrap();

    // The station: commands once the edge is up (it loads its model first), reads telemetry.
    let station = open(&client(port, tls(&certs_dir, "station"))).await;
    let answered = once_up(&station, &robot, Command::OpenGripper).await;
    assert_eq!(answered, Some(true), "the station commands the cell");
    assert!(
        states_seen(&station, &robot).await > 20,
        "the station reads telemetry"
    );

    // A viewer reads, and is not answered.
    let viewer = open(&client(port, tls(&certs_dir, "viewer-1"))).await;
    assert!(
        states_seen(&viewer, &robot).await > 20,
        "the viewer reads telemetry"
    );
    assert_eq!(obeyed(&viewer, &robot, Command::Home).await, None);
    assert_eq!(obeyed(&viewer, &robot, Command::EStop).await, None);

    // An operator through the router: e-stops any cell, commands none; the station resets.
    let operator = open(&client(port, tls(&certs_dir, "pendant-1"))).await;
    assert_eq!(obeyed(&operator, &robot, Command::Home).await, None);
    assert_eq!(obeyed(&operator, &robot, Command::EStop).await, Some(true));
    assert_eq!(obeyed(&operator, &robot, Command::Reset).await, None);
    assert_eq!(obeyed(&station, &robot, Command::Reset).await, Some(true));

    // Another cell's valid certificate: no command reaches cell-a, and what it publishes
    // under cell-a's id reaches nobody.
    let other = open(&client(port, tls(&certs_dir, "cell-b"))).await;
    assert_eq!(obeyed(&other, &robot, Command::Home).await, None);
    assert_eq!(obeyed(&other, &robot, Command::EStop).await, None);
    let heard = station
        .declare_subscriber("agile/robot/cell-b/**")
        .await
        .unwrap();
    let forged = station
        .declare_subscriber("agile/robot/cell-a/event")
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_secs(1)).await;
    for _ in 0..5 {
        other
            .put("agile/robot/cell-a/event", "forged")
            .await
            .unwrap();
        other.put("agile/robot/cell-b/event", "own").await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut own = 0;
    while let Ok(Some(_)) = heard.try_recv() {
        own += 1;
    }
    let mut fake = 0;
    while let Ok(Some(s)) = forged.try_recv() {
        fake += usize::from(s.payload().to_bytes().as_ref() == b"forged");
    }
    assert_eq!(own, 5, "cell-b's own messages reach the station");
    assert_eq!(fake, 0, "cell-b's messages under cell-a's id are dropped");

    // A certificate of another CA, even named "station": refused at the handshake.
    let rogue = zenoh::open(
        agile_station::serve::zenoh_config(&ZenohConfig {
            connect_timeout_s: Some(2.0),
            ..client(port, {
                let mut t = tls(&rogue_dir, "station");
                t.ca = certs_dir.join(certs::CA_CERT);
                t
            })
        })
        .unwrap(),
    )
    .await;
    assert!(rogue.is_err(), "a rogue CA's certificate joined the router");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_compose_stacks_router_config_is_what_router_config_generates_for_it() {
    let out = Proc::new(Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-station"))
        .args([
            "router-config",
            "--station",
            "station",
            "--robot",
            "cell-1,cell-2",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docker/config/router.json5"),
    )
    .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        committed,
        "regenerate: agile-station router-config --station station --robot cell-1,cell-2 \
         --out docker/config/router.json5"
    );
    // A router without a station, or with a plain endpoint, is refused by name.
    let bad = Proc::new(Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-station"))
        .args([
            "router-config",
            "--station",
            "station",
            "--listen",
            "tcp/[::]:7447",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("router.listen[0]"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
