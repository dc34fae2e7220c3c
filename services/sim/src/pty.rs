//! Raw pseudo-terminal with a stable symlink, standing in for a serial port.

use std::io;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

/// A pty pair. The master is the simulated device's side (non-blocking);
/// the slave is what the host opens as its "serial port".
///
/// The slave fd is kept open for the whole life of the `Pty`: on Linux,
/// reading the master fails with EIO whenever no slave fd is open (e.g.
/// before the host opens it or while it restarts), and the slave's termios
/// would be reset on last close. Holding it avoids both.
pub struct Pty {
    master: OwnedFd,
    slave: OwnedFd,
    slave_path: PathBuf,
}

impl Pty {
    /// Open a pty pair, put the slave in raw mode (before anyone else can
    /// open it, so the host never sees echo or line discipline) and make the
    /// master non-blocking.
    pub fn open_raw() -> nix::Result<Self> {
        let pair = nix::pty::openpty(None, None)?;
        let mut t = tcgetattr(&pair.slave)?;
        cfmakeraw(&mut t);
        tcsetattr(&pair.slave, SetArg::TCSANOW, &t)?;
        let flags = OFlag::from_bits_truncate(fcntl(pair.master.as_raw_fd(), FcntlArg::F_GETFL)?);
        fcntl(
            pair.master.as_raw_fd(),
            FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK),
        )?;
        let slave_path = nix::unistd::ttyname(&pair.slave)?;
        Ok(Self {
            master: pair.master,
            slave: pair.slave,
            slave_path,
        })
    }

    pub fn master(&self) -> &OwnedFd {
        &self.master
    }

    /// Read what the host sent: `Ok(Some(n))` bytes, `Ok(None)` when
    /// nothing is waiting.
    pub fn read_some(&self, buf: &mut [u8]) -> nix::Result<Option<usize>> {
        loop {
            return match nix::unistd::read(self.master.as_raw_fd(), buf) {
                Ok(0) => Ok(None),
                Ok(n) => Ok(Some(n)),
                Err(nix::errno::Errno::EAGAIN) => Ok(None),
                Err(nix::errno::Errno::EINTR) => continue,
                // No slave fd open. Cannot happen while we hold ours, but
                // wait rather than die if it does.
                Err(nix::errno::Errno::EIO) => {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                    Ok(None)
                }
                Err(e) => Err(e),
            };
        }
    }

    /// `/dev/pts/N`.
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// Clear a TIOCEXCL left on the slave. The `serialport` crate opens ports
    /// exclusively and clears it on close, but a host killed with SIGKILL
    /// leaves it set — and since our own slave fd keeps the tty open, it
    /// would stay set and a restarted (non-root) host would get EBUSY.
    pub fn clear_exclusive(&self) {
        // SAFETY: TIOCNXCL takes no argument and only changes a tty flag of
        // the fd we own.
        unsafe {
            nix::libc::ioctl(self.slave.as_fd().as_raw_fd(), nix::libc::TIOCNXCL);
        }
    }
}

/// A symlink to the pty slave that is removed on drop (if it still points
/// to our slave).
pub struct Link {
    path: PathBuf,
    target: PathBuf,
}

impl Link {
    /// Create `path` → `target`, replacing a stale symlink. Refuses to
    /// replace anything that is not a symlink.
    pub fn create(path: &Path, target: &Path) -> io::Result<Self> {
        match std::fs::symlink_metadata(path) {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(path)?,
            Ok(_) => {
                return Err(io::Error::new(
                    io::ErrorKind::AlreadyExists,
                    format!("{} exists and is not a symlink", path.display()),
                ))
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        std::os::unix::fs::symlink(target, path)?;
        Ok(Self {
            path: path.to_owned(),
            target: target.to_owned(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        // Another sim may have replaced it meanwhile: only remove our own.
        if std::fs::read_link(&self.path).is_ok_and(|t| t == self.target) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn pty_is_raw_and_passes_bytes() {
        let pty = Pty::open_raw().unwrap();
        assert!(pty.slave_path().starts_with("/dev/pts"));
        let mut host = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(pty.slave_path())
            .unwrap();
        // Binary bytes that a cooked tty would mangle (CR, ^C, ^D, 0xFF).
        let bytes = [0x0d, 0x03, 0x04, 0xff, 0x0a, 0x00];
        host.write_all(&bytes).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut buf = [0u8; 16];
        let n = nix::unistd::read(pty.master().as_raw_fd(), &mut buf).unwrap();
        assert_eq!(&buf[..n], &bytes, "no echo, no translation");
        nix::unistd::write(pty.master(), &bytes).unwrap();
        let mut got = [0u8; 6];
        host.read_exact(&mut got).unwrap();
        assert_eq!(got, bytes);
    }

    #[test]
    fn link_replaces_stale_and_cleans_up() {
        let dir = std::env::temp_dir().join(format!("hmctr-sim-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("titan");
        std::os::unix::fs::symlink("/nonexistent", &path).unwrap();
        {
            let link = Link::create(&path, Path::new("/dev/null")).unwrap();
            assert_eq!(
                std::fs::read_link(link.path()).unwrap(),
                Path::new("/dev/null")
            );
        }
        assert!(std::fs::symlink_metadata(&path).is_err());
        std::fs::write(&path, b"x").unwrap();
        assert!(Link::create(&path, Path::new("/dev/null")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
