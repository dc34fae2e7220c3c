//! SIGTERM / SIGINT / SIGHUP → a flag the main loop polls.
//!
//! SIGHUP matters for `minimaster --interactive`: closing the terminal must
//! still restore it and remove the link.

use std::sync::atomic::{AtomicBool, Ordering};

use nix::sys::signal::{sigaction, SaFlags, SigAction, SigHandler, SigSet, Signal};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: nix::libc::c_int) {
    // Only async-signal-safe work here: set the flag.
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handlers. No SA_RESTART, so a blocking poll() returns EINTR
/// and the loop notices promptly.
pub fn install() -> nix::Result<()> {
    let action = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::empty(),
        SigSet::empty(),
    );
    for sig in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGHUP] {
        // SAFETY: the handler only stores to an atomic.
        unsafe { sigaction(sig, &action) }?;
    }
    Ok(())
}

/// True once SIGTERM, SIGINT or SIGHUP arrived.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
