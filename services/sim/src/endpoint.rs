//! What every simulated device sets up before it serves: signal handlers,
//! the pty with its symlink, the optional control socket, and the one
//! `<TAG>_SIM_READY <slave path>` line on stdout. Plus the transmit queue
//! both devices reply through.

use std::io::{self, Write};
use std::path::Path;

use nix::errno::Errno;
use tracing::info;

use crate::control_socket::ControlSocket;
use crate::pty::{Link, Pty};
use crate::signals;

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
    ) -> Result<Self, Box<dyn std::error::Error>> {
        signals::install()?;
        let pty = Pty::open_raw()?;
        let slave = pty.slave_path().to_owned();
        let link = Link::create(link, &slave)
            .map_err(|e| format!("cannot create link {}: {e}", link.display()))?;
        let control = match control {
            Some(p) => Some(
                ControlSocket::bind(p)
                    .map_err(|e| format!("cannot bind control socket {}: {e}", p.display()))?,
            ),
            None => None,
        };
        info!(slave = %slave.display(), link = %link.path().display(), "{ready_tag}");
        let mut out = io::stdout().lock();
        writeln!(out, "{ready_tag} {}", slave.display())?;
        out.flush()?;
        Ok(Self { pty, link, control })
    }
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
