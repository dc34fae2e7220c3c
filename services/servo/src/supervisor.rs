//! The servo's non-real-time side thread. It shares only atomics with the cycle ([`Shared`]),
//! so nothing it does — logging to a slow journal, opening a device, talking to systemd — can
//! delay a cycle.

use std::os::fd::IntoRawFd;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::core::ServoEvents;
use crate::events::Shared;
use crate::link::open_device;

pub use hmctr_runtime::notify::Notifier;

/// Settings the supervisor needs.
pub struct SupervisorConfig {
    pub device: PathBuf,
    pub baud: u32,
    pub reconnect: Duration,
    /// Watchdog interval when not under systemd (for tests), None = off.
    pub watchdog_fallback: Option<Duration>,
    /// SCHED_FIFO priority for the kernel workers that carry the link's bytes (0 = off):
    /// [`hmctr_runtime::rt::boost_kernel_workers`], once a second.
    pub kernel_workers_priority: i32,
}

/// The log line of every [`ServoEvents`] flag, in bit order.
const EVENT_NAMES: &[(ServoEvents, &str)] = &[
    (
        ServoEvents::ESTOP_LATCHED,
        "e-stop latched: brakes on, holding until reset",
    ),
    (
        ServoEvents::ESTOP_RESET,
        "e-stop reset: holding until the executive asks for a mode",
    ),
    (
        ServoEvents::LINK_LOST,
        "arm controller link lost: braking and holding",
    ),
    (ServoEvents::LINK_UP, "arm controller link up"),
    (
        ServoEvents::SOURCE_STALE,
        "the selected input went stale: decelerating to rest",
    ),
    (ServoEvents::SEGMENT_STARTED, "segment started"),
    (ServoEvents::SEGMENT_DONE, "segment done"),
    (
        ServoEvents::SEGMENT_REJECTED,
        "segment rejected (non-finite, outside limits or bad duration)",
    ),
    (
        ServoEvents::SEGMENT_STRETCHED,
        "segment too fast for joint limits: duration stretched",
    ),
    (
        ServoEvents::INPUT_REJECTED,
        "input rejected (non-finite or out of range)",
    ),
    (ServoEvents::MODE_CHANGED, "controller mode changed"),
];

/// Runs until `shared.stop` is set.
pub fn run(shared: Arc<Shared>, cfg: SupervisorConfig, notifier: Notifier) {
    let mut ready = false;
    // The link state last put in the unit's STATUS.
    let mut reported_link: Option<bool> = None;
    let mut last_cycles = 0;
    let mut last_ping = Instant::now();
    let mut last_attempt: Option<Instant> = None;
    let mut reconnect_failed_logged = false;
    let watchdog = notifier.watchdog_every.or(cfg.watchdog_fallback);
    let mut workers = KernelWorkerBoost::new(cfg.kernel_workers_priority);
    while !shared.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(10));
        workers.tick();
        let events = shared.take();
        for &(event, text) in EVENT_NAMES {
            if events.contains(event) {
                if event.intersects(
                    ServoEvents::ESTOP_LATCHED | ServoEvents::LINK_LOST | ServoEvents::SOURCE_STALE,
                ) {
                    tracing::warn!("{text}");
                } else if event
                    .intersects(ServoEvents::INPUT_REJECTED | ServoEvents::SEGMENT_REJECTED)
                {
                    tracing::warn!("{text}");
                } else {
                    tracing::info!("{text}");
                }
            }
        }

        // READY once the cycle turns (it publishes its state every cycle): the servo is up
        // whether or not the arm answers. An arm powered off is a state `hmctl status` shows,
        // not a start-up failure that would restart the unit for ever (issue #16).
        let healthy_link = shared.link_healthy.load(Ordering::Relaxed);
        let turning = shared.cycles.load(Ordering::Relaxed) > 0;
        if turning && reported_link != Some(healthy_link) {
            let link = if healthy_link {
                "arm controller link up"
            } else {
                "arm controller link DOWN"
            };
            if ready {
                notifier.send(&format!("STATUS=publishing its state; {link}"));
            } else {
                ready = true;
                notifier.send(&format!("READY=1\nSTATUS=publishing its state; {link}"));
                tracing::info!("ready ({link})");
            }
            reported_link = Some(healthy_link);
        }

        // Ping the watchdog only while the cycle keeps turning.
        if let Some(every) = watchdog {
            if last_ping.elapsed() >= every {
                let cycles = shared.cycles.load(Ordering::Relaxed);
                if cycles > last_cycles {
                    notifier.send("WATCHDOG=1");
                } else {
                    tracing::error!("cycle stalled: not pinging the watchdog");
                }
                last_cycles = cycles;
                last_ping = Instant::now();
            }
        }

        // Reopen a lost device at the configured rate.
        let wants_device = shared.link_detached.load(Ordering::Relaxed)
            && shared.new_fd.load(Ordering::Acquire) < 0;
        let due = last_attempt.is_none_or(|t| t.elapsed() >= cfg.reconnect);
        if wants_device && due {
            last_attempt = Some(Instant::now());
            match open_device(&cfg.device, cfg.baud) {
                Ok(fd) => {
                    tracing::info!("opened {}", cfg.device.display());
                    reconnect_failed_logged = false;
                    shared.new_fd.store(fd.into_raw_fd(), Ordering::Release);
                }
                Err(e) => {
                    if !reconnect_failed_logged {
                        tracing::warn!("cannot open the arm controller link: {e} (retrying)");
                        reconnect_failed_logged = true;
                    }
                }
            }
        }
    }
}

/// Keeps the kernel's serial workers at their priority: once a second, since the pool starts
/// new ones; says once what it did and once if the OS refused.
struct KernelWorkerBoost {
    priority: i32,
    last: Option<Instant>,
    said: bool,
    refusal_said: bool,
}

impl KernelWorkerBoost {
    fn new(priority: i32) -> Self {
        Self {
            priority,
            last: None,
            said: false,
            refusal_said: false,
        }
    }

    fn tick(&mut self) {
        if self.priority <= 0
            || self
                .last
                .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        self.last = Some(Instant::now());
        let w = hmctr_runtime::rt::boost_kernel_workers(self.priority);
        if w.refused > 0 && !self.refusal_said {
            self.refusal_said = true;
            tracing::warn!(
                "SCHED_FIFO {} for the kernel's serial workers (kworker/u*) refused for {} of them: a CPU hog can delay the arm link",
                self.priority,
                w.refused
            );
        } else if w.boosted > 0 && !self.said {
            self.said = true;
            tracing::info!(
                "kernel serial workers (kworker/u*) at SCHED_FIFO {}: {} raised",
                self.priority,
                w.boosted
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_event_has_one_distinct_bit_and_one_log_line() {
        let mut all = ServoEvents::empty();
        for (_, event) in ServoEvents::all().iter_names() {
            assert_eq!(event.bits().count_ones(), 1, "{event:?}");
            assert!(!all.intersects(event), "{event:?} shares a bit");
            all |= event;
        }
        assert_eq!(all, ServoEvents::all());
        // EVENT_NAMES covers every flag once, in bit order, and names round-trip.
        let logged: Vec<ServoEvents> = EVENT_NAMES.iter().map(|&(e, _)| e).collect();
        let flags: Vec<ServoEvents> = ServoEvents::all().iter().collect();
        assert_eq!(logged, flags);
        for (name, event) in ServoEvents::all().iter_names() {
            assert_eq!(ServoEvents::from_name(name), Some(event));
            let texts: Vec<&str> = EVENT_NAMES
                .iter()
                .filter(|&&(e, _)| e == event)
                .map(|&(_, t)| t)
                .collect();
            assert_eq!(texts.len(), 1, "{name}: {texts:?}");
            assert!(!texts[0].is_empty(), "{name}");
        }
    }
}
