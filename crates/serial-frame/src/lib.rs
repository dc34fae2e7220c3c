//! The serial framing shared by HMCTR's device links (Titan II controller,
//! mini-master), without any message types.
//!
//! A device link crate (`hmctr-titan-link`, `hmctr-master-link`) picks a sync
//! pair and the fixed payload length of each of its message types in a
//! [`FrameSpec`]; this crate builds and finds the frames. It does no I/O,
//! never allocates and never panics.
//!
//! # Frame
//!
//! All multi-byte fields are little-endian.
//!
//! | offset  | size | field   | notes                                         |
//! |---------|------|---------|-----------------------------------------------|
//! | 0       | 1    | sync0   | per link ([`FrameSpec::sync`])                |
//! | 1       | 1    | sync1   | per link                                      |
//! | 2       | 1    | len     | payload bytes, fixed per type                 |
//! | 3       | 1    | type    | message type, per link                        |
//! | 4       | 2    | seq     | u16 sequence number, wraps                    |
//! | 6       | len  | payload | message body                                  |
//! | 6 + len | 2    | crc     | CRC-16/CCITT-FALSE over bytes 2 .. 6+len      |
//!
//! CRC-16/CCITT-FALSE: poly `0x1021`, init `0xFFFF`, no reflection, no final
//! xor (check value of `"123456789"` is `0x29B1`). It covers len, type, seq
//! and payload, not the sync pair.
//!
//! # Decoding
//!
//! [`Decoder`] is a fixed-capacity byte buffer. Feed it whatever the port
//! returned with [`Decoder::push`], then call [`Decoder::next_frame`] until it
//! returns `None`. It hunts for the sync pair, checks the header against the
//! fixed length of the type (from the [`FrameSpec`]) before waiting for a
//! body — so a false sync pair inside garbage costs at most one frame length
//! of delay — checks the CRC, and on any rejection drops a single byte and
//! rescans, so a genuine frame that starts inside the rejected bytes is still
//! found.
//!
//! A frame is returned as a [`RawFrame`] borrowing the decoder's buffer; its
//! bytes are released on the next call to `push`, `next_frame` or `clear`.

#![no_std]
#![forbid(unsafe_code)]

/// Sync pair, len, type, seq.
pub const HEADER_LEN: usize = 6;
/// Trailing CRC.
pub const CRC_LEN: usize = 2;
/// Header + CRC.
pub const FRAME_OVERHEAD: usize = HEADER_LEN + CRC_LEN;
/// Largest payload the `len` byte can describe.
pub const MAX_PAYLOAD: usize = u8::MAX as usize;

/// Whole frame length for a payload of `payload_len` bytes.
pub const fn frame_len(payload_len: usize) -> usize {
    payload_len + FRAME_OVERHEAD
}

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
// Link description
// ---------------------------------------------------------------------------

/// What makes a frame valid on one link: its sync pair and, per type byte,
/// the one payload length that type has (`None` = unknown type).
///
/// A plain `fn` pointer keeps the decoder `const`-constructible and free of
/// generics over closures.
#[derive(Clone, Copy, Debug)]
pub struct FrameSpec {
    pub sync: [u8; 2],
    /// Payload length of a known type, `None` for an unknown one.
    pub payload_len: fn(u8) -> Option<usize>,
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

/// Write sync, header and CRC around a payload already written at
/// `out[HEADER_LEN .. HEADER_LEN + payload_len]`; returns the frame length,
/// or `None` (nothing written) if `payload_len` exceeds [`MAX_PAYLOAD`] or
/// the frame does not fit in `out`.
pub fn seal_frame(
    out: &mut [u8],
    sync: [u8; 2],
    ty: u8,
    seq: u16,
    payload_len: usize,
) -> Option<usize> {
    let total = frame_len(payload_len);
    if payload_len > MAX_PAYLOAD || out.len() < total {
        return None;
    }
    out[0] = sync[0];
    out[1] = sync[1];
    out[2] = payload_len as u8;
    out[3] = ty;
    out[4..6].copy_from_slice(&seq.to_le_bytes());
    let crc_at = HEADER_LEN + payload_len;
    let crc = crc16_ccitt_false(&out[2..crc_at]);
    out[crc_at..total].copy_from_slice(&crc.to_le_bytes());
    Some(total)
}

/// Encode a whole frame (payload copied in) into `out`; returns the frame
/// length, or `None` (see [`seal_frame`]).
pub fn encode_frame(
    out: &mut [u8],
    sync: [u8; 2],
    ty: u8,
    seq: u16,
    payload: &[u8],
) -> Option<usize> {
    let dst = out.get_mut(HEADER_LEN..HEADER_LEN + payload.len())?;
    dst.copy_from_slice(payload);
    seal_frame(out, sync, ty, seq, payload.len())
}

/// Little-endian cursor over a fixed output buffer. Writes past the end are
/// dropped (and still advance [`pos`](Self::pos)), so callers can check
/// `pos` against the expected length instead of handling errors per field.
pub struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    /// Bytes written (or attempted) so far.
    pub fn pos(&self) -> usize {
        self.pos
    }
    pub fn bytes<const N: usize>(&mut self, b: [u8; N]) {
        self.slice(&b);
    }
    pub fn slice(&mut self, b: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.pos..self.pos + b.len()) {
            dst.copy_from_slice(b);
        }
        self.pos += b.len();
    }
    pub fn u8(&mut self, v: u8) {
        self.bytes([v]);
    }
    pub fn i8(&mut self, v: i8) {
        self.bytes(v.to_le_bytes());
    }
    pub fn u16(&mut self, v: u16) {
        self.bytes(v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.bytes(v.to_le_bytes());
    }
}

/// Little-endian cursor over a payload. Reads past the end yield zeros
/// (a decoder only reads payloads whose length the [`FrameSpec`] checked).
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    pub fn pos(&self) -> usize {
        self.pos
    }
    pub fn bytes<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(src) = self.buf.get(self.pos..self.pos + N) {
            out.copy_from_slice(src);
        }
        self.pos += N;
        out
    }
    pub fn u8(&mut self) -> u8 {
        self.bytes::<1>()[0]
    }
    pub fn i8(&mut self) -> i8 {
        i8::from_le_bytes(self.bytes())
    }
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.bytes())
    }
    pub fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.bytes())
    }
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

/// Decoder counters; they only ever grow (wrapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames returned by `next_frame`.
    pub frames_ok: u64,
    /// Candidate frames whose CRC did not match.
    pub crc_errors: u64,
    /// Candidate headers of a known type with the wrong `len` (or a frame
    /// too long for the decoder's buffer, a spec mistake).
    pub bad_length: u64,
    /// Candidate headers with an unknown type byte.
    pub unknown_type: u64,
    /// Bytes dropped without being part of a good frame (garbage before a
    /// sync pair, and the single byte dropped after each rejection).
    pub bytes_skipped: u64,
}

impl DecoderStats {
    pub const fn new() -> Self {
        Self {
            frames_ok: 0,
            crc_errors: 0,
            bad_length: 0,
            unknown_type: 0,
            bytes_skipped: 0,
        }
    }

    /// Rejected candidates of any kind.
    pub const fn bad_frames(&self) -> u64 {
        self.crc_errors
            .wrapping_add(self.bad_length)
            .wrapping_add(self.unknown_type)
    }
}

/// A valid frame, borrowing the decoder's buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawFrame<'a> {
    pub ty: u8,
    pub seq: u16,
    /// Exactly the length the [`FrameSpec`] gives for `ty`.
    pub payload: &'a [u8],
}

/// Streaming frame decoder over a fixed buffer of `CAP` bytes.
///
/// `CAP` should hold several of the link's largest frames, so a burst of
/// frames can be pushed in one go; a type whose frame is longer than `CAP`
/// can never be decoded and is counted as `bad_length`.
#[derive(Clone, Debug)]
pub struct Decoder<const CAP: usize> {
    spec: FrameSpec,
    buf: [u8; CAP],
    len: usize,
    /// Bytes at the front belonging to the frame last returned; dropped
    /// lazily so that frame could borrow them.
    returned: usize,
    stats: DecoderStats,
}

impl<const CAP: usize> Decoder<CAP> {
    pub const fn new(spec: FrameSpec) -> Self {
        Self {
            spec,
            buf: [0; CAP],
            len: 0,
            returned: 0,
            stats: DecoderStats::new(),
        }
    }

    pub fn spec(&self) -> FrameSpec {
        self.spec
    }

    /// Append bytes; returns how many were accepted (fewer than
    /// `bytes.len()` when the buffer is full). Drain with
    /// [`next_frame`](Self::next_frame) and push the rest: a full buffer
    /// always holds either a complete frame or bytes to skip, so draining
    /// always makes room.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.release();
        let n = bytes.len().min(CAP - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
        self.len += n;
        n
    }

    /// Bytes buffered and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.len - self.returned
    }

    /// Drop everything buffered (counters are kept; dropped bytes are not
    /// counted as skipped).
    pub fn clear(&mut self) {
        self.len = 0;
        self.returned = 0;
    }

    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Drop the bytes of the frame returned last.
    fn release(&mut self) {
        let n = core::mem::take(&mut self.returned);
        self.consume(n);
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
    pub fn next_frame(&mut self) -> Option<RawFrame<'_>> {
        self.release();
        let [sync0, sync1] = self.spec.sync;
        loop {
            // Hunt for the sync pair. A lone sync0 at the very end is kept:
            // its sync1 may be in the next push.
            let data = &self.buf[..self.len];
            let start = data.windows(2).position(|w| w == [sync0, sync1]).unwrap_or(
                if data.last() == Some(&sync0) {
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
            let Some(expected) = (self.spec.payload_len)(ty) else {
                self.stats.unknown_type = self.stats.unknown_type.wrapping_add(1);
                self.skip_one();
                continue;
            };
            let total = frame_len(len);
            if len != expected || total > CAP {
                self.stats.bad_length = self.stats.bad_length.wrapping_add(1);
                self.skip_one();
                continue;
            }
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

            self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
            self.returned = total;
            return Some(RawFrame {
                ty,
                seq: u16::from_le_bytes([self.buf[4], self.buf[5]]),
                payload: &self.buf[HEADER_LEN..crc_at],
            });
        }
    }
}
