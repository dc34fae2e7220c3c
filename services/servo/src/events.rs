//! What the cycle thread shares with the supervisor thread: atomics only, no lock.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, AtomicU64, Ordering};

use crate::core::ServoEvents;

#[derive(Debug, Default)]
pub struct Shared {
    /// [`ServoEvents`] bits not yet logged.
    events: AtomicU32,
    /// Cycles completed.
    pub cycles: AtomicU64,
    pub overruns: AtomicU64,
    /// The cycle has no device attached and wants one.
    pub link_detached: AtomicBool,
    pub link_healthy: AtomicBool,
    /// A freshly opened device for the cycle to adopt (-1 = none).
    pub new_fd: AtomicI32,
    /// Set by the supervisor to stop the cycle.
    pub stop: AtomicBool,
}

impl Shared {
    pub fn new() -> Self {
        Self {
            new_fd: AtomicI32::new(-1),
            ..Default::default()
        }
    }
    pub fn post(&self, events: ServoEvents) {
        if !events.is_empty() {
            self.events.fetch_or(events.bits(), Ordering::Relaxed);
        }
    }
    pub fn take(&self) -> ServoEvents {
        ServoEvents::from_bits_retain(self.events.swap(0, Ordering::Relaxed))
    }
}
