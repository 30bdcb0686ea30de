//! The fleet as the station sees it right now: robots holding a liveliness token, with their
//! latest metrics (model version, loop statistics) and when they were last heard.

use crate::serve::{zenoh_config, ServeError};
use agile_shared::config::ZenohConfig;
use agile_shared::keyexpr::{all_alive, parse_key, Topic, PREFIX};
use agile_shared::wire::{self, MetricsMsg, RobotMode, StateMsg};
use std::collections::BTreeMap;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// One robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotStatus {
    /// Robot id.
    pub robot: String,
    /// The latest metrics heard, if any arrived while listening.
    pub metrics: Option<MetricsMsg>,
    /// When the latest metrics were received (ns since the epoch).
    pub last_seen_ns: Option<u64>,
    /// The robot's mode in the latest state heard (idle, running, stopped).
    pub mode: Option<RobotMode>,
}

/// Asks who is alive, then listens to metrics for `listen` (metrics come at 1 Hz).
pub async fn status(cfg: &ZenohConfig, listen: Duration) -> Result<Vec<RobotStatus>, ServeError> {
    let z = |e: zenoh::Error| ServeError::Zenoh(e.to_string());
    let session = zenoh::open(zenoh_config(cfg)?).await.map_err(z)?;
    let metrics = session
        .declare_subscriber(format!("{PREFIX}/*/{}", Topic::Metrics.suffix()))
        .await
        .map_err(z)?;
    // States come at 50 Hz per robot and only the newest counts: a ring drops the rest.
    let states = session
        .declare_subscriber(format!("{PREFIX}/*/{}", Topic::State.suffix()))
        .with(zenoh::handlers::RingChannel::new(256))
        .await
        .map_err(z)?;
    let mut robots: BTreeMap<String, RobotStatus> = BTreeMap::new();
    let replies = session
        .liveliness()
        .get(all_alive())
        .timeout(listen)
        .await
        .map_err(z)?;
    while let Ok(r) = replies.recv_async().await {
        if let Ok(s) = r.result() {
            if let Ok((id, _)) = parse_key(s.key_expr().as_str()) {
                robots.entry(id.to_string()).or_insert(RobotStatus {
                    robot: id.to_string(),
                    metrics: None,
                    last_seen_ns: None,
                    mode: None,
                });
            }
        }
    }
    let end = Instant::now() + listen;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        let (s, is_state) = tokio::select! {
            m = tokio::time::timeout(left, metrics.recv_async()) => match m {
                Ok(Ok(s)) => (s, false),
                _ => break,
            },
            st = states.recv_async() => match st {
                Ok(s) => (s, true),
                Err(_) => continue,
            },
        };
        let Ok((id, _)) = parse_key(s.key_expr().as_str()) else {
            continue;
        };
        // Messages of robots without a token are not the fleet's: skip them.
        let Some(entry) = robots.get_mut(id.as_str()) else {
            continue;
        };
        let bytes = s.payload().to_bytes();
        if is_state {
            if let Ok(st) = wire::decode::<StateMsg>(&bytes) {
                entry.mode = Some(st.mode);
            }
        } else if let Ok(m) = wire::decode::<MetricsMsg>(&bytes) {
            entry.metrics = Some(m);
            entry.last_seen_ns = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .ok()
                .map(|d| d.as_nanos() as u64);
        }
    }
    if let Err(e) = session.close().await {
        tracing::warn!("closing the zenoh session: {e}");
    }
    Ok(robots.into_values().collect())
}
