//! Late control windows in the edge's log: the first one said in full, later ones summed up,
//! so a shared VM's steady trickle of host stalls does not flood the log (the run's summary
//! counts every one).

use std::time::Duration;

/// A metrics window whose worst wake-up is later than this is logged (µs): the goal's limit.
const LATE_WARN_US: f64 = 1000.0;
/// After the first late window is logged, later ones are summed up at most this often (s): on
/// a shared VM they come from the host, and the run's summary counts every one.
const LATE_LOG_EVERY_S: u64 = 60;

/// Late control windows, logged once and then summed up at most every [`LATE_LOG_EVERY_S`].
#[derive(Default)]
pub(super) struct LateLog {
    logged_at: Option<tokio::time::Instant>,
    since: u64,
    worst_us: f64,
}

impl LateLog {
    pub(super) fn window(&mut self, c: &agile_shared::wire::ControlStats) {
        if c.period_error_max_us <= LATE_WARN_US {
            return;
        }
        let now = tokio::time::Instant::now();
        match self.logged_at {
            None => {
                tracing::warn!(
                    "control loop woke up to {:.0} µs late in the last second (p99 {:.0} µs, {} misses \
                     since start); on a shared VM that is the host (docs/control-timing.md). Later \
                     late windows are summed up here at most every {LATE_LOG_EVERY_S} s",
                    c.period_error_max_us,
                    c.period_error_p99_us,
                    c.deadline_misses
                );
                self.logged_at = Some(now);
            }
            Some(at) => {
                self.since += 1;
                self.worst_us = self.worst_us.max(c.period_error_max_us);
                if now.duration_since(at) >= Duration::from_secs(LATE_LOG_EVERY_S) {
                    tracing::warn!(
                        "{} more late control windows in the last {} s, worst {:.0} µs ({} misses \
                         since start)",
                        self.since,
                        now.duration_since(at).as_secs(),
                        self.worst_us,
                        c.deadline_misses
                    );
                    *self = LateLog {
                        logged_at: Some(now),
                        ..LateLog::default()
                    };
                }
            }
        }
    }
}
