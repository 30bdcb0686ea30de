//! The handoff of a model between the deployment handler and the thread that runs perception.
//!
//! The perception thread (the control thread in synchronous mode) only ever pops a ready model,
//! swaps a pointer and pushes the replaced one back: no lock, no allocation, no wait. Loading,
//! checking and dropping sessions all happen on the deployment handler's thread.

use crate::perception::{AnchorModel, Perception};
use arc_swap::ArcSwap;
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A loaded, checked model and its version.
pub struct Loaded {
    /// Manifest version.
    pub version: Arc<String>,
    /// The session.
    pub model: AnchorModel,
}

/// One model waiting to go in, one replaced model waiting to be collected, and the version
/// running now.
pub struct ModelSlot {
    incoming: ArrayQueue<Loaded>,
    outgoing: ArrayQueue<Loaded>,
    running: ArcSwap<String>,
    /// The waiting model goes in only between tasks (a shadow's promotion).
    between_tasks: AtomicBool,
}

impl ModelSlot {
    /// A slot for a stream that starts with model `version`.
    pub fn new(version: impl Into<String>) -> Self {
        Self {
            incoming: ArrayQueue::new(1),
            outgoing: ArrayQueue::new(1),
            running: ArcSwap::from_pointee(version.into()),
            between_tasks: AtomicBool::new(false),
        }
    }

    /// The version running now.
    pub fn running(&self) -> Arc<String> {
        self.running.load_full()
    }

    /// Swaps a waiting model into `perception`, if one waits; called between frames. Returns
    /// whether it swapped.
    pub fn apply(&self, perception: &mut Perception) -> bool {
        let Some(new) = self.incoming.pop() else {
            return false;
        };
        let model = perception.set_model(new.model);
        let version = self.running.swap(new.version);
        // The deployer collects the replaced model before it offers another one, so there is
        // room; `force_push` only guards that invariant without blocking.
        let _ = self.outgoing.force_push(Loaded { version, model });
        true
    }

    /// [`ModelSlot::apply`], except that a model offered for between tasks waits while
    /// `task_running`.
    pub fn apply_unless_in_task(&self, perception: &mut Perception, task_running: bool) -> bool {
        if task_running && self.between_tasks.load(Ordering::Acquire) {
            return false;
        }
        self.apply(perception)
    }

    /// Offers `m` to the stream (to go in only between tasks when `between_tasks`); gives it
    /// back if another is already waiting.
    pub(crate) fn offer(&self, m: Loaded, between_tasks: bool) -> Result<(), Loaded> {
        self.between_tasks.store(between_tasks, Ordering::Release);
        self.incoming.push(m)
    }

    /// Takes back an offered model the stream has not taken yet.
    pub(crate) fn withdraw(&self) -> Option<Loaded> {
        self.incoming.pop()
    }

    /// The model the last swap replaced, once the stream has swapped.
    pub(crate) fn take_replaced(&self) -> Option<Loaded> {
        self.outgoing.pop()
    }
}
