//! Host ↔ Schilling Titan II arm-controller serial framing.
//!
//! There is no public specification of the Titan II serial protocol, so this
//! crate *defines* the one the HMCTR system speaks between the servo process
//! (host) and the arm controller (real adapter or `hmctr-sim titan`). It does
//! no I/O, never allocates and never panics: the caller moves bytes, this
//! crate turns them into messages and back.
//!
//! # Frame
//!
//! All multi-byte fields are little-endian.
//!
//! | offset      | size | field   | notes                                              |
//! |-------------|------|---------|----------------------------------------------------|
//! | 0           | 1    | sync0   | `0xA5`                                             |
//! | 1           | 1    | sync1   | `0x5A`                                             |
//! | 2           | 1    | len     | payload bytes (fixed per type, see below)          |
//! | 3           | 1    | type    | `0x01` Setpoint, `0x81` Feedback                   |
//! | 4           | 2    | seq     | u16 sequence number, wraps                         |
//! | 6           | len  | payload | message body                                       |
//! | 6 + len     | 2    | crc     | CRC-16/CCITT-FALSE over bytes 2 .. 6+len           |
//!
//! CRC-16/CCITT-FALSE: poly `0x1021`, init `0xFFFF`, no reflection, no final
//! xor (check value of `"123456789"` is `0x29B1`). It covers len, type, seq
//! and payload, not the sync pair.
//!
//! ## Setpoint payload (type `0x01`, host → controller, len = 51)
//!
//! | offset | size | field   | wire unit                                         |
//! |--------|------|---------|---------------------------------------------------|
//! | 0      | 1    | flags   | [`SetpointFlags`]                                 |
//! | 1      | 24   | `q[6]`    | i32 µrad, joint position setpoint                 |
//! | 25     | 24   | `qd[6]`   | i32 µrad/s, velocity feed-forward                 |
//! | 49     | 2    | gripper | u16, opening fraction × 10000 (0 closed, 10000 open) |
//!
//! ## Feedback payload (type `0x81`, controller → host, len = 78)
//!
//! | offset | size | field     | wire unit                                       |
//! |--------|------|-----------|-------------------------------------------------|
//! | 0      | 2    | status    | [`StatusFlags`] (u16)                           |
//! | 2      | 24   | `q[6]`      | i32 µrad, measured joint position               |
//! | 26     | 24   | `qd[6]`     | i32 µrad/s, measured joint velocity             |
//! | 50     | 2    | gripper   | u16, opening fraction × 10000                   |
//! | 52     | 24   | `wrench[6]` | i32 mN (Fx,Fy,Fz) then mN·m (Mx,My,Mz) at the F/T sensor |
//! | 76     | 2    | ack_seq   | u16, seq of the last setpoint applied           |
//!
//! The controller answers every valid setpoint with exactly one feedback
//! frame (the simulator does; the real adapter must too).
//!
//! # Units and range
//!
//! The API is SI `f64`. On encode values are rounded to the nearest wire
//! step and saturated to the wire range (i32 for angles, velocities and
//! wrench; 0..=1 for the gripper fraction); NaN encodes as 0. That makes
//! encoding total, but it is a last line of defence, not a feature: **the
//! host must never send NaN or out-of-range values** — the servo checks its
//! command for finiteness and limits before it encodes it.
//!
//! # Decoding
//!
//! [`Decoder`] is a fixed-capacity byte buffer. Feed it whatever the port
//! returned with [`Decoder::push`], then call [`Decoder::next_frame`] until it
//! returns `None`. It hunts for the sync pair, checks the header against the
//! fixed length of each known type before waiting for a body (so a false sync
//! pair inside garbage costs at most one frame length of delay), checks the
//! CRC, and on any rejection drops a single byte and rescans, so a genuine
//! frame that starts inside the rejected bytes is still found.

#![no_std]
#![forbid(unsafe_code)]

use core::ops::{BitOr, BitOrAssign};

/// First sync byte.
pub const SYNC0: u8 = 0xA5;
/// Second sync byte.
pub const SYNC1: u8 = 0x5A;
/// Sync pair, len, type, seq.
pub const HEADER_LEN: usize = 6;
/// Trailing CRC.
pub const CRC_LEN: usize = 2;
/// Header + CRC.
pub const FRAME_OVERHEAD: usize = HEADER_LEN + CRC_LEN;

/// Type byte of a [`Setpoint`] frame.
pub const TYPE_SETPOINT: u8 = 0x01;
/// Type byte of a [`Feedback`] frame.
pub const TYPE_FEEDBACK: u8 = 0x81;

/// Payload length of a [`Setpoint`] frame.
pub const SETPOINT_LEN: usize = 1 + 24 + 24 + 2;
/// Payload length of a [`Feedback`] frame.
pub const FEEDBACK_LEN: usize = 2 + 24 + 24 + 2 + 24 + 2;

/// Whole setpoint frame on the wire (59 bytes).
pub const SETPOINT_FRAME_LEN: usize = SETPOINT_LEN + FRAME_OVERHEAD;
/// Whole feedback frame on the wire (86 bytes).
pub const FEEDBACK_FRAME_LEN: usize = FEEDBACK_LEN + FRAME_OVERHEAD;

/// Largest frame of any known type; size of the encode buffers.
pub const MAX_FRAME: usize = FEEDBACK_FRAME_LEN;

/// Capacity of the [`Decoder`] buffer: several frames, so a burst of replies
/// can be pushed in one go.
pub const DECODER_CAPACITY: usize = 8 * MAX_FRAME;

/// Number of joints of the Titan II.
pub const JOINTS: usize = 6;

// Wire scale factors (wire counts per SI unit).
const ANGLE_SCALE: f64 = 1e6; // µrad per rad, µrad/s per rad/s
const WRENCH_SCALE: f64 = 1e3; // mN per N, mN·m per N·m
const GRIPPER_SCALE: f64 = 10_000.0;

// ---------------------------------------------------------------------------
// CRC
// ---------------------------------------------------------------------------

/// Byte-wise lookup table for CRC-16/CCITT-FALSE, built at compile time.
const CRC_TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out).
pub fn crc16_ccitt_false(data: &[u8]) -> u16 {
    data.iter().fold(0xFFFF, |crc, &b| {
        (crc << 8) ^ CRC_TABLE[usize::from((crc >> 8) as u8 ^ b)]
    })
}

// ---------------------------------------------------------------------------
// Flags
// ---------------------------------------------------------------------------

macro_rules! flag_type {
    ($(#[$doc:meta])* $name:ident($repr:ty)) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
        pub struct $name(pub $repr);

        impl $name {
            /// No flag set.
            pub const fn empty() -> Self {
                Self(0)
            }
            /// Raw bits (unknown bits are kept as received).
            pub const fn bits(self) -> $repr {
                self.0
            }
            /// True if every flag of `other` is set in `self`.
            pub const fn contains(self, other: Self) -> bool {
                self.0 & other.0 == other.0
            }
            /// True if any flag of `other` is set in `self`.
            pub const fn intersects(self, other: Self) -> bool {
                self.0 & other.0 != 0
            }
            /// True if no flag is set.
            pub const fn is_empty(self) -> bool {
                self.0 == 0
            }
            /// Set the flags of `other`.
            pub fn insert(&mut self, other: Self) {
                self.0 |= other.0;
            }
            /// Clear the flags of `other`.
            pub fn remove(&mut self, other: Self) {
                self.0 &= !other.0;
            }
            /// Set or clear the flags of `other`.
            pub fn set(&mut self, other: Self, on: bool) {
                if on {
                    self.insert(other)
                } else {
                    self.remove(other)
                }
            }
        }

        impl BitOr for $name {
            type Output = Self;
            fn bitor(self, rhs: Self) -> Self {
                Self(self.0 | rhs.0)
            }
        }

        impl BitOrAssign for $name {
            fn bitor_assign(&mut self, rhs: Self) {
                self.0 |= rhs.0;
            }
        }
    };
}

flag_type!(
    /// Command flags of a [`Setpoint`].
    SetpointFlags(u8)
);

impl SetpointFlags {
    /// Servo valves enabled and tracking the setpoint.
    pub const DRIVE: Self = Self(1 << 0);
    /// Engage the brakes and hold.
    pub const BRAKE: Self = Self(1 << 1);
    /// Emergency stop, latched by the host.
    pub const ESTOP: Self = Self(1 << 2);
    /// Clear latched controller faults (and a latched E-stop once ESTOP is clear).
    pub const RESET_FAULT: Self = Self(1 << 3);
}

flag_type!(
    /// Controller status flags of a [`Feedback`].
    StatusFlags(u16)
);

impl StatusFlags {
    /// Hydraulic supply pressurised.
    pub const HYDRAULICS_ON: Self = Self(1 << 0);
    /// Joint brakes engaged.
    pub const BRAKES_ENGAGED: Self = Self(1 << 1);
    /// The controller stopped tracking because the host went silent.
    pub const SETPOINT_TIMEOUT: Self = Self(1 << 2);
    /// Some joint is at a hard stop.
    pub const JOINT_LIMIT: Self = Self(1 << 3);
    /// Emergency stop active.
    pub const ESTOP: Self = Self(1 << 4);
    /// Controller fault latched (cleared with [`SetpointFlags::RESET_FAULT`]).
    pub const FAULT: Self = Self(1 << 5);
}

// ---------------------------------------------------------------------------
// Messages
// ---------------------------------------------------------------------------

/// Host → controller command, one per servo cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    pub flags: SetpointFlags,
    /// Joint position setpoint, rad.
    pub q: [f64; JOINTS],
    /// Joint velocity feed-forward, rad/s.
    pub qd: [f64; JOINTS],
    /// Gripper opening, fraction 0 (closed) ..= 1 (open).
    pub gripper: f64,
}

/// Controller → host state, one per setpoint received.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Feedback {
    pub status: StatusFlags,
    /// Measured joint position, rad.
    pub q: [f64; JOINTS],
    /// Measured joint velocity, rad/s.
    pub qd: [f64; JOINTS],
    /// Gripper opening, fraction 0 ..= 1.
    pub gripper: f64,
    /// Force (N) then torque (N·m) at the wrist F/T sensor.
    pub wrench: [f64; 6],
    /// `seq` of the last setpoint the controller applied.
    pub ack_seq: u16,
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    Setpoint { seq: u16, setpoint: Setpoint },
    Feedback { seq: u16, feedback: Feedback },
}

// ---------------------------------------------------------------------------
// Fixed-point conversion
// ---------------------------------------------------------------------------

/// Round half away from zero (`f64::round` is not in `core`). NaN stays NaN.
fn round(x: f64) -> f64 {
    // Adding ±0.5 then truncating toward zero (the `as` cast) rounds to nearest.
    if x >= 0.0 {
        x + 0.5
    } else {
        x - 0.5
    }
}

/// Nearest wire count. `f64 as i32` truncates toward zero, saturates at the
/// i32 range and maps NaN to 0, which is exactly the documented encode policy.
fn to_i32(value: f64, scale: f64) -> i32 {
    round(value * scale) as i32
}

fn to_gripper(fraction: f64) -> u16 {
    // NaN → 0 via the saturating cast; clamp to the physical 0..=1 range.
    round(fraction.clamp(0.0, 1.0) * GRIPPER_SCALE) as u16
}

/// Little-endian cursor over a fixed output buffer. Every call site writes a
/// compile-time-known number of bytes into a buffer sized for it.
struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl Writer<'_> {
    fn bytes<const N: usize>(&mut self, b: [u8; N]) {
        if let Some(dst) = self.buf.get_mut(self.pos..self.pos + N) {
            dst.copy_from_slice(&b);
        }
        self.pos += N;
    }
    fn u8(&mut self, v: u8) {
        self.bytes([v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(v.to_le_bytes());
    }
    fn array(&mut self, values: &[f64; JOINTS], scale: f64) {
        for &v in values {
            self.i32(to_i32(v, scale));
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn bytes<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(src) = self.buf.get(self.pos..self.pos + N) {
            out.copy_from_slice(src);
        }
        self.pos += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.bytes::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.bytes())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.bytes())
    }
    fn array(&mut self, scale: f64) -> [f64; JOINTS] {
        let mut out = [0.0; JOINTS];
        for v in &mut out {
            *v = f64::from(self.i32()) / scale;
        }
        out
    }
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

/// Write header and CRC around a payload already written at `out[HEADER_LEN..]`.
fn finish_frame(out: &mut [u8; MAX_FRAME], ty: u8, seq: u16, payload_len: usize) -> usize {
    out[0] = SYNC0;
    out[1] = SYNC1;
    out[2] = payload_len as u8;
    out[3] = ty;
    out[4..6].copy_from_slice(&seq.to_le_bytes());
    let crc_at = HEADER_LEN + payload_len;
    let crc = crc16_ccitt_false(&out[2..crc_at]);
    out[crc_at..crc_at + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    crc_at + CRC_LEN
}

/// Encode a setpoint frame into `out`; returns the frame length
/// ([`SETPOINT_FRAME_LEN`]).
pub fn encode_setpoint(sp: &Setpoint, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer {
        buf: &mut out[HEADER_LEN..HEADER_LEN + SETPOINT_LEN],
        pos: 0,
    };
    w.u8(sp.flags.bits());
    w.array(&sp.q, ANGLE_SCALE);
    w.array(&sp.qd, ANGLE_SCALE);
    w.u16(to_gripper(sp.gripper));
    debug_assert_eq!(w.pos, SETPOINT_LEN);
    finish_frame(out, TYPE_SETPOINT, seq, SETPOINT_LEN)
}

/// Encode a feedback frame into `out`; returns the frame length
/// ([`FEEDBACK_FRAME_LEN`]).
pub fn encode_feedback(fb: &Feedback, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer {
        buf: &mut out[HEADER_LEN..HEADER_LEN + FEEDBACK_LEN],
        pos: 0,
    };
    w.u16(fb.status.bits());
    w.array(&fb.q, ANGLE_SCALE);
    w.array(&fb.qd, ANGLE_SCALE);
    w.u16(to_gripper(fb.gripper));
    for &v in &fb.wrench {
        w.i32(to_i32(v, WRENCH_SCALE));
    }
    w.u16(fb.ack_seq);
    debug_assert_eq!(w.pos, FEEDBACK_LEN);
    finish_frame(out, TYPE_FEEDBACK, seq, FEEDBACK_LEN)
}

fn decode_setpoint(payload: &[u8]) -> Setpoint {
    let mut r = Reader {
        buf: payload,
        pos: 0,
    };
    Setpoint {
        flags: SetpointFlags(r.u8()),
        q: r.array(ANGLE_SCALE),
        qd: r.array(ANGLE_SCALE),
        gripper: f64::from(r.u16()) / GRIPPER_SCALE,
    }
}

fn decode_feedback(payload: &[u8]) -> Feedback {
    let mut r = Reader {
        buf: payload,
        pos: 0,
    };
    Feedback {
        status: StatusFlags(r.u16()),
        q: r.array(ANGLE_SCALE),
        qd: r.array(ANGLE_SCALE),
        gripper: f64::from(r.u16()) / GRIPPER_SCALE,
        wrench: r.array(WRENCH_SCALE),
        ack_seq: r.u16(),
    }
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

/// Decoder counters; they only ever grow (wrapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames returned by [`Decoder::next_frame`].
    pub frames_ok: u64,
    /// Candidate frames whose CRC did not match.
    pub crc_errors: u64,
    /// Candidate headers of a known type with the wrong `len`.
    pub bad_length: u64,
    /// Candidate headers with an unknown type byte.
    pub unknown_type: u64,
    /// Bytes dropped without being part of a good frame (garbage before a
    /// sync pair, and the single byte dropped after each rejection).
    pub bytes_skipped: u64,
}

/// Streaming frame decoder over a fixed buffer of [`DECODER_CAPACITY`] bytes.
#[derive(Clone, Debug)]
pub struct Decoder {
    buf: [u8; DECODER_CAPACITY],
    len: usize,
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    pub const fn new() -> Self {
        Self {
            buf: [0; DECODER_CAPACITY],
            len: 0,
            stats: DecoderStats {
                frames_ok: 0,
                crc_errors: 0,
                bad_length: 0,
                unknown_type: 0,
                bytes_skipped: 0,
            },
        }
    }

    /// Append bytes; returns how many were accepted (fewer than
    /// `bytes.len()` when the buffer is full). Drain with
    /// [`next_frame`](Self::next_frame) and push the rest: a full buffer
    /// always holds either a complete frame or bytes to skip, so draining
    /// always makes room.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        let n = bytes.len().min(DECODER_CAPACITY - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
        self.len += n;
        n
    }

    /// Bytes buffered and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Drop everything buffered (counters are kept; dropped bytes are not
    /// counted as skipped).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Remove `n` bytes from the front of the buffer.
    fn consume(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// Reject the candidate at the front: drop one byte so the scan restarts
    /// just after its first sync byte.
    fn skip_one(&mut self) {
        self.stats.bytes_skipped = self.stats.bytes_skipped.wrapping_add(1);
        self.consume(1);
    }

    /// Return the next complete valid frame, or `None` if more bytes are
    /// needed. Garbage and rejected candidates are dropped and counted.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            // Hunt for the sync pair. A lone SYNC0 at the very end is kept:
            // its SYNC1 may be in the next push.
            let data = &self.buf[..self.len];
            let start = data.windows(2).position(|w| w == [SYNC0, SYNC1]).unwrap_or(
                if data.last() == Some(&SYNC0) {
                    self.len - 1
                } else {
                    self.len
                },
            );
            if start > 0 {
                self.stats.bytes_skipped = self.stats.bytes_skipped.wrapping_add(start as u64);
                self.consume(start);
            }
            if self.len < HEADER_LEN {
                return None;
            }

            // Header check before waiting for the body.
            let len = usize::from(self.buf[2]);
            let ty = self.buf[3];
            let expected = match ty {
                TYPE_SETPOINT => SETPOINT_LEN,
                TYPE_FEEDBACK => FEEDBACK_LEN,
                _ => {
                    self.stats.unknown_type = self.stats.unknown_type.wrapping_add(1);
                    self.skip_one();
                    continue;
                }
            };
            if len != expected {
                self.stats.bad_length = self.stats.bad_length.wrapping_add(1);
                self.skip_one();
                continue;
            }
            let total = HEADER_LEN + len + CRC_LEN;
            if self.len < total {
                return None;
            }

            let crc_at = HEADER_LEN + len;
            let crc = u16::from_le_bytes([self.buf[crc_at], self.buf[crc_at + 1]]);
            if crc != crc16_ccitt_false(&self.buf[2..crc_at]) {
                self.stats.crc_errors = self.stats.crc_errors.wrapping_add(1);
                self.skip_one();
                continue;
            }

            let seq = u16::from_le_bytes([self.buf[4], self.buf[5]]);
            let payload = &self.buf[HEADER_LEN..crc_at];
            let frame = if ty == TYPE_SETPOINT {
                Frame::Setpoint {
                    seq,
                    setpoint: decode_setpoint(payload),
                }
            } else {
                Frame::Feedback {
                    seq,
                    feedback: decode_feedback(payload),
                }
            };
            self.consume(total);
            self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
            return Some(frame);
        }
    }
}
