//! Soft sync's rejections on the wire: `agile-edge run` on a simulated camera whose clock runs
//! 500 ms ahead of the agent's (far past `perception.sync_eps_ms`), seen from a second peer — the
//! model still runs on every frame (anchors are published, as what it saw), and the metrics
//! count every one of them as rejected by soft sync.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, AnchorMsg, MetricsMsg};
use std::time::{Duration, Instant};

mod common {
    pub mod edge_proc;
}
use common::edge_proc::{free_port, peer, start_edge, wait_alive, MODEL};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_past_eps_sync_are_rejected_and_counted_in_the_metrics() {
    let dir = std::env::temp_dir().join(format!("agile-sync-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let cfg = format!(
        "robot_id = \"skewed\"\n[perception]\nmodel = \"{MODEL}\"\n[zenoh]\n\
         listen = [\"tcp/127.0.0.1:{port}\"]\nmulticast_scouting = false\n\
         [backend]\nsim_seed = 3\nsim_camera_clock_offset_ms = 500.0\n"
    );
    let _edge = start_edge(&dir, &cfg, &["--duration-s", "60"]);
    let robot = RobotId::new("skewed").unwrap();
    let s = peer(port).await;
    wait_alive(&s, &robot).await;
    let anchors = s
        .declare_subscriber(robot.key(Topic::Anchor))
        .await
        .unwrap();
    let metrics = s
        .declare_subscriber(robot.key(Topic::Metrics))
        .await
        .unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    let mut last = None;
    while Instant::now() < end {
        let Ok(Ok(m)) = tokio::time::timeout(Duration::from_secs(3), metrics.recv_async()).await
        else {
            break;
        };
        let m: MetricsMsg = wire::decode(&m.payload().to_bytes()).unwrap();
        let enough = m.perception.frames >= 20;
        last = Some(m);
        if enough {
            break;
        }
    }
    let m = last.expect("metrics");
    assert!(m.perception.frames >= 20, "{:?}", m.perception);
    // Frames are paired after they are rendered, with the states queued meanwhile: a frame
    // whose render and inference the host stalls for about the offset finds a state near its
    // skewed stamp. With 50 ms a loaded CI host paired 13 of 25 that way; with 500 ms all but
    // such rare frames are rejected.
    assert!(
        m.perception.sync_rejections * 10 >= m.perception.frames * 9,
        "frames rejected: {:?}",
        m.perception
    );
    let mut n = 0;
    while let Ok(Some(a)) = anchors.try_recv() {
        wire::decode::<AnchorMsg>(&a.payload().to_bytes()).unwrap();
        n += 1;
    }
    assert!(n >= 10, "the model ran: {n} anchors");
    s.close().await.unwrap();
}
