//! SIGTERM, SIGINT and SIGHUP as one flag that every process's loop polls, so it ends cleanly
//! (systemd stops with SIGTERM; closing a terminal sends SIGHUP, and an interactive simulator
//! must still restore the terminal). iceoryx2's own signal handling is off, so this is the
//! only handler in the process.
//!
//! `SA_RESTART` keeps reads and writes from failing with EINTR; `poll`, `clock_nanosleep` and
//! the like return EINTR regardless (signal(7)), so a loop blocked in one notices promptly.

use std::sync::atomic::{AtomicBool, Ordering};

use nix::sys::signal::{sigaction, SaFlags, SigAction, SigHandler, SigSet, Signal};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: nix::libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGTERM, SIGINT and SIGHUP.
pub fn install() -> nix::Result<()> {
    let action = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::SA_RESTART,
        SigSet::empty(),
    );
    for sig in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGHUP] {
        // SAFETY: the handler only stores to an atomic.
        unsafe { sigaction(sig, &action)? };
    }
    Ok(())
}

/// Whether a stop was requested (by a signal or [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Requests a stop from inside the process (tests, fatal conditions).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_real_sighup_sets_the_flag() {
        install().unwrap();
        assert!(!stop_requested());
        nix::sys::signal::raise(Signal::SIGHUP).unwrap();
        assert!(stop_requested());
    }
}
