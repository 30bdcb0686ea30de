//! The swap itself: a checked model offered to the perception stream, the replaced one kept for
//! one rollback. Shared by a deployment, a rollback and a shadow's promotion, which it
//! serialises.

use super::slot::{Loaded, ModelSlot};
use super::{refuse, Check, DeployError, Swapped};
use crate::agent::TaskEvent;
use crate::servo::timing::monotonic_ns;
use crate::servo::DropOldest;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Swaps models into the stream behind a slot.
pub struct Swapper {
    slot: Arc<ModelSlot>,
    swap_timeout: Duration,
    /// The model the last swap replaced; the lock also serialises swaps.
    previous: Mutex<Option<Loaded>>,
    events: Arc<DropOldest<(u64, TaskEvent)>>,
}

impl Swapper {
    /// A swapper for the stream behind `slot`, waiting `swap_timeout` for it to take a model and
    /// reporting swaps on `events`.
    pub fn new(
        slot: Arc<ModelSlot>,
        swap_timeout: Duration,
        events: Arc<DropOldest<(u64, TaskEvent)>>,
    ) -> Self {
        Self {
            slot,
            swap_timeout,
            previous: Mutex::new(None),
            events,
        }
    }

    /// The version running now.
    pub fn running(&self) -> Arc<String> {
        self.slot.running()
    }

    /// Swaps `m` in, keeping the replaced model for rollback; `t0` is when the request arrived.
    /// With `between_tasks` the stream takes it only while no task runs. On failure `m` comes
    /// back with the error.
    pub fn swap_in(
        &self,
        m: Loaded,
        t0: Instant,
        between_tasks: bool,
    ) -> Result<Swapped, (DeployError, Loaded)> {
        let mut previous = self.previous.lock().unwrap_or_else(|p| p.into_inner());
        if *self.slot.running() == *m.version {
            let why = format!(
                "{} already runs; give the new model a new version",
                m.version
            );
            return Err((refuse(Check::Version, why), m));
        }
        let replaced = self.swap(m, between_tasks)?;
        Ok(self.swapped(&mut previous, replaced, t0))
    }

    /// Swaps the model the last swap replaced back in (the current one is kept in turn).
    pub fn rollback(&self) -> Result<Swapped, DeployError> {
        let t0 = Instant::now();
        let mut previous = self.previous.lock().unwrap_or_else(|p| p.into_inner());
        let Some(back) = previous.take() else {
            return Err(refuse(
                Check::NoPrevious,
                format!(
                    "no previous model is kept: {} has run since start",
                    self.slot.running()
                ),
            ));
        };
        match self.swap(back, false) {
            Ok(replaced) => Ok(self.swapped(&mut previous, replaced, t0)),
            Err((e, back)) => {
                *previous = Some(back);
                Err(e)
            }
        }
    }

    /// Offers `m` and waits for the stream to take it; returns the model it replaced, or the
    /// error with `m` back when the stream did not take it.
    fn swap(&self, m: Loaded, between_tasks: bool) -> Result<Loaded, (DeployError, Loaded)> {
        if let Err(m) = self.slot.offer(m, between_tasks) {
            // Swaps are serialised, so only a crashed earlier one leaves a model waiting.
            return Err((refuse(Check::Swap, "another model is waiting to go in"), m));
        }
        let deadline = Instant::now() + self.swap_timeout;
        loop {
            if let Some(old) = self.slot.take_replaced() {
                return Ok(old);
            }
            if Instant::now() >= deadline {
                if let Some(m) = self.slot.withdraw() {
                    let ms = self.swap_timeout.as_millis();
                    return Err((
                        refuse(
                            Check::Swap,
                            format!("the perception stream did not take the model within {ms} ms (is it running?)"),
                        ),
                        m,
                    ));
                }
                // Taken just now: the replaced model is on its way.
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn swapped(&self, previous: &mut Option<Loaded>, replaced: Loaded, t0: Instant) -> Swapped {
        let s = Swapped {
            version: self.running().to_string(),
            previous: replaced.version.to_string(),
            took_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        tracing::info!(
            "model {} now runs (was {}, kept for rollback; {:.0} ms)",
            s.version,
            s.previous,
            s.took_ms
        );
        self.events.push((
            monotonic_ns(),
            TaskEvent::ModelSwapped {
                version: s.version.clone(),
                previous: s.previous.clone(),
            },
        ));
        // The model replaced before is dropped here, on this thread.
        *previous = Some(replaced);
        s
    }
}
