//! The serial link to the Titan II controller, driven without ever blocking the cycle.
//!
//! `serialport` opens and configures the device (raw mode, line rate); the cycle then reads and
//! writes the raw file descriptor with `O_NONBLOCK`. A read takes what has arrived (bounded
//! bytes per cycle), a write that would block is dropped and counted. Feedback is pipelined:
//! the reply to cycle k's setpoint is read at the start of cycle k+1.

use std::os::fd::{AsRawFd, OwnedFd};

use hmctr_titan_link::{encode_setpoint, Decoder, Feedback, Frame, Setpoint, MAX_FRAME};
use nix::errno::Errno;

/// Bytes read per call, and calls per cycle: at most 2 KiB a cycle, far more than one frame.
const READ_CHUNK: usize = 256;
const MAX_READS: usize = 8;

/// Opens the controller's serial device (raw, not exclusive, non-blocking).
pub use hmctr_serial::open as open_device;

/// Counters of the link, for `servo/state` and the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub frames_sent: u64,
    /// Writes that would have blocked (controller not reading) or failed.
    pub writes_dropped: u64,
    /// Setpoints refused before encoding because a value was not finite.
    pub refused: u64,
    pub hangups: u64,
}

pub struct TitanLink {
    fd: Option<OwnedFd>,
    decoder: Decoder,
    rx: [u8; READ_CHUNK],
    tx: [u8; MAX_FRAME],
    /// Bytes of `tx` still to write: a short write is finished before a new frame goes out,
    /// so the controller never sees half a frame followed by another.
    tx_pending: core::ops::Range<usize>,
    seq: u16,
    stats: LinkStats,
}

impl Default for TitanLink {
    fn default() -> Self {
        Self::new(None)
    }
}

impl TitanLink {
    pub fn new(fd: Option<OwnedFd>) -> Self {
        Self {
            fd,
            decoder: Decoder::new(),
            rx: [0; READ_CHUNK],
            tx: [0; MAX_FRAME],
            tx_pending: 0..0,
            seq: 0,
            stats: LinkStats::default(),
        }
    }

    /// Whether a device is attached (it may still be silent).
    pub fn is_attached(&self) -> bool {
        self.fd.is_some()
    }

    /// Attaches a freshly opened device (after a reconnect).
    pub fn attach(&mut self, fd: OwnedFd) {
        self.fd = Some(fd);
        self.decoder.clear();
        self.tx_pending = 0..0;
    }

    /// Reads what has arrived and returns the newest feedback frame in it.
    pub fn poll(&mut self) -> Option<Feedback> {
        let fd = self.fd.as_ref()?.as_raw_fd();
        let mut newest = None;
        for _ in 0..MAX_READS {
            match nix::unistd::read(fd, &mut self.rx) {
                Ok(0) => {
                    self.hang_up();
                    break;
                }
                Ok(n) => {
                    let mut off = 0;
                    while off < n {
                        off += self.decoder.push(&self.rx[off..n]);
                        while let Some(frame) = self.decoder.next_frame() {
                            if let Frame::Feedback { feedback, .. } = frame {
                                newest = Some(feedback);
                            }
                        }
                    }
                    if n < READ_CHUNK {
                        break;
                    }
                }
                Err(Errno::EAGAIN) | Err(Errno::EINTR) => break,
                Err(_) => {
                    // EIO: the other end of the pty (or the device) is gone.
                    self.hang_up();
                    break;
                }
            }
        }
        newest
    }

    fn hang_up(&mut self) {
        self.fd = None;
        self.stats.hangups += 1;
    }

    /// Sends one setpoint without blocking. A non-finite value never leaves the host. While the
    /// tail of an earlier frame is still unwritten (the controller is not reading), this
    /// setpoint is dropped: a stale command is worth less than an intact stream. Returns the
    /// frame's sequence number when it was written.
    pub fn send(&mut self, sp: &Setpoint) -> Option<u16> {
        let fd = self.fd.as_ref()?.as_raw_fd();
        let finite = sp.q.iter().chain(&sp.qd).all(|v| v.is_finite()) && sp.gripper.is_finite();
        if !finite {
            self.stats.refused += 1;
            return None;
        }
        if !self.flush(fd) {
            self.stats.writes_dropped += 1;
            return None;
        }
        self.seq = self.seq.wrapping_add(1);
        let n = encode_setpoint(sp, self.seq, &mut self.tx);
        self.tx_pending = 0..n;
        self.flush(fd);
        self.stats.frames_sent += 1;
        Some(self.seq)
    }

    /// Writes what is pending; true when nothing is left.
    fn flush(&mut self, fd: std::os::fd::RawFd) -> bool {
        while !self.tx_pending.is_empty() {
            // SAFETY: fd is the open descriptor owned by self.fd for the duration of this call.
            let bfd = unsafe { std::os::fd::BorrowedFd::borrow_raw(fd) };
            match nix::unistd::write(bfd, &self.tx[self.tx_pending.clone()]) {
                Ok(0) | Err(_) => return false,
                Ok(w) => self.tx_pending.start += w,
            }
        }
        true
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Frames from the controller that failed CRC, length or type checks.
    pub fn bad_frames(&self) -> u64 {
        let s = self.decoder.stats();
        s.crc_errors + s.bad_length + s.unknown_type
    }
}
