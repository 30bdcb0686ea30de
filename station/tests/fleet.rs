//! The fleet load test, small: four synthetic cells at a real cell's rates through one router
//! (mutual TLS, the generated access policy) to one `agile-station serve` process. Every message
//! published reaches the recordings; the figures at 32 cells and beyond are the example's
//! (docs/fleet.md), not asserted here.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_station::fleet_bench::{run, FleetOptions};
use common::test_dir;
use std::path::PathBuf;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_cells_through_one_router_lose_nothing_on_the_way_to_the_recordings() {
    let secs = 6.0;
    let r = run(&FleetOptions {
        cells: 4,
        duration: Duration::from_secs_f64(secs),
        dir: test_dir("fleet"),
        station_bin: PathBuf::from(env!("CARGO_BIN_EXE_agile-station")),
    })
    .await
    .unwrap();
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert_eq!(r.files, 4, "one session file per cell");
    assert_eq!(
        r.lost, 0,
        "published {:?}, recorded {:?}",
        r.published, r.recorded
    );
    assert_eq!(r.recorder_gaps, 0);
    assert_eq!(r.recorded, r.published);
    // The rates of a real cell: 50 Hz state, 10 Hz anchors, 2 Hz frames, 1 Hz metrics (each at
    // least 80 % of nominal over the run: a busy host delays ticks, it does not invent them).
    let per_cell = |t: &str| r.published[t] as f64 / 4.0 / r.duration_s;
    for (t, hz) in [
        ("state", 50.0),
        ("anchor", 10.0),
        ("camera/color", 2.0),
        ("metrics", 1.0),
    ] {
        assert!(
            per_cell(t) >= 0.8 * hz && per_cell(t) <= 1.2 * hz,
            "{t}: {:.1} Hz",
            per_cell(t)
        );
    }
    let [p50, p99, max] = r.state_latency_ms;
    assert!(
        p50.is_finite() && p50 >= 0.0 && p50 <= p99 && p99 <= max,
        "{:?}",
        r.state_latency_ms
    );
    assert!(r.station_rss_mib > 0.0, "{r:?}");
}
