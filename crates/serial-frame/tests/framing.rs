//! Framing tests over a made-up link: CRC, layout, resynchronisation,
//! robustness and counters. Link-specific tests live in the link crates.

use hmctr_serial_frame::*;
use proptest::prelude::*;

const SYNC: [u8; 2] = [0xC3, 0x3C];
const TY_SHORT: u8 = 0x01; // 4-byte payload
const TY_EMPTY: u8 = 0x02; // no payload
const TY_LONG: u8 = 0x03; // 60-byte payload
const TY_HUGE: u8 = 0x04; // 255 bytes: longer than the test decoder's buffer

fn payload_len(ty: u8) -> Option<usize> {
    match ty {
        TY_SHORT => Some(4),
        TY_EMPTY => Some(0),
        TY_LONG => Some(60),
        TY_HUGE => Some(255),
        _ => None,
    }
}

const SPEC: FrameSpec = FrameSpec {
    sync: SYNC,
    payload_len,
};
const CAP: usize = 3 * frame_len(60); // 204 < frame_len(255)
type Dec = Decoder<CAP>;

#[derive(Clone, Debug, PartialEq, Eq)]
struct Owned {
    ty: u8,
    seq: u16,
    payload: Vec<u8>,
}

/// Push all of `bytes`, draining frames whenever the buffer fills.
fn decode_all(dec: &mut Dec, mut bytes: &[u8]) -> Vec<Owned> {
    let mut frames = Vec::new();
    loop {
        let n = dec.push(bytes);
        bytes = &bytes[n..];
        while let Some(f) = dec.next_frame() {
            frames.push(Owned {
                ty: f.ty,
                seq: f.seq,
                payload: f.payload.to_vec(),
            });
        }
        if bytes.is_empty() {
            return frames;
        }
        assert!(n > 0 || dec.buffered() < CAP, "decoder wedged");
    }
}

fn frame_bytes(m: &Owned) -> Vec<u8> {
    let mut out = [0u8; 300];
    let n = encode_frame(&mut out, SYNC, m.ty, m.seq, &m.payload).unwrap();
    out[..n].to_vec()
}

fn arb_frame() -> impl Strategy<Value = Owned> {
    prop_oneof![Just(TY_SHORT), Just(TY_EMPTY), Just(TY_LONG)]
        .prop_flat_map(|ty| {
            let len = payload_len(ty).unwrap();
            (
                Just(ty),
                any::<u16>(),
                prop::collection::vec(any::<u8>(), len..=len),
            )
        })
        .prop_map(|(ty, seq, payload)| Owned { ty, seq, payload })
}

// ---------------------------------------------------------------------------
// Fixed cases
// ---------------------------------------------------------------------------

#[test]
fn crc_check_value() {
    assert_eq!(crc16_ccitt_false(b"123456789"), 0x29B1);
    assert_eq!(crc16_ccitt_false(b""), 0xFFFF);
}

#[test]
fn layout() {
    let m = Owned {
        ty: TY_SHORT,
        seq: 0x1234,
        payload: vec![1, 2, 3, 4],
    };
    let b = frame_bytes(&m);
    assert_eq!(b.len(), frame_len(4));
    assert_eq!(&b[..10], &[0xC3, 0x3C, 4, 0x01, 0x34, 0x12, 1, 2, 3, 4]);
    assert_eq!(&b[10..], &crc16_ccitt_false(&b[2..10]).to_le_bytes());
}

#[test]
fn encode_refuses_what_does_not_fit() {
    let mut small = [0u8; 10];
    assert_eq!(encode_frame(&mut small, SYNC, TY_SHORT, 0, &[0; 4]), None);
    assert_eq!(small, [0; 10], "nothing written");
    let mut big = [0u8; 400];
    assert_eq!(seal_frame(&mut big, SYNC, TY_HUGE, 0, 256), None);
    assert_eq!(seal_frame(&mut big, SYNC, TY_HUGE, 0, 255), Some(263));
}

#[test]
fn writer_and_reader_are_little_endian_and_bounded() {
    let mut buf = [0u8; 8];
    let mut w = Writer::new(&mut buf);
    w.u8(1);
    w.i8(-2);
    w.u16(0x0304);
    w.i32(-1);
    w.u16(7); // past the end: dropped, still counted
    assert_eq!(w.pos(), 10);
    assert_eq!(buf, [1, 0xFE, 4, 3, 0xFF, 0xFF, 0xFF, 0xFF]);
    let mut r = Reader::new(&buf);
    assert_eq!(
        (r.u8(), r.i8(), r.u16(), r.i32(), r.u16()),
        (1, -2, 0x0304, -1, 0)
    );
}

#[test]
fn every_single_bit_flip_is_rejected() {
    let good = frame_bytes(&Owned {
        ty: TY_LONG,
        seq: 9,
        payload: (0..60).collect(),
    });
    for bit in 0..good.len() * 8 {
        let mut bad = good.clone();
        bad[bit / 8] ^= 1 << (bit % 8);
        let mut dec = Dec::new(SPEC);
        let frames = decode_all(&mut dec, &bad);
        assert!(frames.is_empty(), "bit {bit} flip decoded: {frames:?}");
    }
}

#[test]
fn counters_count() {
    let mut dec = Dec::new(SPEC);
    let good = frame_bytes(&Owned {
        ty: TY_SHORT,
        seq: 1,
        payload: vec![9; 4],
    });
    decode_all(&mut dec, &[0u8; 10]);
    assert_eq!(dec.stats().bytes_skipped, 10);

    let mut bad = good.clone();
    bad[7] ^= 0x40;
    decode_all(&mut dec, &bad);
    assert_eq!(dec.stats().crc_errors, 1);

    decode_all(&mut dec, &[SYNC[0], SYNC[1], 4, 0x42, 0, 0]);
    assert_eq!(dec.stats().unknown_type, 1);

    decode_all(&mut dec, &[SYNC[0], SYNC[1], 5, TY_SHORT, 0, 0]);
    assert_eq!(dec.stats().bad_length, 1);

    // A type whose frame cannot fit the buffer is refused at the header.
    decode_all(&mut dec, &[SYNC[0], SYNC[1], 255, TY_HUGE, 0, 0]);
    assert_eq!(dec.stats().bad_length, 2);

    let frames = decode_all(&mut dec, &good);
    assert_eq!(frames.len(), 1);
    let s = dec.stats();
    assert_eq!(s.frames_ok, 1);
    assert_eq!(s.bad_frames(), 4);
    assert_eq!(dec.buffered(), 0);
    assert_eq!(s.bytes_skipped, (10 + bad.len() + 6 + 6 + 6) as u64);
}

#[test]
fn returned_frame_is_released_lazily() {
    let m = Owned {
        ty: TY_EMPTY,
        seq: 5,
        payload: vec![],
    };
    let b = frame_bytes(&m);
    let mut dec = Dec::new(SPEC);
    dec.push(&b);
    dec.push(&b);
    assert_eq!(dec.buffered(), 2 * b.len());
    assert_eq!(dec.next_frame().map(|f| f.seq), Some(5));
    assert_eq!(dec.buffered(), b.len());
    assert!(dec.next_frame().is_some());
    assert!(dec.next_frame().is_none());
    assert_eq!(dec.buffered(), 0);
    dec.push(&b);
    dec.clear();
    assert_eq!(dec.buffered(), 0);
    assert!(dec.next_frame().is_none());
}

#[test]
fn lone_sync_byte_at_end_waits_for_more() {
    let good = frame_bytes(&Owned {
        ty: TY_SHORT,
        seq: 3,
        payload: vec![0; 4],
    });
    let mut dec = Dec::new(SPEC);
    assert!(decode_all(&mut dec, &[1, 2, 3, SYNC[0]]).is_empty());
    assert_eq!(dec.buffered(), 1);
    assert_eq!(decode_all(&mut dec, &good[1..]).len(), 1);
    assert_eq!(dec.stats().bytes_skipped, 3);
}

#[test]
fn full_buffer_accepts_after_draining() {
    let mut dec = Dec::new(SPEC);
    let junk = vec![0x11u8; CAP + 100];
    assert_eq!(dec.push(&junk), CAP);
    assert_eq!(dec.push(&junk), 0);
    assert!(dec.next_frame().is_none());
    assert_eq!(dec.push(&junk), CAP);
}

#[test]
fn sync_pair_inside_payload_does_not_lose_following_frames() {
    let mut payload = vec![0u8; 60];
    payload[3..5].copy_from_slice(&SYNC);
    payload[10..12].copy_from_slice(&SYNC);
    let one = frame_bytes(&Owned {
        ty: TY_LONG,
        seq: u16::from_le_bytes(SYNC),
        payload,
    });
    let mut stream = one[8..].to_vec(); // tail of a frame: starts mid-payload
    stream.extend_from_slice(&one);
    stream.extend_from_slice(&one);
    let mut dec = Dec::new(SPEC);
    assert_eq!(decode_all(&mut dec, &stream).len(), 2);
}

// ---------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------

proptest! {
    #[test]
    fn valid_frames_round_trip(m in arb_frame()) {
        let mut dec = Dec::new(SPEC);
        let frames = decode_all(&mut dec, &frame_bytes(&m));
        prop_assert_eq!(frames, vec![m]);
        prop_assert_eq!(dec.buffered(), 0);
    }

    #[test]
    fn frame_in_garbage_is_found(
        m in arb_frame(),
        pre in prop::collection::vec(any::<u8>(), 0..300),
        post in prop::collection::vec(any::<u8>(), 0..100),
    ) {
        let mut stream = pre.clone();
        stream.extend(frame_bytes(&m));
        stream.extend(&post);
        let mut dec = Dec::new(SPEC);
        let frames = decode_all(&mut dec, &stream);
        // Random garbage could in principle contain a valid frame; at
        // < 2^-40 per position it does not happen in practice.
        prop_assert_eq!(frames, vec![m]);
    }

    #[test]
    fn random_bytes_never_yield_frames(
        bytes in prop::collection::vec(any::<u8>(), 0..3000),
        chunk in 1usize..200,
    ) {
        let mut dec = Dec::new(SPEC);
        let mut frames = Vec::new();
        for c in bytes.chunks(chunk) {
            frames.extend(decode_all(&mut dec, c));
        }
        prop_assert!(frames.is_empty(), "{:?}", frames);
        // Every byte is either skipped or still buffered.
        prop_assert_eq!(dec.stats().bytes_skipped + dec.buffered() as u64, bytes.len() as u64);
        prop_assert!(dec.buffered() < frame_len(60));
    }

    #[test]
    fn garbage_with_sync_bytes_never_panics(
        bytes in prop::collection::vec(prop_oneof![
            Just(SYNC[0]), Just(SYNC[1]), Just(0u8), Just(4u8), Just(60u8), Just(255u8),
            Just(TY_SHORT), Just(TY_EMPTY), Just(TY_LONG), Just(TY_HUGE), any::<u8>()
        ], 0..2000),
        chunk in 1usize..64,
    ) {
        let mut dec = Dec::new(SPEC);
        for c in bytes.chunks(chunk) {
            // Empty-payload frames can occur by chance here (a 16-bit CRC
            // over 4 bytes); what matters is no panic and no wedge.
            decode_all(&mut dec, c);
        }
        prop_assert!(dec.buffered() < CAP);
    }

    #[test]
    fn byte_at_a_time_equals_whole(
        parts in prop::collection::vec(
            (arb_frame(), prop::collection::vec(any::<u8>(), 0..40)), 1..8),
    ) {
        let mut stream = Vec::new();
        for (m, junk) in &parts {
            stream.extend(junk);
            stream.extend(frame_bytes(m));
        }
        let mut whole = Dec::new(SPEC);
        let a = decode_all(&mut whole, &stream);
        let mut single = Dec::new(SPEC);
        let mut b = Vec::new();
        for byte in &stream {
            b.extend(decode_all(&mut single, std::slice::from_ref(byte)));
        }
        prop_assert_eq!(&a, &b);
        prop_assert_eq!(whole.stats(), single.stats());
        let want: Vec<Owned> = parts.iter().map(|(m, _)| m.clone()).collect();
        prop_assert_eq!(&a, &want);
        let s = whole.stats();
        prop_assert_eq!(s.frames_ok, parts.len() as u64);
        let junk: usize = parts.iter().map(|(_, j)| j.len()).sum();
        prop_assert_eq!(s.bytes_skipped, junk as u64);
    }
}
