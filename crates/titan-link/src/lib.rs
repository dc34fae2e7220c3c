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
//! The framing is [`hmctr_serial_frame`]'s, with sync `A5 5A`. All
//! multi-byte fields are little-endian.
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

use hmctr_serial_frame::{self as frame, FrameSpec, Reader, Writer};
pub use hmctr_serial_frame::{
    crc16_ccitt_false, DecoderStats, CRC_LEN, FRAME_OVERHEAD, HEADER_LEN,
};

/// First sync byte.
pub const SYNC0: u8 = 0xA5;
/// Second sync byte.
pub const SYNC1: u8 = 0x5A;

/// Type byte of a [`Setpoint`] frame.
pub const TYPE_SETPOINT: u8 = 0x01;
/// Type byte of a [`Feedback`] frame.
pub const TYPE_FEEDBACK: u8 = 0x81;

/// Payload length of a [`Setpoint`] frame.
pub const SETPOINT_LEN: usize = 1 + 24 + 24 + 2;
/// Payload length of a [`Feedback`] frame.
pub const FEEDBACK_LEN: usize = 2 + 24 + 24 + 2 + 24 + 2;

/// Whole setpoint frame on the wire (59 bytes).
pub const SETPOINT_FRAME_LEN: usize = frame::frame_len(SETPOINT_LEN);
/// Whole feedback frame on the wire (86 bytes).
pub const FEEDBACK_FRAME_LEN: usize = frame::frame_len(FEEDBACK_LEN);

/// Largest frame of any known type; size of the encode buffers.
pub const MAX_FRAME: usize = FEEDBACK_FRAME_LEN;

/// Capacity of the [`Decoder`] buffer: several frames, so a burst of replies
/// can be pushed in one go.
pub const DECODER_CAPACITY: usize = 8 * MAX_FRAME;

/// Number of joints of the Titan II.
pub const JOINTS: usize = 6;

/// The Titan link's frames: sync `A5 5A`, two fixed-length types.
pub const FRAME_SPEC: FrameSpec = FrameSpec {
    sync: [SYNC0, SYNC1],
    payload_len,
};

fn payload_len(ty: u8) -> Option<usize> {
    match ty {
        TYPE_SETPOINT => Some(SETPOINT_LEN),
        TYPE_FEEDBACK => Some(FEEDBACK_LEN),
        _ => None,
    }
}

// Wire scale factors (wire counts per SI unit).
const ANGLE_SCALE: f64 = 1e6; // µrad per rad, µrad/s per rad/s
const WRENCH_SCALE: f64 = 1e3; // mN per N, mN·m per N·m
const GRIPPER_SCALE: f64 = 10_000.0;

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

fn write_joints(w: &mut Writer<'_>, values: &[f64; JOINTS], scale: f64) {
    for &v in values {
        w.i32(to_i32(v, scale));
    }
}

fn read_joints(r: &mut Reader<'_>, scale: f64) -> [f64; JOINTS] {
    let mut out = [0.0; JOINTS];
    for v in &mut out {
        *v = f64::from(r.i32()) / scale;
    }
    out
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

/// Write header and CRC around a payload already written at `out[HEADER_LEN..]`.
fn finish_frame(out: &mut [u8; MAX_FRAME], ty: u8, seq: u16, payload_len: usize) -> usize {
    // Cannot fail: every payload length is a constant that fits MAX_FRAME.
    frame::seal_frame(out, [SYNC0, SYNC1], ty, seq, payload_len).unwrap_or(0)
}

/// Encode a setpoint frame into `out`; returns the frame length
/// ([`SETPOINT_FRAME_LEN`]).
pub fn encode_setpoint(sp: &Setpoint, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer::new(&mut out[HEADER_LEN..HEADER_LEN + SETPOINT_LEN]);
    w.u8(sp.flags.bits());
    write_joints(&mut w, &sp.q, ANGLE_SCALE);
    write_joints(&mut w, &sp.qd, ANGLE_SCALE);
    w.u16(to_gripper(sp.gripper));
    debug_assert_eq!(w.pos(), SETPOINT_LEN);
    finish_frame(out, TYPE_SETPOINT, seq, SETPOINT_LEN)
}

/// Encode a feedback frame into `out`; returns the frame length
/// ([`FEEDBACK_FRAME_LEN`]).
pub fn encode_feedback(fb: &Feedback, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer::new(&mut out[HEADER_LEN..HEADER_LEN + FEEDBACK_LEN]);
    w.u16(fb.status.bits());
    write_joints(&mut w, &fb.q, ANGLE_SCALE);
    write_joints(&mut w, &fb.qd, ANGLE_SCALE);
    w.u16(to_gripper(fb.gripper));
    for &v in &fb.wrench {
        w.i32(to_i32(v, WRENCH_SCALE));
    }
    w.u16(fb.ack_seq);
    debug_assert_eq!(w.pos(), FEEDBACK_LEN);
    finish_frame(out, TYPE_FEEDBACK, seq, FEEDBACK_LEN)
}

fn decode_setpoint(payload: &[u8]) -> Setpoint {
    let mut r = Reader::new(payload);
    Setpoint {
        flags: SetpointFlags(r.u8()),
        q: read_joints(&mut r, ANGLE_SCALE),
        qd: read_joints(&mut r, ANGLE_SCALE),
        gripper: f64::from(r.u16()) / GRIPPER_SCALE,
    }
}

fn decode_feedback(payload: &[u8]) -> Feedback {
    let mut r = Reader::new(payload);
    Feedback {
        status: StatusFlags(r.u16()),
        q: read_joints(&mut r, ANGLE_SCALE),
        qd: read_joints(&mut r, ANGLE_SCALE),
        gripper: f64::from(r.u16()) / GRIPPER_SCALE,
        wrench: read_joints(&mut r, WRENCH_SCALE),
        ack_seq: r.u16(),
    }
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

/// Streaming frame decoder over a fixed buffer of [`DECODER_CAPACITY`]
/// bytes: [`hmctr_serial_frame::Decoder`] with [`FRAME_SPEC`], decoding the
/// payload into a [`Frame`].
#[derive(Clone, Debug)]
pub struct Decoder {
    inner: frame::Decoder<DECODER_CAPACITY>,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    pub const fn new() -> Self {
        Self {
            inner: frame::Decoder::new(FRAME_SPEC),
        }
    }

    /// Append bytes; returns how many were accepted (fewer than
    /// `bytes.len()` when the buffer is full). Drain with
    /// [`next_frame`](Self::next_frame) and push the rest: a full buffer
    /// always holds either a complete frame or bytes to skip, so draining
    /// always makes room.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.inner.push(bytes)
    }

    /// Bytes buffered and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.inner.buffered()
    }

    /// Drop everything buffered (counters are kept; dropped bytes are not
    /// counted as skipped).
    pub fn clear(&mut self) {
        self.inner.clear()
    }

    pub fn stats(&self) -> DecoderStats {
        self.inner.stats()
    }

    /// Return the next complete valid frame, or `None` if more bytes are
    /// needed. Garbage and rejected candidates are dropped and counted.
    pub fn next_frame(&mut self) -> Option<Frame> {
        let raw = self.inner.next_frame()?;
        // The spec admits only these two types, each at its own length.
        Some(if raw.ty == TYPE_SETPOINT {
            Frame::Setpoint {
                seq: raw.seq,
                setpoint: decode_setpoint(raw.payload),
            }
        } else {
            Frame::Feedback {
                seq: raw.seq,
                feedback: decode_feedback(raw.payload),
            }
        })
    }
}
