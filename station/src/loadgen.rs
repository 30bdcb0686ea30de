//! Synthetic cells for fleet load tests. Each is a Zenoh session of its own that holds a
//! robot's liveliness token and publishes what a real cell publishes, at a real cell's rates
//! and sizes — state at 50 Hz, anchors at 10 Hz, metrics at 1 Hz, a 640×480 JPEG of a rendered
//! part at 2 Hz — every message stamped when it is published and numbered per topic, so a
//! recorder's losses (sequence gaps) and the one-way latency (receive time − stamp) can be
//! measured. Nothing is simulated: 32 rendering cells do not fit two cores; what is measured is
//! the network path and the station, not the cells.

use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorDetection, AnchorMsg, CameraFrameMeta, ControlStats, Face, GripperState, Header,
    MetricsMsg, PerceptionStats, Pose, RobotMode, StateMsg, WireMessage, Wrench,
};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The control period of a cell (50 Hz).
pub const STATE_PERIOD: Duration = Duration::from_millis(20);
/// Anchors every 5th state (10 Hz), a JPEG every 25th (2 Hz), metrics every 50th (1 Hz).
pub const ANCHOR_EVERY: u64 = 5;
/// See [`ANCHOR_EVERY`].
pub const CAMERA_EVERY: u64 = 25;
/// See [`ANCHOR_EVERY`].
pub const METRICS_EVERY: u64 = 50;

/// Why a synthetic cell stopped early.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A Zenoh declaration or put failed.
    #[error("cell {robot}: {what}: {detail}")]
    Zenoh {
        /// The cell.
        robot: String,
        /// What was being done.
        what: &'static str,
        /// Zenoh's reason.
        detail: String,
    },
    /// A message could not be encoded.
    #[error("cell {robot}: encoding a message")]
    Encode {
        /// The cell.
        robot: String,
        /// The codec's reason.
        #[source]
        source: wire::WireError,
    },
}

/// What one cell published.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Published {
    /// State messages.
    pub state: u64,
    /// Anchor messages.
    pub anchor: u64,
    /// Camera frames.
    pub camera: u64,
    /// Metrics messages.
    pub metrics: u64,
    /// Ticks that came a whole period or more late (the load generator's own lag).
    pub late_ticks: u64,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn header<T: WireMessage>(seq: u64) -> Header {
    Header {
        schema: T::SCHEMA,
        stamp_ns: now_ns(),
        seq,
    }
}

/// A state as a cell at rest holding nothing sends it (the values' size is what matters).
fn state(seq: u64, t: f64) -> StateMsg {
    let q = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911].map(|v: f64| v + 1e-3 * t.sin());
    StateMsg {
        header: header::<StateMsg>(seq),
        q_rad: q,
        qd_rad_s: [1e-3 * t.cos(); 6],
        q_cmd_rad: q,
        tcp: Pose {
            position_m: [0.45, 0.0, 0.3],
            orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        },
        wrench: Wrench {
            force_n: [0.1, -0.2, 9.5],
            torque_nm: [0.01, 0.02, 0.0],
        },
        gripper: GripperState {
            width_mm: 85.0,
            force_n: 100.0,
            object_detected: false,
        },
        mode: RobotMode::Idle,
    }
}

fn anchor(seq: u64) -> AnchorMsg {
    AnchorMsg {
        header: header::<AnchorMsg>(seq),
        detection: Some(AnchorDetection {
            class: Face::Back,
            anchor_px: [331.5, 214.25],
            confidence: 0.91,
            world_point_m: Some([0.47, -0.03, 0.012]),
            tangent: Some([0.71, 0.70, 0.0]),
            yaw_rad: Some(0.42),
        }),
        t_inf_us: 5_100,
        model_version: "anchor-base-5".into(),
    }
}

fn metrics(seq: u64, uptime_s: f64, frames: u64) -> MetricsMsg {
    MetricsMsg {
        header: header::<MetricsMsg>(seq),
        control: ControlStats {
            rate_hz: 50.0,
            cycles: seq * 50,
            period_error_p50_us: 40.0,
            period_error_p99_us: 700.0,
            period_error_max_us: 1500.0,
            deadline_misses: 0,
        },
        perception: PerceptionStats {
            t_inf_p50_ms: 5.1,
            t_inf_p99_ms: 6.3,
            frames,
            sync_rejections: 0,
            execution_provider: Some(agile_shared::config::ExecutionProvider::Cpu),
        },
        model_version: "anchor-base-5".into(),
        uptime_s,
        shadow: None,
    }
}

/// Runs one synthetic cell as `robot` on `session` for `duration`; `jpeg` is the frame it
/// sends (a 640×480 JPEG). Returns what it published.
pub async fn run_cell(
    session: zenoh::Session,
    robot: RobotId,
    jpeg: std::sync::Arc<Vec<u8>>,
    duration: Duration,
) -> Result<Published, LoadError> {
    let id = robot.to_string();
    let z = |what: &'static str| {
        let id = id.clone();
        move |e: zenoh::Error| LoadError::Zenoh {
            robot: id,
            what,
            detail: e.to_string(),
        }
    };
    let enc = |e| LoadError::Encode {
        robot: id.clone(),
        source: e,
    };
    let token = session
        .liveliness()
        .declare_token(robot.key(Topic::Alive))
        .await
        .map_err(z("declaring the liveliness token"))?;
    // As the edge's link declares them (edge/src/net/link/mod.rs): blocking, so nothing is dropped
    // at a full queue.
    let publisher = |t: Topic| {
        session
            .declare_publisher(robot.key(t))
            .congestion_control(zenoh::qos::CongestionControl::Block)
    };
    let (p_state, p_anchor, p_camera, p_metrics) = (
        publisher(Topic::State)
            .await
            .map_err(z("declaring a publisher"))?,
        publisher(Topic::Anchor)
            .await
            .map_err(z("declaring a publisher"))?,
        publisher(Topic::CameraColor)
            .await
            .map_err(z("declaring a publisher"))?,
        publisher(Topic::Metrics)
            .await
            .map_err(z("declaring a publisher"))?,
    );
    // Publish once the station's subscriptions have reached this session: what a publisher
    // sends before it knows of a subscriber is routed nowhere, which is the start-up's doing,
    // not the path's that is measured.
    let route_wait = tokio::time::Instant::now() + Duration::from_secs(10);
    for p in [&p_state, &p_anchor, &p_camera, &p_metrics] {
        loop {
            let m = p
                .matching_status()
                .await
                .map_err(z("asking for matching subscribers"))?;
            if m.matching() {
                break;
            }
            if tokio::time::Instant::now() >= route_wait {
                return Err(LoadError::Zenoh {
                    robot: id.clone(),
                    what: "waiting for the station's subscription",
                    detail: format!("none matched {} within 10 s", p.key_expr()),
                });
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    let mut out = Published::default();
    let mut tick = tokio::time::interval(STATE_PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let start = tokio::time::Instant::now();
    let mut k = 0u64;
    while start.elapsed() < duration {
        let at = tick.tick().await;
        if at.elapsed() >= STATE_PERIOD {
            out.late_ticks += 1;
        }
        let t = start.elapsed().as_secs_f64();
        let bytes = wire::encode(&state(out.state, t)).map_err(enc)?;
        p_state.put(bytes).await.map_err(z("publishing state"))?;
        out.state += 1;
        if k.is_multiple_of(ANCHOR_EVERY) {
            let bytes = wire::encode(&anchor(out.anchor)).map_err(enc)?;
            p_anchor
                .put(bytes)
                .await
                .map_err(z("publishing an anchor"))?;
            out.anchor += 1;
        }
        if k.is_multiple_of(CAMERA_EVERY) {
            let meta = CameraFrameMeta {
                header: header::<CameraFrameMeta>(out.camera),
                width: 640,
                height: 480,
                encoding: "jpeg".into(),
                intrinsics: [615.0, 615.0, 320.0, 240.0],
                base_from_camera: None,
                depth_unit_m: None,
                table: None,
            };
            let meta = wire::encode(&meta).map_err(enc)?;
            p_camera
                .put(jpeg.as_slice())
                .attachment(meta)
                .await
                .map_err(z("publishing a frame"))?;
            out.camera += 1;
        }
        if k.is_multiple_of(METRICS_EVERY) {
            let bytes = wire::encode(&metrics(out.metrics, t, out.anchor)).map_err(enc)?;
            p_metrics
                .put(bytes)
                .await
                .map_err(z("publishing metrics"))?;
            out.metrics += 1;
        }
        k += 1;
    }
    token
        .undeclare()
        .await
        .map_err(z("undeclaring the token"))?;
    Ok(out)
}
