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

/// A control command refused by a device's parser; the reply is `error: ` and this text.
/// `verb` is the command's first word as sent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("empty command")]
    Empty,
    #[error("unknown command `{0}`")]
    Unknown(String),
    #[error("too many arguments to `{0}`")]
    TooManyArguments(String),
    #[error("`{verb}` takes {expected} argument(s), got {found}")]
    ArgumentCount {
        verb: String,
        expected: usize,
        found: usize,
    },
    #[error("`{0}` takes no argument")]
    NoArgument(String),
    #[error("`{0}` needs a number")]
    NeedsNumber(String),
    #[error("`{0}` needs one number")]
    NeedsOneNumber(String),
    #[error("`{verb}`: `{arg}` is not a non-negative integer")]
    NotAnInteger { verb: String, arg: String },
    #[error("`{verb}`: {value} exceeds the maximum {max}")]
    TooLarge { verb: String, value: u64, max: u64 },
    /// Argument `what` (`J2`, `argument 4`) of `verb` is not a finite number.
    #[error("`{verb}`: {what} `{arg}` is not a number")]
    NotANumber {
        verb: String,
        what: String,
        arg: String,
    },
    /// The arguments do not fit the command; `usage` shows it (in backquotes).
    #[error("expected {usage}")]
    Usage { usage: &'static str },
    /// mini-master `key`: no such function key.
    #[error("expected {usage}, got key `{key}`")]
    Key { usage: &'static str, key: String },
    /// mini-master `key`: the hold time is not in (0, `max`] seconds.
    #[error("`key`: HOLD_S `{arg}` is not in (0, {max}]")]
    KeyHold { arg: String, max: f64 },
    /// mini-master `joints`: not one angle per joint.
    #[error("`joints` needs {expected} angles in degrees, got {found}")]
    JointCount { expected: usize, found: usize },
    /// head: the DEVICE argument is neither `ptu` nor `lrf`.
    #[error("`{verb}`: unknown device `{device}` (ptu or lrf)")]
    UnknownDevice { verb: String, device: String },
    #[error("`{0}` needs a device (ptu or lrf)")]
    NeedsDevice(String),
    /// lrf `aim`: the beam direction is the zero vector.
    #[error("`aim`: the direction has zero length")]
    ZeroDirection,
}

impl CommandError {
    /// `verb`'s argument `arg` as a whole number at most `max`.
    pub fn whole_number(verb: &str, arg: &str, max: u64) -> Result<u64, CommandError> {
        let n: u64 = arg.parse().map_err(|_| CommandError::NotAnInteger {
            verb: verb.into(),
            arg: arg.into(),
        })?;
        if n > max {
            return Err(CommandError::TooLarge {
                verb: verb.into(),
                value: n,
                max,
            });
        }
        Ok(n)
    }
}
