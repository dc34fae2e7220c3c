//! The servo's non-real-time side thread. It shares only atomics with the cycle ([`Shared`]),
//! so nothing it does — logging to a slow journal, opening a device, talking to systemd — can
//! delay a cycle.

use std::os::fd::IntoRawFd;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::core::event;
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
}

const EVENT_NAMES: &[(u32, &str)] = &[
    (
        event::ESTOP_LATCHED,
        "e-stop latched: brakes on, holding until reset",
    ),
    (
        event::ESTOP_RESET,
        "e-stop reset: holding until the executive asks for a mode",
    ),
    (
        event::LINK_LOST,
        "arm controller link lost: braking and holding",
    ),
    (event::LINK_UP, "arm controller link up"),
    (
        event::SOURCE_STALE,
        "the selected input went stale: decelerating to rest",
    ),
    (event::SEGMENT_STARTED, "segment started"),
    (event::SEGMENT_DONE, "segment done"),
    (
        event::SEGMENT_REJECTED,
        "segment rejected (non-finite, outside limits or bad duration)",
    ),
    (
        event::SEGMENT_STRETCHED,
        "segment too fast for joint limits: duration stretched",
    ),
    (
        event::INPUT_REJECTED,
        "input rejected (non-finite or out of range)",
    ),
    (event::MODE_CHANGED, "controller mode changed"),
];

/// Runs until `shared.stop` is set.
pub fn run(shared: Arc<Shared>, cfg: SupervisorConfig, notifier: Notifier) {
    let mut ready = false;
    let mut last_cycles = 0;
    let mut last_ping = Instant::now();
    let mut last_attempt: Option<Instant> = None;
    let mut reconnect_failed_logged = false;
    let watchdog = notifier.watchdog_every.or(cfg.watchdog_fallback);
    while !shared.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(10));
        let bits = shared.take();
        for (bit, text) in EVENT_NAMES {
            if bits & bit != 0 {
                if *bit & (event::ESTOP_LATCHED | event::LINK_LOST | event::SOURCE_STALE) != 0 {
                    tracing::warn!("{text}");
                } else if *bit & (event::INPUT_REJECTED | event::SEGMENT_REJECTED) != 0 {
                    tracing::warn!("{text}");
                } else {
                    tracing::info!("{text}");
                }
            }
        }

        let healthy_link = shared.link_healthy.load(Ordering::Relaxed);
        if healthy_link && !ready {
            ready = true;
            notifier.send("READY=1\nSTATUS=arm controller link up");
            tracing::info!("ready: arm controller link up");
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
