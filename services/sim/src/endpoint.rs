//! What every simulated device sets up before it serves: signal handlers,
//! the pty with its symlink, the optional control socket, and the one
//! `<TAG>_SIM_READY <slave path>` line on stdout. Plus the transmit queue
//! both devices reply through.

use std::io::{self, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nix::errno::Errno;
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use tracing::info;

use crate::control_socket::ControlSocket;
use crate::pty::{Link, Pty};
use hmctr_runtime::signals;

/// Why a device's side of the world could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    /// The signal handlers could not be installed.
    #[error("{0}")]
    Signals(Errno),
    /// No pseudo-terminal could be opened.
    #[error("{0}")]
    Pty(Errno),
    #[error("cannot create link {}: {error}", link.display())]
    Link { link: PathBuf, error: io::Error },
    #[error("cannot bind control socket {}: {error}", path.display())]
    ControlSocket { path: PathBuf, error: io::Error },
    /// The READY line could not be written to stdout.
    #[error("{0}")]
    Stdout(io::Error),
}

/// Creates `link` → `slave`.
pub fn create_link(link: &Path, slave: &Path) -> Result<Link, EndpointError> {
    Link::create(link, slave).map_err(|error| EndpointError::Link {
        link: link.to_path_buf(),
        error,
    })
}

/// Binds the control socket at `path`.
pub fn bind_control(path: &Path) -> Result<ControlSocket, EndpointError> {
    ControlSocket::bind(path).map_err(|error| EndpointError::ControlSocket {
        path: path.to_path_buf(),
        error,
    })
}

/// The device's side of the world. Dropping it removes the link and the
/// control socket.
pub struct Endpoint {
    pub pty: Pty,
    pub link: Link,
    pub control: Option<ControlSocket>,
}

impl Endpoint {
    /// Install the signal handlers, open the pty, create `link` → slave,
    /// bind `control`, then print `"{ready_tag} {slave}"` on stdout.
    pub fn open(
        link: &Path,
        control: Option<&Path>,
        ready_tag: &str,
    ) -> Result<Self, EndpointError> {
        signals::install().map_err(EndpointError::Signals)?;
        let pty = Pty::open_raw().map_err(EndpointError::Pty)?;
        let slave = pty.slave_path().to_owned();
        let link = create_link(link, &slave)?;
        let control = control.map(bind_control).transpose()?;
        info!(slave = %slave.display(), link = %link.path().display(), "{ready_tag}");
        let mut out = io::stdout().lock();
        writeln!(out, "{ready_tag} {}", slave.display())
            .and_then(|()| out.flush())
            .map_err(EndpointError::Stdout)?;
        Ok(Self { pty, link, control })
    }
}

/// What one wait of a single-pty device loop found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ready {
    /// Input (or hang-up) on the pty.
    pub readable: bool,
    /// The pty takes output.
    pub writable: bool,
    /// A datagram on the control socket.
    pub control: bool,
}

/// One wait of a device server with one pty: the pty (not while `stalled`; for output too
/// while `want_write`) and the control socket, at most `timeout`. `Ok(None)` when a signal
/// interrupted the wait (the caller checks for a stop and waits again).
pub fn wait(
    pty: &Pty,
    control: Option<&ControlSocket>,
    stalled: bool,
    want_write: bool,
    timeout: Duration,
) -> Result<Option<Ready>, Errno> {
    // Round up so a sub-millisecond remainder does not busy-spin.
    let timeout_ms = timeout.as_micros().div_ceil(1000).min(u16::MAX as u128) as u16;
    let mut fds = Vec::with_capacity(2);
    if !stalled {
        let mut ev = PollFlags::POLLIN;
        if want_write {
            ev |= PollFlags::POLLOUT;
        }
        fds.push(PollFd::new(pty.master().as_fd(), ev));
    }
    if let Some(c) = control {
        fds.push(PollFd::new(c.as_fd(), PollFlags::POLLIN));
    }
    match poll(&mut fds, PollTimeout::from(timeout_ms)) {
        Ok(_) => {}
        Err(Errno::EINTR) => return Ok(None),
        Err(e) => return Err(e),
    }
    let ev = |i: usize| {
        fds.get(i)
            .and_then(|f| f.revents())
            .unwrap_or(PollFlags::empty())
    };
    let (m, c) = if stalled {
        (PollFlags::empty(), ev(0))
    } else {
        (ev(0), ev(1))
    };
    Ok(Some(Ready {
        readable: m.intersects(PollFlags::POLLIN | PollFlags::POLLHUP | PollFlags::POLLERR),
        writable: m.contains(PollFlags::POLLOUT),
        control: !c.is_empty(),
    }))
}

/// Replies waiting for the pty. The master is non-blocking and a host that
/// stops reading fills the pty buffer; beyond `limit` bytes whole replies
/// are refused (the caller counts them lost) rather than half-written.
pub struct TxQueue {
    buf: Vec<u8>,
    limit: usize,
}

impl TxQueue {
    pub fn new(limit: usize) -> Self {
        Self {
            buf: Vec::with_capacity(limit),
            limit,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Queue `bytes` whole, or refuse them (false) if they do not fit.
    pub fn push(&mut self, bytes: &[u8]) -> bool {
        if self.buf.len() + bytes.len() > self.limit {
            return false;
        }
        self.buf.extend_from_slice(bytes);
        true
    }

    /// Write what the pty takes now.
    pub fn flush(&mut self, pty: &Pty) -> Result<(), Errno> {
        while !self.buf.is_empty() {
            match nix::unistd::write(pty.master(), &self.buf) {
                Ok(n) => {
                    self.buf.drain(..n);
                }
                Err(Errno::EAGAIN) => break,
                Err(Errno::EINTR) => continue,
                // No slave open: keep the bytes for when one is.
                Err(Errno::EIO) => break,
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

/// The `stall MS` fault shared by every simulated device: it neither reads nor replies until
/// the stall ends (the host sees silence; its writes may fill the pty buffer).
#[derive(Debug, Default)]
pub struct Stall {
    until: Option<std::time::Instant>,
}

impl Stall {
    pub fn start(&mut self, d: std::time::Duration) {
        self.until = Some(std::time::Instant::now() + d);
    }

    /// Whether the device is stalled at `now`, and how long the loop may wait for input (at
    /// most `idle`, so a stall ends on time). Logs the end of a stall.
    pub fn poll(
        &mut self,
        now: std::time::Instant,
        idle: std::time::Duration,
    ) -> (bool, std::time::Duration) {
        match self.until {
            Some(t) if now < t => (true, (t - now).min(idle)),
            Some(_) => {
                self.until = None;
                info!("stall over");
                (false, idle)
            }
            None => (false, idle),
        }
    }
}
