//! `--interactive`: a person drives the simulated master from a terminal.
//!
//! The terminal (`/dev/tty`, so stdout keeps only the READY line) is put in
//! a raw-ish mode: no echo, no line buffering, but signals still work, so
//! Ctrl-C is SIGINT and exits cleanly like `q`. The previous settings come
//! back on exit, on SIGTERM/SIGINT/SIGHUP (the main loop stops and
//! [`Terminal`] drops) and on a panic (a panic hook restores them first).
//!
//! | key                         | effect                                     |
//! |-----------------------------|--------------------------------------------|
//! | `1`..`9`, `0`, `-`, `=`     | function keys 1..12 (held 0.2 s)           |
//! | ← / →                       | joint 1 (azimuth) −/+ 2°                   |
//! | ↑ / ↓                       | joint 2 (shoulder) +/− 2°                  |
//! | PageUp / PageDown           | joint 3 (elbow) +/− 2°                     |
//! | `w` / `s`                   | joint 4 (wrist pitch) +/− 2°               |
//! | `a` / `d`                   | joint 5 (wrist yaw) −/+ 2°                 |
//! | `z` / `x`                   | joint 6 (wrist roll) −/+ 2°                |
//! | space                       | toggle freeze                              |
//! | `o` / `c` / `n`             | squeeze open / close / none                |
//! | `q`                         | quit                                       |

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Read, Write};
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, RawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::sync::{Mutex, Once};
use std::time::Duration;

use hmctr_master_link::{FUNCTION_KEYS, JOINTS};
use nix::sys::termios::{
    tcgetattr, tcsetattr, InputFlags, LocalFlags, SetArg, SpecialCharacterIndices, Termios,
};

use super::model::{MasterModel, Squeeze};

/// Joint step per key press, degrees.
pub const JOINT_STEP_DEG: f64 = 2.0;

/// What a key press asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UiKey {
    Function(u8),
    /// Joint index 0..5, signed step in degrees.
    Joint(usize, f64),
    ToggleFreeze,
    Squeeze(Squeeze),
    Quit,
}

/// Turns terminal bytes into [`UiKey`]s, keeping an escape sequence split
/// across reads.
#[derive(Debug, Default)]
pub struct KeyParser {
    pending: Vec<u8>,
}

impl KeyParser {
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<UiKey> {
        self.pending.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut i = 0;
        let p = &self.pending;
        while i < p.len() {
            if p[i] == 0x1b {
                // ESC [ X  or  ESC [ 5 ~ / ESC [ 6 ~
                match (p.get(i + 1), p.get(i + 2), p.get(i + 3)) {
                    (None, _, _) | (Some(b'['), None, _) => break, // wait for more
                    (Some(b'['), Some(b'5' | b'6'), None) => break,
                    (Some(b'['), Some(&c), next) => {
                        let (key, used) = match c {
                            b'A' => (Some(UiKey::Joint(1, JOINT_STEP_DEG)), 3),
                            b'B' => (Some(UiKey::Joint(1, -JOINT_STEP_DEG)), 3),
                            b'C' => (Some(UiKey::Joint(0, JOINT_STEP_DEG)), 3),
                            b'D' => (Some(UiKey::Joint(0, -JOINT_STEP_DEG)), 3),
                            b'5' if next == Some(&b'~') => {
                                (Some(UiKey::Joint(2, JOINT_STEP_DEG)), 4)
                            }
                            b'6' if next == Some(&b'~') => {
                                (Some(UiKey::Joint(2, -JOINT_STEP_DEG)), 4)
                            }
                            _ => (None, 3), // some other key: ignore
                        };
                        out.extend(key);
                        i += used;
                    }
                    // A lone ESC then something else: drop the ESC.
                    _ => i += 1,
                }
                continue;
            }
            out.extend(plain_key(p[i]));
            i += 1;
        }
        self.pending.drain(..i.min(self.pending.len()));
        out
    }
}

fn plain_key(b: u8) -> Option<UiKey> {
    Some(match b {
        b'1'..=b'9' => UiKey::Function(b - b'1'),
        b'0' => UiKey::Function(9),
        b'-' => UiKey::Function(10),
        b'=' => UiKey::Function(11),
        b'w' => UiKey::Joint(3, JOINT_STEP_DEG),
        b's' => UiKey::Joint(3, -JOINT_STEP_DEG),
        b'a' => UiKey::Joint(4, -JOINT_STEP_DEG),
        b'd' => UiKey::Joint(4, JOINT_STEP_DEG),
        b'z' => UiKey::Joint(5, -JOINT_STEP_DEG),
        b'x' => UiKey::Joint(5, JOINT_STEP_DEG),
        b' ' => UiKey::ToggleFreeze,
        b'o' => UiKey::Squeeze(Squeeze::Open),
        b'c' => UiKey::Squeeze(Squeeze::Close),
        b'n' => UiKey::Squeeze(Squeeze::None),
        b'q' | 0x03 => UiKey::Quit,
        _ => return None,
    })
}

/// Settings to restore from the panic hook: (fd, termios).
static SAVED: Mutex<Option<(RawFd, Termios)>> = Mutex::new(None);
static HOOK: Once = Once::new();

const SHOW_CURSOR: &str = "\x1b[?25h";

fn restore_saved() {
    let saved = SAVED.lock().unwrap_or_else(|e| e.into_inner()).take();
    if let Some((fd, t)) = saved {
        // SAFETY: the fd is the Terminal's tty, still open while SAVED is set
        // (Drop clears SAVED before the File closes).
        let bfd = unsafe { BorrowedFd::borrow_raw(fd) };
        let _ = tcsetattr(bfd, SetArg::TCSANOW, &t);
        let _ = nix::unistd::write(bfd, SHOW_CURSOR.as_bytes());
    }
}

/// The operator's terminal in key-at-a-time mode; restored on drop.
pub struct Terminal {
    tty: File,
}

impl Terminal {
    /// Open `/dev/tty` and switch it to key-at-a-time mode.
    pub fn open() -> io::Result<Self> {
        let tty = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NONBLOCK)
            .open("/dev/tty")
            .map_err(|e| {
                io::Error::new(
                    e.kind(),
                    format!("--interactive needs a terminal: /dev/tty: {e}"),
                )
            })?;
        let saved = tcgetattr(&tty)?;
        let mut t = saved.clone();
        t.local_flags.remove(LocalFlags::ICANON | LocalFlags::ECHO);
        t.input_flags.remove(InputFlags::IXON | InputFlags::ICRNL);
        t.control_chars[SpecialCharacterIndices::VMIN as usize] = 0;
        t.control_chars[SpecialCharacterIndices::VTIME as usize] = 0;
        *SAVED.lock().unwrap_or_else(|e| e.into_inner()) = Some((tty.as_raw_fd(), saved));
        HOOK.call_once(|| {
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                restore_saved();
                previous(info);
            }));
        });
        tcsetattr(&tty, SetArg::TCSANOW, &t)?;
        let mut term = Self { tty };
        term.write("\x1b[?25l")?; // hide the cursor
        Ok(term)
    }

    /// Bytes typed since the last call.
    pub fn read_input(&mut self) -> io::Result<Vec<u8>> {
        let mut buf = [0u8; 64];
        let mut out = Vec::new();
        loop {
            match self.tty.read(&mut buf) {
                Ok(0) => return Ok(out),
                Ok(n) => out.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(out),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// Replace the screen with `text`.
    pub fn draw(&mut self, text: &str) -> io::Result<()> {
        self.write(&format!("\x1b[H\x1b[2J{text}"))
    }

    fn write(&mut self, s: &str) -> io::Result<()> {
        // Non-blocking tty: a full terminal buffer drops a frame, which the
        // next redraw replaces anyway.
        match self.tty.write_all(s.as_bytes()) {
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(()),
            r => r,
        }
    }
}

impl AsFd for Terminal {
    fn as_fd(&self) -> BorrowedFd<'_> {
        self.tty.as_fd()
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        let _ = self.write("\r\n");
        restore_saved();
    }
}

const JOINT_NAMES: [&str; JOINTS] = ["az", "sh", "el", "wp", "wy", "wr"];

/// The whole screen: LCD in a box, joints, keys, buttons, help.
pub fn render(model: &MasterModel, now: Duration, status: &str) -> String {
    let mut s = String::new();
    let bar = format!("+{}+\r\n", "-".repeat(hmctr_master_link::LCD_COLUMNS));
    s.push_str("mini-master LCD\r\n");
    s.push_str(&bar);
    for line in model.lcd().lines() {
        let _ = write!(s, "|{line}|\r\n");
    }
    s.push_str(&bar);
    s.push_str("joints deg ");
    for (name, q) in JOINT_NAMES.iter().zip(model.joints_deg()) {
        let _ = write!(s, " {name} {q:7.1}");
    }
    let keys = model.keys(now);
    let held: Vec<String> = (0..FUNCTION_KEYS)
        .filter(|k| keys & (1 << k) != 0)
        // Operators count keys from 1, as the keyboard row does (README, LCD messages).
        .map(|k| (k + 1).to_string())
        .collect();
    let _ = write!(
        s,
        "\r\nkeys held: {:<12} freeze: {:<4} squeeze: {}\r\n{status}\r\n\r\n",
        if held.is_empty() {
            "-".to_string()
        } else {
            held.join(" ")
        },
        if model.freeze() { "ON" } else { "off" },
        model.squeeze().name(),
    );
    s.push_str(
        "1-9 0 - = function keys 1-12 (12 Estop) | <- -> J1 | up/down J2 | PgUp/PgDn J3\r\n\
         w/s J4 | a/d J5 | z/x J6 | space freeze | o/c/n squeeze | q quit\r\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_map_and_escapes_survive_splits() {
        let mut p = KeyParser::default();
        assert_eq!(
            p.feed(b"10-=q "),
            vec![
                UiKey::Function(0),
                UiKey::Function(9),
                UiKey::Function(10),
                UiKey::Function(11),
                UiKey::Quit,
                UiKey::ToggleFreeze
            ]
        );
        assert_eq!(p.feed(b"\x1b"), vec![]);
        assert_eq!(p.feed(b"["), vec![]);
        assert_eq!(p.feed(b"A"), vec![UiKey::Joint(1, 2.0)]);
        assert_eq!(p.feed(b"\x1b[5"), vec![]);
        assert_eq!(
            p.feed(b"~\x1b[6~\x1b[D"),
            vec![
                UiKey::Joint(2, 2.0),
                UiKey::Joint(2, -2.0),
                UiKey::Joint(0, -2.0)
            ]
        );
        assert_eq!(p.feed(b"\x1b[Hw"), vec![UiKey::Joint(3, 2.0)]);
        assert_eq!(
            p.feed(b"\x1bxo"),
            vec![UiKey::Joint(5, 2.0), UiKey::Squeeze(Squeeze::Open)]
        );
    }
}
