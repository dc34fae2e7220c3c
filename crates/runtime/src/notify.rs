//! The systemd notify protocol (sd_notify), without libsystemd: READY once a service is up,
//! WATCHDOG while its loop turns. A no-op outside systemd (no `NOTIFY_SOCKET`).

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

/// A connection to systemd's notify socket.
pub struct Notifier {
    socket: Option<(UnixDatagram, std::os::unix::net::SocketAddr)>,
    /// Ping interval systemd asked for (half of WATCHDOG_USEC).
    pub watchdog_every: Option<Duration>,
}

impl Notifier {
    /// From `NOTIFY_SOCKET` / `WATCHDOG_USEC`; a no-op outside systemd.
    pub fn from_env() -> Self {
        let socket = std::env::var("NOTIFY_SOCKET").ok().and_then(|path| {
            let addr = if let Some(name) = path.strip_prefix('@') {
                use std::os::linux::net::SocketAddrExt;
                std::os::unix::net::SocketAddr::from_abstract_name(name).ok()?
            } else {
                std::os::unix::net::SocketAddr::from_pathname(&path).ok()?
            };
            Some((UnixDatagram::unbound().ok()?, addr))
        });
        let watchdog_every = watchdog_interval(
            std::env::var("WATCHDOG_USEC").ok().as_deref(),
            std::env::var("WATCHDOG_PID").ok().as_deref(),
            std::process::id(),
        );
        Self {
            socket,
            watchdog_every,
        }
    }

    pub fn send(&self, msg: &str) {
        if let Some((sock, addr)) = &self.socket {
            if let Err(e) = sock.send_to_addr(msg.as_bytes(), addr) {
                tracing::warn!("sd_notify {msg:?} failed: {e}");
            }
        }
    }
}

/// Half of `WATCHDOG_USEC` (sd_watchdog_enabled(3)): the watchdog is ours only when
/// `WATCHDOG_PID` is unset or names this process — a child that inherited its parent's
/// environment must not ping on the parent's behalf.
pub fn watchdog_interval(usec: Option<&str>, pid: Option<&str>, me: u32) -> Option<Duration> {
    if let Some(pid) = pid {
        if pid.trim().parse::<u32>().ok() != Some(me) {
            return None;
        }
    }
    let us = usec?.trim().parse::<u64>().ok().filter(|us| *us > 0)?;
    Some(Duration::from_micros(us / 2))
}

/// Pings the watchdog from a service's main loop, at most as often as systemd asked.
pub struct Watchdog {
    notifier: Notifier,
    last: Option<Instant>,
}

impl Watchdog {
    /// Sends READY=1 (with `status`) and starts pinging.
    pub fn ready(status: &str) -> Self {
        let notifier = Notifier::from_env();
        notifier.send(&format!("READY=1\nSTATUS={status}"));
        Self {
            notifier,
            last: None,
        }
    }

    /// Call every loop turn: sends WATCHDOG=1 when the interval is due.
    pub fn tick(&mut self) {
        let Some(every) = self.notifier.watchdog_every else {
            return;
        };
        if self.last.is_none_or(|t| t.elapsed() >= every) {
            self.notifier.send("WATCHDOG=1");
            self.last = Some(Instant::now());
        }
    }

    /// The longest a loop turn may take and still keep the watchdog fed.
    pub fn interval(&self) -> Option<Duration> {
        self.notifier.watchdog_every
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_is_ours_only_when_watchdog_pid_names_us() {
        let half = Some(Duration::from_secs(1));
        assert_eq!(watchdog_interval(Some("2000000"), None, 7), half);
        assert_eq!(watchdog_interval(Some("2000000"), Some("7"), 7), half);
        assert_eq!(watchdog_interval(Some("2000000"), Some("8"), 7), None);
        assert_eq!(watchdog_interval(Some("2000000"), Some("x"), 7), None);
        assert_eq!(watchdog_interval(None, Some("7"), 7), None);
        assert_eq!(watchdog_interval(Some("0"), None, 7), None);
        assert_eq!(watchdog_interval(Some("many"), None, 7), None);
    }
}
