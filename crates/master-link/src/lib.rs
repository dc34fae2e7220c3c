//! Host ↔ Schilling mini-master serial protocol.
//!
//! No public specification of the mini-master's host protocol exists, so
//! this crate *defines* the one HMCTR speaks between the host (the process
//! reading the operator's hand controller) and the mini-master (real adapter
//! or `hmctr-sim minimaster`). Like `hmctr-titan-link` it does no I/O, never
//! allocates and never panics, and it uses the same framing
//! ([`hmctr_serial_frame`]) with its own sync pair.
//!
//! # Conversation
//!
//! The host is in charge. It sends a [`Poll`](Message::Poll); the master
//! answers every valid poll with exactly one [`Sample`](Message::Sample) of
//! its state at that moment, whose frame `seq` **echoes the poll's `seq`**
//! (so the host can match replies and count lost ones). The host also writes
//! the master's 8 × 40 character LCD one line at a time with
//! [`Screen`](Message::Screen) frames; they are not answered. Frames of the
//! wrong direction are ignored by the receiver.
//!
//! Sizing: a poll is 8 bytes and a sample 38, so one exchange is 46 bytes;
//! at 115200 baud 8N1 that is 4 ms, enough for polling at 100–200 Hz.
//!
//! # Frame
//!
//! All multi-byte fields are little-endian.
//!
//! | offset  | size | field   | notes                                          |
//! |---------|------|---------|------------------------------------------------|
//! | 0       | 1    | sync0   | `0x4D` (`'M'`)                                 |
//! | 1       | 1    | sync1   | `0x4D` (`'M'`)                                 |
//! | 2       | 1    | len     | payload bytes (fixed per type, see below)      |
//! | 3       | 1    | type    | `0x10` Poll, `0x20` Screen, `0x90` Sample      |
//! | 4       | 2    | seq     | u16; the host's counter; a Sample echoes it    |
//! | 6       | len  | payload | message body                                   |
//! | 6 + len | 2    | crc     | CRC-16/CCITT-FALSE over bytes 2 .. 6+len       |
//!
//! ## Poll (type `0x10`, host → master, len = 0)
//!
//! No payload: "send me your state now". Frame length 8.
//!
//! ## Sample (type `0x90`, master → host, len = 30)
//!
//! | offset | size | field      | wire unit                                          |
//! |--------|------|------------|----------------------------------------------------|
//! | 0      | 24   | `counts[6]`| i32 joint encoder counts, base to wrist; 0 = joint angle 0 |
//! | 24     | 2    | keys       | u16, bit k = function key k held (k = 0..11); bits 12..15 are 0 |
//! | 26     | 1    | freeze     | u8, 1 = handle freeze button held, 0 = not          |
//! | 27     | 1    | squeeze    | i8, gripper bands: −100 squeezed closed … 0 none … +100 open |
//! | 28     | 2    | sample_seq | u16, the master's own sample counter, wraps        |
//!
//! Frame length 38. Counts are raw: converting them to radians needs each
//! joint's counts per radian (e.g. 4096 counts/rev = 651.9 counts/rad), which
//! is the host's configuration, not part of the protocol.
//!
//! ## Screen (type `0x20`, host → master, len = 41)
//!
//! | offset | size | field | notes                                             |
//! |--------|------|-------|---------------------------------------------------|
//! | 0      | 1    | line  | u8, LCD line 0..7 (0 = top)                       |
//! | 1      | 40   | text  | printable ASCII (`0x20..=0x7E`), space-padded     |
//!
//! Frame length 49. The line replaces the whole LCD line.
//!
//! # Validation
//!
//! Beyond the framing checks (sync, type, length, CRC) the [`Decoder`]
//! refuses — and counts in [`Decoder::invalid_fields`] — frames whose fields
//! are out of their documented range: a key bit above 11, freeze other than
//! 0/1, squeeze outside −100..=100, a line above 7, a non-printable text
//! byte. The encoders only produce in-range fields: [`encode_sample`] masks
//! and clamps, [`encode_screen`] replaces non-printable characters with `?`
//! and cuts long text.

#![no_std]
#![forbid(unsafe_code)]

use hmctr_serial_frame::{self as frame, FrameSpec, Reader, Writer};
pub use hmctr_serial_frame::{DecoderStats, HEADER_LEN};

/// Sync pair, `"MM"`.
pub const SYNC: [u8; 2] = [0x4D, 0x4D];

/// Type byte of a poll (host → master).
pub const TYPE_POLL: u8 = 0x10;
/// Type byte of a screen line (host → master).
pub const TYPE_SCREEN: u8 = 0x20;
/// Type byte of a sample (master → host).
pub const TYPE_SAMPLE: u8 = 0x90;

/// Number of joints of the mini-master (a scaled replica of the Titan II).
pub const JOINTS: usize = 6;
/// Number of function keys on the master.
pub const FUNCTION_KEYS: u8 = 12;
/// Bits of `keys` that may be set.
pub const KEY_MASK: u16 = (1 << FUNCTION_KEYS) - 1;
/// LCD lines.
pub const LCD_LINES: usize = 8;
/// LCD characters per line.
pub const LCD_COLUMNS: usize = 40;

/// `squeeze` when the gripper bands are squeezed fully closed.
pub const SQUEEZE_CLOSED: i8 = -100;
/// `squeeze` when the gripper bands are not touched.
pub const SQUEEZE_NONE: i8 = 0;
/// `squeeze` when the gripper bands are pushed fully open.
pub const SQUEEZE_OPEN: i8 = 100;

/// Payload lengths.
pub const POLL_LEN: usize = 0;
pub const SAMPLE_LEN: usize = 4 * JOINTS + 2 + 1 + 1 + 2;
pub const SCREEN_LEN: usize = 1 + LCD_COLUMNS;

/// Whole frames on the wire.
pub const POLL_FRAME_LEN: usize = frame::frame_len(POLL_LEN);
pub const SAMPLE_FRAME_LEN: usize = frame::frame_len(SAMPLE_LEN);
pub const SCREEN_FRAME_LEN: usize = frame::frame_len(SCREEN_LEN);

/// Largest frame of any type; size of the encode buffers.
pub const MAX_FRAME: usize = SCREEN_FRAME_LEN;

/// Capacity of the [`Decoder`] buffer: a burst of several frames.
pub const DECODER_CAPACITY: usize = 16 * MAX_FRAME;

/// The mini-master link's frames: sync `4D 4D`, three fixed-length types.
pub const FRAME_SPEC: FrameSpec = FrameSpec {
    sync: SYNC,
    payload_len,
};

fn payload_len(ty: u8) -> Option<usize> {
    match ty {
        TYPE_POLL => Some(POLL_LEN),
        TYPE_SCREEN => Some(SCREEN_LEN),
        TYPE_SAMPLE => Some(SAMPLE_LEN),
        _ => None,
    }
}

// ---------------------------------------------------------------------------
// Messages
// ---------------------------------------------------------------------------

/// The master's state, as sent in answer to a poll. Raw units.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sample {
    /// Joint encoder counts, base to wrist; 0 = joint angle 0.
    pub counts: [i32; JOINTS],
    /// Bit k set = function key k (0..11) held.
    pub keys: u16,
    /// Handle freeze button held.
    pub freeze: bool,
    /// Gripper bands, [`SQUEEZE_CLOSED`] ..= [`SQUEEZE_OPEN`].
    pub squeeze: i8,
    /// The master's own sample counter.
    pub sample_seq: u16,
}

impl Sample {
    /// Whether function key `k` is held (false for k ≥ 12).
    pub fn key_held(&self, k: u8) -> bool {
        k < FUNCTION_KEYS && self.keys & (1 << k) != 0
    }
}

/// One LCD line: printable ASCII, space-padded to [`LCD_COLUMNS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScreenLine {
    /// 0..=7, 0 = top.
    pub line: u8,
    pub text: [u8; LCD_COLUMNS],
}

impl ScreenLine {
    /// Build a line from text: characters outside printable ASCII become
    /// `?`, text longer than 40 characters is cut, shorter is space-padded.
    /// `None` if `line` is not 0..=7.
    pub fn new(line: u8, text: &str) -> Option<Self> {
        if usize::from(line) >= LCD_LINES {
            return None;
        }
        let mut out = [b' '; LCD_COLUMNS];
        for (dst, c) in out.iter_mut().zip(text.chars()) {
            *dst = if is_printable(c as u32) {
                c as u8
            } else {
                b'?'
            };
        }
        Some(Self { line, text: out })
    }

    /// The text, 40 characters including padding.
    pub fn as_str(&self) -> &str {
        // Always printable ASCII (checked on construction and on decode).
        core::str::from_utf8(&self.text).unwrap_or("")
    }
}

fn is_printable(c: u32) -> bool {
    (0x20..=0x7E).contains(&c)
}

/// A decoded, validated frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Message {
    /// Host asks for a sample.
    Poll { seq: u16 },
    /// Master's answer; `seq` echoes the poll's.
    Sample { seq: u16, sample: Sample },
    /// Host writes an LCD line.
    Screen { seq: u16, screen: ScreenLine },
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

fn seal(out: &mut [u8; MAX_FRAME], ty: u8, seq: u16, len: usize) -> usize {
    // Cannot fail: every payload length is a constant that fits MAX_FRAME.
    frame::seal_frame(out, SYNC, ty, seq, len).unwrap_or(0)
}

/// Encode a poll; returns [`POLL_FRAME_LEN`].
pub fn encode_poll(seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    seal(out, TYPE_POLL, seq, POLL_LEN)
}

/// Encode a sample answering the poll `seq`; returns [`SAMPLE_FRAME_LEN`].
/// Key bits above 11 are dropped and squeeze is clamped to ±100, so the
/// frame always passes the decoder's validation.
pub fn encode_sample(sample: &Sample, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    let mut w = Writer::new(&mut out[HEADER_LEN..HEADER_LEN + SAMPLE_LEN]);
    for &c in &sample.counts {
        w.i32(c);
    }
    w.u16(sample.keys & KEY_MASK);
    w.u8(u8::from(sample.freeze));
    w.i8(sample.squeeze.clamp(SQUEEZE_CLOSED, SQUEEZE_OPEN));
    w.u16(sample.sample_seq);
    debug_assert_eq!(w.pos(), SAMPLE_LEN);
    seal(out, TYPE_SAMPLE, seq, SAMPLE_LEN)
}

/// Encode an LCD line (see [`ScreenLine::new`] for how text is fitted);
/// returns [`SCREEN_FRAME_LEN`], or `None` if `line` is not 0..=7.
pub fn encode_screen(line: u8, text: &str, seq: u16, out: &mut [u8; MAX_FRAME]) -> Option<usize> {
    Some(encode_screen_line(&ScreenLine::new(line, text)?, seq, out))
}

/// Encode an already built LCD line; returns [`SCREEN_FRAME_LEN`].
pub fn encode_screen_line(screen: &ScreenLine, seq: u16, out: &mut [u8; MAX_FRAME]) -> usize {
    out[HEADER_LEN] = screen.line;
    out[HEADER_LEN + 1..HEADER_LEN + SCREEN_LEN].copy_from_slice(&screen.text);
    seal(out, TYPE_SCREEN, seq, SCREEN_LEN)
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

fn decode_sample(payload: &[u8]) -> Option<Sample> {
    let mut r = Reader::new(payload);
    let mut counts = [0; JOINTS];
    for c in &mut counts {
        *c = r.i32();
    }
    let keys = r.u16();
    let freeze = r.u8();
    let squeeze = r.i8();
    let sample_seq = r.u16();
    let valid =
        keys & !KEY_MASK == 0 && freeze <= 1 && (SQUEEZE_CLOSED..=SQUEEZE_OPEN).contains(&squeeze);
    valid.then_some(Sample {
        counts,
        keys,
        freeze: freeze == 1,
        squeeze,
        sample_seq,
    })
}

fn decode_screen(payload: &[u8]) -> Option<ScreenLine> {
    let mut r = Reader::new(payload);
    let line = r.u8();
    let text: [u8; LCD_COLUMNS] = r.bytes();
    let valid = usize::from(line) < LCD_LINES && text.iter().all(|&b| is_printable(b.into()));
    valid.then_some(ScreenLine { line, text })
}

/// Streaming decoder for either direction, over a fixed buffer of
/// [`DECODER_CAPACITY`] bytes. Feed it with [`push`](Self::push), drain it
/// with [`next_message`](Self::next_message).
#[derive(Clone, Debug)]
pub struct Decoder {
    inner: frame::Decoder<DECODER_CAPACITY>,
    invalid_fields: u64,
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
            invalid_fields: 0,
        }
    }

    /// Append bytes; returns how many were accepted (fewer when the buffer
    /// is full: drain with [`next_message`](Self::next_message), then push
    /// the rest).
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.inner.push(bytes)
    }

    /// Bytes buffered and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.inner.buffered()
    }

    /// Drop everything buffered (counters are kept).
    pub fn clear(&mut self) {
        self.inner.clear()
    }

    /// Framing counters. `frames_ok` includes frames then refused for an
    /// out-of-range field (see [`invalid_fields`](Self::invalid_fields)).
    pub fn stats(&self) -> DecoderStats {
        self.inner.stats()
    }

    /// Frames with a good CRC but a field out of its documented range.
    pub fn invalid_fields(&self) -> u64 {
        self.invalid_fields
    }

    /// The next complete, valid message, or `None` when more bytes are
    /// needed. Garbage and refused frames are dropped and counted.
    pub fn next_message(&mut self) -> Option<Message> {
        loop {
            let raw = self.inner.next_frame()?;
            let seq = raw.seq;
            let msg = match raw.ty {
                TYPE_POLL => Some(Message::Poll { seq }),
                TYPE_SAMPLE => {
                    decode_sample(raw.payload).map(|sample| Message::Sample { seq, sample })
                }
                TYPE_SCREEN => {
                    decode_screen(raw.payload).map(|screen| Message::Screen { seq, screen })
                }
                // FRAME_SPEC admits no other type.
                _ => None,
            };
            match msg {
                Some(m) => return Some(m),
                None => self.invalid_fields = self.invalid_fields.wrapping_add(1),
            }
        }
    }
}
