//! A shadow deployment from the station's side: waiting for the robot's verdict on a model
//! pushed in shadow, with its tally as the robot's metrics carry it once a second.
//!
//! The watch subscribes to the robot's `event` and `metrics` only, never to its `shadow`
//! reports: the robot keeps a shadow running only while someone records those (a recorder,
//! `agile-station serve`), and a command that merely waits must not count as one.

use crate::deploy::DeployError;
use crate::serve::ServeError;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, EventKind, EventMsg, MetricsMsg, ShadowStatus, ShadowTally};
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

/// How a shadow ended.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowVerdict {
    /// Promoted, rolled back or dropped.
    pub status: ShadowStatus,
    /// The robot's words, with the figures.
    pub detail: String,
    /// The robot's loop and inference figures while the shadow ran.
    pub during: Load,
}

/// What a robot's metrics said over a stretch of time: the control loop's deadline misses and
/// the live model's inference time, so that a shadow's cost on the cell is seen, not assumed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Load {
    first: Option<(f64, u64, u64)>,
    last: Option<(f64, u64, u64)>,
    t_inf_p50_ms: Vec<f64>,
    t_inf_p99_ms: Vec<f64>,
}

impl Load {
    /// Adds one metrics message.
    pub fn add(&mut self, m: &MetricsMsg) {
        let at = (m.uptime_s, m.control.cycles, m.control.deadline_misses);
        self.first.get_or_insert(at);
        self.last = Some(at);
        if m.perception.t_inf_p50_ms > 0.0 {
            self.t_inf_p50_ms.push(m.perception.t_inf_p50_ms);
            self.t_inf_p99_ms.push(m.perception.t_inf_p99_ms);
        }
    }

    /// Seconds between the first and the last message.
    pub fn seconds(&self) -> f64 {
        match (self.first, self.last) {
            (Some(a), Some(b)) => b.0 - a.0,
            _ => 0.0,
        }
    }

    /// Control cycles and deadline misses between the first and the last message.
    pub fn cycles_and_misses(&self) -> (u64, u64) {
        match (self.first, self.last) {
            (Some(a), Some(b)) => (b.1.saturating_sub(a.1), b.2.saturating_sub(a.2)),
            _ => (0, 0),
        }
    }

    /// Median of the windows' median inference times (ms).
    pub fn t_inf_p50_ms(&self) -> Option<f64> {
        let mut v = self.t_inf_p50_ms.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    }

    /// Largest of the windows' 99th percentiles (ms).
    pub fn t_inf_p99_ms(&self) -> Option<f64> {
        self.t_inf_p99_ms.iter().copied().reduce(f64::max)
    }
}

impl std::fmt::Display for Load {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.first.is_none() {
            return write!(f, "no metrics in that time (they come once a second)");
        }
        let (cycles, misses) = self.cycles_and_misses();
        let ms = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.1} ms"));
        write!(
            f,
            "{misses} deadline misses in {cycles} control cycles over {:.0} s, live T_inf p50 {} / p99 {}",
            self.seconds(),
            ms(self.t_inf_p50_ms()),
            ms(self.t_inf_p99_ms())
        )
    }
}

/// Subscriptions to one robot's events and metrics, declared before the push so that no
/// verdict is missed.
pub struct ShadowWatch {
    robot: RobotId,
    events: Subscriber<FifoChannelHandler<Sample>>,
    metrics: Subscriber<FifoChannelHandler<Sample>>,
}

impl ShadowWatch {
    /// Subscribes to `robot`'s events and metrics on `session`.
    pub async fn declare(session: &zenoh::Session, robot: &RobotId) -> Result<Self, DeployError> {
        let z = |e: zenoh::Error| DeployError::Zenoh(ServeError::Zenoh(e.to_string()));
        Ok(Self {
            robot: robot.clone(),
            events: session
                .declare_subscriber(robot.key(Topic::Event))
                .await
                .map_err(z)?,
            metrics: session
                .declare_subscriber(robot.key(Topic::Metrics))
                .await
                .map_err(z)?,
        })
    }

    /// The robot's metrics over `span` (before a push: the figures a shadow is compared with).
    pub async fn load_over(&self, span: Duration) -> Load {
        let mut load = Load::default();
        let end = tokio::time::Instant::now() + span;
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(end) => return load,
                s = self.metrics.recv_async() => match s {
                    Ok(s) => {
                        if let Ok(m) = wire::decode::<MetricsMsg>(&s.payload().to_bytes()) {
                            load.add(&m);
                        }
                    }
                    Err(_) => return load,
                },
            }
        }
    }

    /// Waits up to `timeout` for the end of `version`'s shadow; `progress` sees each tally.
    pub async fn verdict(
        &self,
        version: &str,
        timeout: Duration,
        mut progress: impl FnMut(&ShadowTally),
    ) -> Result<ShadowVerdict, DeployError> {
        let deadline = tokio::time::Instant::now() + timeout;
        let mut during = Load::default();
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => {
                    return Err(DeployError::NoVerdict {
                        robot: self.robot.to_string(),
                        version: version.to_string(),
                        timeout_s: timeout.as_secs_f64(),
                    })
                }
                s = self.events.recv_async() => {
                    let Ok(s) = s else { return Err(self.gone(version)) };
                    let Ok(m) = wire::decode::<EventMsg>(&s.payload().to_bytes()) else {
                        continue;
                    };
                    if let EventKind::Shadow { version: v, status, detail, .. } = m.event {
                        if v == version && status != ShadowStatus::Started {
                            return Ok(ShadowVerdict { status, detail, during });
                        }
                    }
                }
                s = self.metrics.recv_async() => {
                    let Ok(s) = s else { return Err(self.gone(version)) };
                    if let Ok(m) = wire::decode::<MetricsMsg>(&s.payload().to_bytes()) {
                        if let Some(p) = m.shadow.as_ref().filter(|p| p.version == version) {
                            during.add(&m);
                            progress(&p.tally);
                        }
                    }
                }
            }
        }
    }

    fn gone(&self, version: &str) -> DeployError {
        DeployError::BadReply {
            key: self.robot.key(Topic::Event),
            detail: format!("the subscription ended before {version}'s shadow did"),
        }
    }
}
