//! The control rate is a tested dimension: `agile-edge run --auto-task --duration-s` at 50 Hz
//! and at 500 Hz (the UR e-Series RTDE rate), seen from a second peer. At each rate the state
//! stream keeps its configured decimation of the control rate, anchors keep the perception rate,
//! metrics come at 1 Hz, and the run ends within a second of its duration with its report.
//!
//! `--auto-task` matters: its own subscriber sits in the edge's session, where a full one once
//! blocked the link's `put` at 500 Hz until the run overran its duration (issue 35).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, AnchorMsg, Header, MetricsMsg, StateMsg, WireMessage};
use std::time::{Duration, Instant};
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

mod common {
    pub mod edge_proc;
}
use common::edge_proc::{free_port, peer, start_edge, wait_alive, wait_exit, MODEL};

/// How long each run is asked to last (s).
const DURATION_S: f64 = 12.0;
/// How long the peer listens after the edge appears (s): the run's middle and most of its end.
const LISTEN_S: f64 = 10.0;

type Sub = Subscriber<RingChannelHandler<Sample>>;

/// A subscriber that never holds up the peer's receiving: it keeps far more than a run sends.
async fn subscribe(s: &Session, key: String) -> Sub {
    s.declare_subscriber(key)
        .with(RingChannel::new(20_000))
        .await
        .unwrap()
}

/// Everything `sub` holds now, decoded.
fn drain<T: WireMessage>(sub: &Sub) -> Vec<T> {
    let mut out = Vec::new();
    while let Ok(Some(s)) = sub.try_recv() {
        out.push(wire::decode::<T>(&s.payload().to_bytes()).unwrap());
    }
    out
}

/// The median gap (s) between messages one sequence number apart: the rate the edge published
/// at, whatever the network or a pause in the stream (a part in the fingers hides it from the
/// camera) did to arrivals.
fn median_gap_s(headers: &[&Header]) -> f64 {
    let mut gaps: Vec<u64> = headers
        .windows(2)
        .filter(|w| w[1].seq == w[0].seq + 1)
        .map(|w| w[1].stamp_ns - w[0].stamp_ns)
        .collect();
    assert!(
        gaps.len() >= 3,
        "too few consecutive messages: {}",
        gaps.len()
    );
    gaps.sort_unstable();
    gaps[gaps.len() / 2] as f64 / 1e9
}

/// Asserts that every message is newer than the one before it.
fn in_order(headers: &[&Header], what: &str) {
    for w in headers.windows(2) {
        assert!(
            w[1].seq > w[0].seq,
            "{what}: seq {} after {}",
            w[1].seq,
            w[0].seq
        );
    }
}

async fn run_at(rate_hz: f64, state_decimation: u32) {
    let dir = std::env::temp_dir().join(format!("agile-rates-{}-{}", std::process::id(), rate_hz));
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let robot_id = format!("rates-{rate_hz:.0}");
    let cfg = format!(
        r#"robot_id = "{robot_id}"
[control]
rate_hz = {rate_hz:.1}
[perception]
model = "{MODEL}"
rate_hz = 10.0
[telemetry]
state_decimation = {state_decimation}
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
multicast_scouting = false
[backend]
sim_seed = 3
"#
    );
    let report = dir.join("report.json");
    let duration = format!("{DURATION_S}");
    let mut edge = start_edge(
        &dir,
        &cfg,
        &[
            "--duration-s",
            &duration,
            "--auto-task",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let robot = RobotId::new(&robot_id).unwrap();
    let s = peer(port).await;
    wait_alive(&s, &robot).await;
    // The run's clock started as the edge began serving, just before its token reached us.
    let appeared = Instant::now();
    let states = subscribe(&s, robot.key(Topic::State)).await;
    let anchors = subscribe(&s, robot.key(Topic::Anchor)).await;
    let metrics = subscribe(&s, robot.key(Topic::Metrics)).await;
    tokio::time::sleep(Duration::from_secs_f64(LISTEN_S)).await;
    let st: Vec<StateMsg> = drain(&states);
    let an: Vec<AnchorMsg> = drain(&anchors);
    let me: Vec<MetricsMsg> = drain(&metrics);

    let status = tokio::task::block_in_place(|| wait_exit(&mut edge.0, 10.0));
    let lasted = appeared.elapsed().as_secs_f64();
    assert!(status.success(), "{rate_hz} Hz: the edge exits cleanly");
    assert!(
        (DURATION_S - 1.0..=DURATION_S + 1.0).contains(&lasted),
        "{rate_hz} Hz: asked for {DURATION_S} s, the edge ran {lasted:.2} s after it appeared"
    );

    // State: every `state_decimation`-th control cycle, and all of it delivered.
    let h: Vec<&Header> = st.iter().map(|m| &m.header).collect();
    in_order(&h, "state");
    let span = h.last().unwrap().seq - h[0].seq + 1;
    assert!(
        st.len() as f64 >= 0.95 * span as f64,
        "{rate_hz} Hz: {} of {span} states arrived",
        st.len()
    );
    let want_s = f64::from(state_decimation) / rate_hz;
    let gap = median_gap_s(&h);
    assert!(
        (gap - want_s).abs() <= 0.05 * want_s,
        "{rate_hz} Hz, every {state_decimation}: states {gap:.5} s apart, not {want_s:.5} s"
    );
    // Over the whole listen, not only the median: a stalled link shows here (the loop itself
    // skips a period after a miss, which a VM's steal causes: the exact count is below).
    let published_hz =
        (span - 1) as f64 * 1e9 / (h.last().unwrap().stamp_ns - h[0].stamp_ns) as f64;
    assert!(
        published_hz >= 0.5 / want_s,
        "{rate_hz} Hz: states published at {published_hz:.1} Hz, want {:.1}",
        1.0 / want_s
    );

    // Anchors at the perception rate.
    let h: Vec<&Header> = an.iter().map(|m| &m.header).collect();
    in_order(&h, "anchor");
    let gap = median_gap_s(&h);
    assert!(
        (0.09..=0.115).contains(&gap),
        "{rate_hz} Hz: anchors {gap:.3} s apart, not 0.1 s"
    );
    assert!(
        an.len() >= 30,
        "{rate_hz} Hz: {} anchors in {LISTEN_S} s",
        an.len()
    );

    // Metrics once a second, counting the configured rate.
    let h: Vec<&Header> = me.iter().map(|m| &m.header).collect();
    in_order(&h, "metrics");
    assert!(
        me.len() as f64 >= LISTEN_S - 2.0,
        "{rate_hz} Hz: {} metrics in {LISTEN_S} s",
        me.len()
    );
    let gap = median_gap_s(&h);
    assert!(
        (0.95..=1.05).contains(&gap),
        "{rate_hz} Hz: metrics {gap:.3} s apart"
    );
    // (A message sent before the loop's first window closed carries zeros.)
    assert!(me
        .iter()
        .filter(|m| m.control.cycles > 0)
        .all(|m| m.control.rate_hz == rate_hz));

    // The report was written and counts what was sent.
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["control"]["rate_hz"].as_f64(), Some(rate_hz));
    let sent = r["published"]["state"].as_u64().unwrap();
    assert!(
        sent > span,
        "{rate_hz} Hz: the report counts {sent} states, {span} were seen"
    );
    // One state published per `state_decimation` control cycles, none lost on the way out;
    // the loop runs on for the moments between the link's last flush and the agent's stop.
    let cycles = r["control"]["cycles"].as_u64().unwrap();
    let want = cycles.div_ceil(u64::from(state_decimation));
    let after_link = (0.2 * rate_hz) as u64 / u64::from(state_decimation);
    assert!(
        sent <= want && want - sent <= after_link,
        "{rate_hz} Hz, every {state_decimation}: {sent} states published for {cycles} cycles"
    );
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_keeps_its_rates_and_the_run_its_duration_at_50_and_500_hz() {
    // One after the other: two edges at once would share this machine's two cores.
    run_at(50.0, 2).await;
    run_at(500.0, 1).await;
}
