//! `agile-edge run` as a separate process and Zenoh peer on loopback, seen from a second peer:
//! the liveliness token, 50 Hz state with unbroken sequence numbers, anchors, JPEG frames,
//! metrics, and the `cmd` queryable (bad requests refused, a task started, the e-stop acting
//! within one control period, reset) — then a clean shutdown that withdraws the token.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorMsg, CameraFrameMeta, CmdReply, Command, EventKind, EventMsg, MetricsMsg,
    RobotMode, StateMsg, WireMessage,
};
use std::time::{Duration, Instant};
use zenoh::sample::SampleKind;
use zenoh::Session;

mod common {
    pub mod edge_proc;
}
use common::edge_proc::{free_port, peer, start_edge, wait_exit, Edge, MODEL};

const ROBOT: &str = "rt-test";

fn start(dir: &std::path::Path, port: u16) -> Edge {
    let cfg = format!(
        r#"robot_id = "{ROBOT}"
[perception]
model = "{MODEL}"
[telemetry]
camera_jpeg_hz = 5.0
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
multicast_scouting = false
[backend]
sim_seed = 3
"#
    );
    start_edge(dir, &cfg, &["--duration-s", "90"])
}

async fn cmd(s: &Session, robot: &RobotId, command: Command) -> CmdReply {
    agile_edge::net::client::command(s, robot, command, Duration::from_secs(5))
        .await
        .unwrap()
}

async fn start_task(s: &Session, robot: &RobotId, part: &str, goal_xy_m: [f64; 2]) -> CmdReply {
    let command = Command::StartTask {
        part: part.into(),
        goal_xy_m,
        goal_yaw_rad: 0.0,
        place_face: None,
    };
    cmd(s, robot, command).await
}

async fn raw_cmd(s: &Session, robot: &RobotId, payload: Vec<u8>) -> CmdReply {
    let replies = s
        .get(robot.key(Topic::Cmd))
        .payload(payload)
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let r = replies.recv_async().await.expect("a reply");
    let sample = r.into_result().expect("an ok reply");
    wire::decode(&sample.payload().to_bytes()).unwrap()
}

/// Receives from `sub` until `done` holds of what arrived, for at most `secs`.
async fn collect<T: WireMessage>(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    secs: f64,
    mut done: impl FnMut(&[T]) -> bool,
) -> Vec<T> {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let mut out = Vec::new();
    while Instant::now() < end && !done(&out) {
        let left = end.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, sub.recv_async()).await {
            Ok(Ok(s)) => out.push(wire::decode::<T>(&s.payload().to_bytes()).unwrap()),
            _ => break,
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_edge_serves_telemetry_and_commands_over_zenoh() {
    let dir = std::env::temp_dir().join(format!("agile-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let mut edge = start(&dir, port);
    let robot = RobotId::new(ROBOT).unwrap();
    let s = peer(port).await;

    // The token appears.
    let alive = s
        .liveliness()
        .declare_subscriber(agile_shared::keyexpr::all_alive())
        .history(true)
        .await
        .unwrap();
    let token = tokio::time::timeout(Duration::from_secs(30), alive.recv_async())
        .await
        .expect("the edge's liveliness token within 30 s")
        .unwrap();
    assert_eq!(token.kind(), SampleKind::Put);
    assert_eq!(token.key_expr().as_str(), robot.key(Topic::Alive));

    let states = s.declare_subscriber(robot.key(Topic::State)).await.unwrap();
    let anchors = s
        .declare_subscriber(robot.key(Topic::Anchor))
        .await
        .unwrap();
    let frames = s
        .declare_subscriber(robot.key(Topic::CameraColor))
        .await
        .unwrap();
    let metrics = s
        .declare_subscriber(robot.key(Topic::Metrics))
        .await
        .unwrap();
    let events = s.declare_subscriber(robot.key(Topic::Event)).await.unwrap();

    // State: a run of consecutive sequence numbers, stamps one control period apart.
    let st: Vec<StateMsg> = collect(&states, 10.0, |v: &[StateMsg]| v.len() >= 50).await;
    assert!(st.len() >= 50, "{} states", st.len());
    let mut dts: Vec<u64> = Vec::new();
    for w in st.windows(2) {
        assert_eq!(w[1].header.seq, w[0].header.seq + 1, "no state lost");
        let dt = w[1].header.stamp_ns - w[0].header.stamp_ns;
        // A VM can stall a cycle by tens of ms (docs/control-timing.md); none goes backwards.
        // A wake-up late by most of a period is followed by a cycle on the next absolute
        // deadline, so two stamps can be well under a period apart (0.17 ms was seen): the
        // loop keeps its deadlines rather than its spacing (servo::timing::run_deadline_loop).
        assert!((1..200_000_000).contains(&dt), "stamps {dt} ns apart");
        dts.push(dt);
    }
    dts.sort_unstable();
    let median = dts[dts.len() / 2];
    assert!(
        (18_000_000..22_000_000).contains(&median),
        "one control period apart: median {median} ns"
    );
    assert!(st.iter().all(|m| m.mode == RobotMode::Idle));

    // Anchors from the real model on the rendered table, with the model's version.
    let an: Vec<AnchorMsg> = collect(&anchors, 10.0, |v: &[AnchorMsg]| v.len() >= 5).await;
    assert!(an.len() >= 5);
    assert!(an.iter().all(|a| a.model_version == "anchor-base-5"));
    assert!(an.iter().any(|a| a.detection.is_some()), "the part is seen");

    // A JPEG colour frame with its metadata in the attachment.
    let f = tokio::time::timeout(Duration::from_secs(10), frames.recv_async())
        .await
        .unwrap()
        .unwrap();
    let jpeg = f.payload().to_bytes();
    assert_eq!(&jpeg[..2], &[0xFF, 0xD8], "JPEG start-of-image");
    let meta: CameraFrameMeta = wire::decode(&f.attachment().unwrap().to_bytes()).unwrap();
    assert_eq!((meta.width, meta.height), (640, 480));
    assert_eq!(meta.encoding, "jpeg");

    // Metrics count control cycles.
    let m: Vec<MetricsMsg> = collect(&metrics, 5.0, |v: &[MetricsMsg]| {
        v.iter().any(|m| m.control.cycles > 0)
    })
    .await;
    let m = m.iter().find(|m| m.control.cycles > 0).expect("metrics");
    assert_eq!(m.control.rate_hz, 50.0);
    assert!(m.perception.frames > 0 && m.model_version == "anchor-base-5");

    // Bad requests are refused with a reason, and the agent keeps running.
    let r = raw_cmd(&s, &robot, b"{not json".to_vec()).await;
    assert!(!r.ok && r.detail.contains("cmd message"), "{}", r.detail);
    let mut extra: serde_json::Value = serde_json::from_slice(
        &wire::encode(&wire::CmdRequest {
            header: wire::Header {
                schema: 1,
                stamp_ns: 0,
                seq: 0,
            },
            command: Command::Stop,
        })
        .unwrap(),
    )
    .unwrap();
    extra["command"]["force"] = true.into();
    let r = raw_cmd(&s, &robot, serde_json::to_vec(&extra).unwrap()).await;
    assert!(
        !r.ok && r.detail == "refused: unknown field `command.force`",
        "{}",
        r.detail
    );
    let r = start_task(&s, &robot, &"p".repeat(100_000), [0.45, 0.0]).await;
    assert!(
        !r.ok && r.detail.contains("a cmd request is at most 4096") && r.detail.len() < 100,
        "{}",
        r.detail
    );
    // A wildcard reaches every robot: refused with an error, and not acted on.
    let home = wire::encode(&wire::CmdRequest {
        header: wire::Header {
            schema: 1,
            stamp_ns: 0,
            seq: 0,
        },
        command: Command::Home,
    })
    .unwrap();
    let replies = s
        .get("agile/robot/*/cmd")
        .payload(home)
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let err = replies
        .recv_async()
        .await
        .expect("an answer to the wildcard")
        .into_result()
        .expect_err("refused");
    let why = String::from_utf8_lossy(&err.payload().to_bytes()).into_owned();
    assert!(
        why.contains("wildcard") && why.contains(&robot.key(Topic::Cmd)),
        "{why}"
    );
    let r = start_task(&s, &robot, "no-such-part", [0.45, 0.0]).await;
    assert!(!r.ok && r.detail.contains("unknown part"), "{}", r.detail);
    assert!(r.detail.contains("did-000..did-126"), "{}", r.detail);
    // The operator puts a part down without a task: a known one (either face: the pose the
    // task below would have drawn itself), then an unknown one.
    let place = |part: &str| Command::PlacePart {
        part: part.into(),
        face: None,
    };
    let r = cmd(&s, &robot, place("did-032")).await;
    assert!(r.ok && r.detail == "did-032 put down", "{}", r.detail);
    let r = cmd(&s, &robot, place("no-such-part")).await;
    assert!(!r.ok && r.detail.contains("unknown part"), "{}", r.detail);
    let r = start_task(&s, &robot, "did-032", [3.0, 0.0]).await;
    assert!(
        !r.ok && r.detail.contains("outside the workspace"),
        "{}",
        r.detail
    );

    // A task starts: the started event, then phases.
    let r = start_task(&s, &robot, "did-032", [0.45, 0.0]).await;
    assert!(r.ok, "{}", r.detail);
    // Right behind it, before any state shows it running: a second task and homing are busy,
    // not accepted and dropped.
    let r = start_task(&s, &robot, "did-032", [0.45, 0.0]).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);
    let r = cmd(&s, &robot, Command::Home).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);
    // Nothing is put down under a running task.
    let r = cmd(&s, &robot, place("did-032")).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);
    let ev: Vec<EventMsg> = collect(&events, 15.0, |v: &[EventMsg]| {
        v.iter()
            .any(|e| matches!(&e.event, EventKind::Phase { phase, .. } if phase != "start"))
    })
    .await;
    // The first event after the put-down's own `command` event.
    let first = ev
        .iter()
        .find(
            |e| !matches!(&e.event, EventKind::Command { command, .. } if command == "place_part"),
        )
        .expect("events");
    assert!(
        matches!(&first.event, EventKind::TaskStarted { task_id: 1, part } if part == "did-032"),
        "{first:?}"
    );
    assert!(
        ev.iter()
            .any(|e| matches!(&e.event, EventKind::Phase { .. })),
        "{ev:?}"
    );
    // Every accepted command is an event, with the key it was asked on.
    assert!(
        ev.iter().any(|e| matches!(&e.event,
            EventKind::Command { command, via, .. }
                if command == "start_task" && *via == robot.key(Topic::Cmd))),
        "{ev:?}"
    );

    // The gripper is not the operator's while a task runs.
    let r = cmd(&s, &robot, Command::OpenGripper).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);
    // Nor is the controller's recovery.
    let unlock = Command::Recover {
        action: agile_shared::wire::RecoverAction::UnlockProtectiveStop,
    };
    let r = cmd(&s, &robot, unlock).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);
    let r = cmd(&s, &robot, Command::Home).await;
    assert!(!r.ok && r.detail.contains("busy"), "{}", r.detail);

    // E-stop: every state the controller stamps after the command was handled is stopped.
    let r = cmd(&s, &robot, Command::EStop).await;
    assert!(r.ok);
    let handled_ns = r.header.stamp_ns;
    let st: Vec<StateMsg> = collect(&states, 10.0, |v: &[StateMsg]| {
        v.iter().filter(|m| m.header.stamp_ns > handled_ns).count() >= 50
    })
    .await;
    let after: Vec<&StateMsg> = st
        .iter()
        .filter(|m| m.header.stamp_ns > handled_ns)
        .collect();
    assert!(after.len() >= 50);
    assert!(
        after.iter().all(|m| m.mode == RobotMode::EmergencyStop),
        "a state after the e-stop was not stopped"
    );
    let last = after.last().unwrap();
    let speed = last.qd_rad_s.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 1e-3, "the arm came to rest: |qd| = {speed}");
    let ev: Vec<EventMsg> = collect(&events, 5.0, |v: &[EventMsg]| {
        v.iter()
            .any(|e| matches!(&e.event, EventKind::Outcome { outcome, .. } if outcome == "stopped"))
    })
    .await;
    assert!(
        ev.iter().any(
            |e| matches!(&e.event, EventKind::Fault { detail, .. } if detail.contains("e-stop"))
        ),
        "{ev:?}"
    );
    // Every accepted command is an event, with the key it came on: the e-stop's own.
    assert!(
        ev.iter().any(|e| matches!(&e.event,
            EventKind::Command { command, via, .. }
                if command == "e_stop" && *via == robot.key(Topic::EStop))),
        "{ev:?}"
    );

    // No task and no homing while stopped; reset returns to idle.
    let r = start_task(&s, &robot, "did-032", [0.45, 0.0]).await;
    assert!(!r.ok && r.detail.contains("reset"), "{}", r.detail);
    let r = cmd(&s, &robot, Command::Home).await;
    assert!(!r.ok && r.detail.contains("reset"), "{}", r.detail);
    let r = cmd(&s, &robot, Command::Reset).await;
    assert!(r.ok);
    let st: Vec<StateMsg> = collect(&states, 5.0, |v: &[StateMsg]| {
        v.iter().any(|m| m.mode == RobotMode::Idle)
    })
    .await;
    assert!(st.iter().any(|m| m.mode == RobotMode::Idle));
    let r = cmd(&s, &robot, Command::OpenGripper).await;
    assert!(r.ok, "{}", r.detail);
    // Homing from where the e-stop left the arm: running, then idle at the home joints.
    let r = cmd(&s, &robot, Command::Home).await;
    assert!(r.ok, "{}", r.detail);
    let sent_ns = r.header.stamp_ns;
    let st: Vec<StateMsg> = collect(&states, 30.0, |v: &[StateMsg]| {
        v.iter()
            .any(|m| m.header.stamp_ns > sent_ns + 200_000_000 && m.mode == RobotMode::Idle)
    })
    .await;
    assert!(
        st.iter()
            .any(|m| m.header.stamp_ns > sent_ns && m.mode == RobotMode::Running),
        "homing shows as running"
    );
    let home = agile_shared::config::TaskConfig::default().home_q_rad;
    let at_rest = st.last().unwrap();
    let off: f64 = at_rest
        .q_rad
        .iter()
        .zip(&home)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(off < 0.01, "at home within 0.01 rad per joint: {off}");

    // SIGINT (Ctrl-C): a clean stop that withdraws the token.
    // SAFETY: kill(2) on our own child's pid; no memory is touched.
    unsafe {
        libc::kill(edge.0.id() as i32, libc::SIGINT);
    }
    let gone = tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let t = alive.recv_async().await.unwrap();
            if t.kind() == SampleKind::Delete {
                return t;
            }
        }
    })
    .await
    .expect("the token is withdrawn");
    assert_eq!(gone.key_expr().as_str(), robot.key(Topic::Alive));
    assert!(
        wait_exit(&mut edge.0, 20.0).success(),
        "the edge exits cleanly on SIGINT"
    );
    s.close().await.unwrap();
}
