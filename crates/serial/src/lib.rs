//! Serial devices without blocking: `serialport` opens and configures the device (raw mode,
//! line rate), then callers use the raw descriptor with `O_NONBLOCK`, and wait for input only
//! with an explicit bound (`poll`). Shared by every device driver (Titan II link, mini-master,
//! PTU, LRF); in the lab the device is a simulator's pseudo-terminal.

use std::os::fd::{AsFd, AsRawFd, BorrowedFd, FromRawFd, IntoRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

use nix::errno::Errno;
use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

/// Why a serial device could not be opened, and at which step.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// `serialport` could not open or configure the device.
    #[error("{}: {error}", device.display())]
    Open {
        device: PathBuf,
        error: serialport::Error,
    },
    /// The exclusive flag (`TIOCEXCL`) could not be cleared.
    #[error("{}: clear exclusive: {error}", device.display())]
    ClearExclusive {
        device: PathBuf,
        error: serialport::Error,
    },
    /// `fcntl` `F_GETFL` / `F_SETFL` failed while setting `O_NONBLOCK`.
    #[error("{call}: {error}")]
    NonBlocking { call: &'static str, error: Errno },
}

/// Opens `device` at `baud` in raw mode, not exclusive, and returns its descriptor with
/// `O_NONBLOCK` set. Not for a real-time loop: it allocates.
pub fn open(device: &Path, baud: u32) -> Result<OwnedFd, OpenError> {
    let mut port = serialport::new(device.to_string_lossy(), baud)
        .timeout(Duration::ZERO)
        .open_native()
        .map_err(|error| OpenError::Open {
            device: device.to_path_buf(),
            error,
        })?;
    // Not exclusive: a SIGKILLed process cannot clear TIOCEXCL, and its restart must get in.
    port.set_exclusive(false)
        .map_err(|error| OpenError::ClearExclusive {
            device: device.to_path_buf(),
            error,
        })?;
    // SAFETY: into_raw_fd hands over ownership of a valid open descriptor.
    let fd = unsafe { OwnedFd::from_raw_fd(port.into_raw_fd()) };
    let fcntl_failed = |call| move |error| OpenError::NonBlocking { call, error };
    let flags = fcntl(fd.as_raw_fd(), FcntlArg::F_GETFL).map_err(fcntl_failed("F_GETFL"))?;
    let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
    fcntl(fd.as_raw_fd(), FcntlArg::F_SETFL(flags)).map_err(fcntl_failed("F_SETFL"))?;
    Ok(fd)
}

/// What a non-blocking read found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Read {
    /// This many bytes.
    Bytes(usize),
    /// Nothing has arrived.
    Nothing,
    /// The device is gone (EOF or EIO: the far end of the pty closed, the cable is out).
    Gone,
}

/// Reads what has arrived, without waiting.
pub fn read_now(fd: BorrowedFd<'_>, buf: &mut [u8]) -> Read {
    match nix::unistd::read(fd.as_raw_fd(), buf) {
        Ok(0) => Read::Gone,
        Ok(n) => Read::Bytes(n),
        Err(Errno::EAGAIN) | Err(Errno::EINTR) => Read::Nothing,
        Err(_) => Read::Gone,
    }
}

/// Waits at most `timeout` for input; true if some is there.
pub fn wait_readable(fd: BorrowedFd<'_>, timeout: Duration) -> bool {
    let ms = timeout.as_millis().min(u16::MAX as u128) as u16;
    let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
    matches!(poll(&mut fds, PollTimeout::from(ms)), Ok(n) if n > 0)
}

/// Writes as much of `bytes` as the device takes now; returns how many.
pub fn write_now(fd: impl AsFd, bytes: &[u8]) -> Result<usize, Errno> {
    match nix::unistd::write(fd, bytes) {
        Ok(n) => Ok(n),
        Err(Errno::EAGAIN) => Ok(0),
        Err(e) => Err(e),
    }
}
