//! The `--control` unix datagram socket every simulated device offers.
//!
//! One command per datagram, ASCII. The device's handler turns the text into
//! a reply, which is sent back if the sender's socket is bound to a path
//! (otherwise the command is just applied). The device defines the command
//! language; see each device's `control` module.

use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};

use tracing::{debug, warn};

/// Largest command accepted; longer datagrams are truncated by the kernel.
const MAX_COMMAND: usize = 512;

/// A bound, non-blocking control socket; its file is removed on drop.
pub struct ControlSocket {
    sock: UnixDatagram,
    path: PathBuf,
}

impl ControlSocket {
    /// Bind `path`, replacing a stale socket left by a killed sim (but
    /// nothing that is not a socket).
    pub fn bind(path: &Path) -> io::Result<Self> {
        use std::os::unix::fs::FileTypeExt;
        if let Ok(m) = std::fs::symlink_metadata(path) {
            if m.file_type().is_socket() {
                std::fs::remove_file(path)?;
            }
        }
        let sock = UnixDatagram::bind(path)?;
        sock.set_nonblocking(true)?;
        Ok(Self {
            sock,
            path: path.to_owned(),
        })
    }

    /// Answer every datagram waiting, with `handler(command text) → reply`.
    pub fn serve(&self, mut handler: impl FnMut(&str) -> String) {
        let mut buf = [0u8; MAX_COMMAND];
        loop {
            let (n, from) = match self.sock.recv_from(&mut buf) {
                Ok(x) => x,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    warn!("control socket: {e}");
                    return;
                }
            };
            let text = String::from_utf8_lossy(&buf[..n]);
            let reply = handler(&text);
            if let Some(path) = from.as_pathname() {
                if let Err(e) = self.sock.send_to(reply.as_bytes(), path) {
                    debug!("control reply to {}: {e}", path.display());
                }
            }
        }
    }
}

impl AsFd for ControlSocket {
    fn as_fd(&self) -> BorrowedFd<'_> {
        self.sock.as_fd()
    }
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
