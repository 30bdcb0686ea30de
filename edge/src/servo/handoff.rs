//! The two hand-offs between the 50 Hz loop and the rest: the latest plan comes in through a
//! lock-free swap, state goes out through a bounded queue that drops the oldest entry. Neither
//! blocks, locks or allocates on the loop's side.

use arc_swap::ArcSwapOption;
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The newest value published by a writer, read without locks by the loop.
pub struct Latest<T> {
    slot: ArcSwapOption<T>,
    version: AtomicU64,
}

impl<T> Default for Latest<T> {
    fn default() -> Self {
        Self {
            slot: ArcSwapOption::const_empty(),
            version: AtomicU64::new(0),
        }
    }
}

impl<T> Latest<T> {
    /// Publishes a value (allocates: writer side only).
    pub fn publish(&self, value: T) {
        self.slot.store(Some(Arc::new(value)));
        self.version.fetch_add(1, Ordering::Release);
    }

    /// Number of values published so far; the loop compares it to skip unchanged plans.
    pub fn version(&self) -> u64 {
        self.version.load(Ordering::Acquire)
    }

    /// The newest value, if any (a reference-count increment, no allocation).
    pub fn load(&self) -> Option<Arc<T>> {
        self.slot.load_full()
    }
}

/// A bounded queue whose producer never waits: when full, the oldest entry is dropped and
/// counted.
pub struct DropOldest<T> {
    q: ArrayQueue<T>,
    dropped: AtomicU64,
}

impl<T> DropOldest<T> {
    /// A queue holding at most `capacity` (≥ 1) entries.
    pub fn new(capacity: usize) -> Self {
        Self {
            q: ArrayQueue::new(capacity.max(1)),
            dropped: AtomicU64::new(0),
        }
    }

    /// Pushes, evicting the oldest entry if full.
    pub fn push(&self, v: T) {
        if self.q.force_push(v).is_some() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Pops the oldest entry.
    pub fn pop(&self) -> Option<T> {
        self.q.pop()
    }

    /// Entries evicted so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Entries waiting.
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// Whether nothing waits.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
}
