//! Mini-master codec tests: layout, validation, round trips, garbage,
//! byte-at-a-time and a frame split across reads.

use hmctr_master_link::*;
use hmctr_serial_frame::{crc16_ccitt_false, encode_frame};
use proptest::prelude::*;

/// Push all of `bytes`, draining messages whenever the buffer fills.
fn decode_all(dec: &mut Decoder, mut bytes: &[u8]) -> Vec<Message> {
    let mut out = Vec::new();
    loop {
        let n = dec.push(bytes);
        bytes = &bytes[n..];
        while let Some(m) = dec.next_message() {
            out.push(m);
        }
        if bytes.is_empty() {
            return out;
        }
        assert!(n > 0 || dec.buffered() < DECODER_CAPACITY, "decoder wedged");
    }
}

fn bytes_of(m: &Message) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = match m {
        Message::Poll { seq } => encode_poll(*seq, &mut buf),
        Message::Sample { seq, sample } => encode_sample(sample, *seq, &mut buf),
        Message::Screen { seq, screen } => encode_screen_line(screen, *seq, &mut buf),
    };
    buf[..n].to_vec()
}

fn arb_sample() -> impl Strategy<Value = Sample> {
    (
        prop::array::uniform6(any::<i32>()),
        0u16..=KEY_MASK,
        any::<bool>(),
        SQUEEZE_CLOSED..=SQUEEZE_OPEN,
        any::<u16>(),
    )
        .prop_map(|(counts, keys, freeze, squeeze, sample_seq)| Sample {
            counts,
            keys,
            freeze,
            squeeze,
            sample_seq,
        })
}

fn arb_message() -> impl Strategy<Value = Message> {
    prop_oneof![
        any::<u16>().prop_map(|seq| Message::Poll { seq }),
        (arb_sample(), any::<u16>()).prop_map(|(sample, seq)| Message::Sample { seq, sample }),
        (0u8..8, "[ -~]{0,45}", any::<u16>()).prop_map(|(line, text, seq)| Message::Screen {
            seq,
            screen: ScreenLine::new(line, &text).unwrap(),
        }),
    ]
}

// ---------------------------------------------------------------------------
// Fixed cases
// ---------------------------------------------------------------------------

#[test]
fn frame_lengths_and_layout() {
    assert_eq!(
        (POLL_FRAME_LEN, SAMPLE_FRAME_LEN, SCREEN_FRAME_LEN),
        (8, 38, 49)
    );
    let poll = bytes_of(&Message::Poll { seq: 0x0102 });
    assert_eq!(&poll[..6], &[0x4D, 0x4D, 0, 0x10, 0x02, 0x01]);
    assert_eq!(&poll[6..], &crc16_ccitt_false(&poll[2..6]).to_le_bytes());

    let sample = Sample {
        counts: [1, -1, 651, 0, 0, 0x0102_0304],
        keys: 0b1000_0000_0101,
        freeze: true,
        squeeze: -100,
        sample_seq: 0xBEEF,
    };
    let b = bytes_of(&Message::Sample { seq: 7, sample });
    assert_eq!(&b[..6], &[0x4D, 0x4D, 30, 0x90, 7, 0]);
    assert_eq!(&b[6..10], &1i32.to_le_bytes());
    assert_eq!(&b[10..14], &(-1i32).to_le_bytes());
    assert_eq!(&b[26..30], &[4, 3, 2, 1]);
    assert_eq!(&b[30..32], &[0b0000_0101, 0b1000]);
    assert_eq!(b[32], 1);
    assert_eq!(b[33], 0x9C); // -100 as i8
    assert_eq!(&b[34..36], &[0xEF, 0xBE]);

    let mut buf = [0u8; MAX_FRAME];
    let n = encode_screen(3, "HELLO", 9, &mut buf).unwrap();
    assert_eq!(n, 49);
    assert_eq!(&buf[..7], &[0x4D, 0x4D, 41, 0x20, 9, 0, 3]);
    assert_eq!(&buf[7..12], b"HELLO");
    assert!(buf[12..47].iter().all(|&c| c == b' '));
}

#[test]
fn screen_text_is_fitted() {
    let s = ScreenLine::new(0, "Grüße → ok").unwrap();
    assert_eq!(s.as_str().trim_end(), "Gr??e ? ok");
    let long = "0123456789".repeat(5);
    assert_eq!(ScreenLine::new(7, &long).unwrap().as_str(), &long[..40]);
    assert_eq!(ScreenLine::new(0, "").unwrap().as_str(), " ".repeat(40));
    assert!(ScreenLine::new(8, "x").is_none());
    let mut buf = [0u8; MAX_FRAME];
    assert_eq!(encode_screen(8, "x", 0, &mut buf), None);
}

#[test]
fn encoder_keeps_fields_in_range() {
    let sample = Sample {
        keys: 0xFFFF,
        squeeze: -128,
        ..Sample::default()
    };
    let mut dec = Decoder::new();
    let got = decode_all(&mut dec, &bytes_of(&Message::Sample { seq: 1, sample }));
    let [Message::Sample { sample: s, .. }] = got[..] else {
        panic!("{got:?}")
    };
    assert_eq!((s.keys, s.squeeze), (KEY_MASK, SQUEEZE_CLOSED));
    assert!(s.key_held(11) && !s.key_held(12));
}

/// A frame with a good CRC but the given payload.
fn forged(ty: u8, payload: &[u8]) -> Vec<u8> {
    let mut buf = [0u8; 64];
    let n = encode_frame(&mut buf, SYNC, ty, 0, payload).unwrap();
    buf[..n].to_vec()
}

#[test]
fn out_of_range_fields_are_refused_and_counted() {
    let good_sample = bytes_of(&Message::Sample {
        seq: 0,
        sample: Sample::default(),
    });
    let payload = &good_sample[6..6 + SAMPLE_LEN];
    let mut bad = Vec::new();
    for (at, value) in [(25, 0x10u8), (26, 2), (27, 101), (27, 0x80)] {
        let mut p = payload.to_vec();
        p[at] = value;
        bad.push(forged(TYPE_SAMPLE, &p));
    }
    let mut line = [b' '; SCREEN_LEN];
    line[0] = 8;
    bad.push(forged(TYPE_SCREEN, &line));
    line[0] = 0;
    line[5] = 0x07; // BEL
    bad.push(forged(TYPE_SCREEN, &line));
    line[5] = 0xC3;
    bad.push(forged(TYPE_SCREEN, &line));

    let mut dec = Decoder::new();
    for b in &bad {
        assert!(decode_all(&mut dec, b).is_empty());
    }
    assert_eq!(dec.invalid_fields(), bad.len() as u64);
    assert_eq!(dec.stats().frames_ok, bad.len() as u64);
    // And the decoder is not disturbed by them.
    assert_eq!(decode_all(&mut dec, &good_sample).len(), 1);
}

#[test]
fn other_links_frames_are_not_taken() {
    // A Titan-style frame (A5 5A sync) and a frame with our sync but an
    // unknown type.
    let mut buf = [0u8; 64];
    let n = encode_frame(&mut buf, [0xA5, 0x5A], TYPE_POLL, 0, &[]).unwrap();
    let mut dec = Decoder::new();
    assert!(decode_all(&mut dec, &buf[..n]).is_empty());
    assert!(decode_all(&mut dec, &forged(0x81, &[0; 4])).is_empty());
    assert_eq!(dec.stats().unknown_type, 1);
    // A poll with a payload is a bad length.
    assert!(decode_all(&mut dec, &forged(TYPE_POLL, &[0])).is_empty());
    assert_eq!(dec.stats().bad_length, 1);
}

#[test]
fn frame_split_across_reads() {
    let sample = Sample {
        counts: [10, 20, 30, 40, 50, 60],
        keys: 1 << 4,
        freeze: false,
        squeeze: 100,
        sample_seq: 3,
    };
    let mut stream = bytes_of(&Message::Sample { seq: 11, sample });
    stream.extend(bytes_of(&Message::Poll { seq: 12 }));
    // Reads as a tty might deliver them: header split, body split, the
    // second frame starting mid-read.
    let mut dec = Decoder::new();
    let mut got = Vec::new();
    for part in [
        &stream[..3],
        &stream[3..17],
        &stream[17..37],
        &stream[37..41],
        &stream[41..],
    ] {
        got.extend(decode_all(&mut dec, part));
        if got.is_empty() {
            assert!(dec.buffered() > 0);
        }
    }
    assert_eq!(
        got,
        vec![
            Message::Sample { seq: 11, sample },
            Message::Poll { seq: 12 }
        ]
    );
    assert_eq!(dec.buffered(), 0);
}

// ---------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------

proptest! {
    #[test]
    fn messages_round_trip(m in arb_message()) {
        let mut dec = Decoder::new();
        let got = decode_all(&mut dec, &bytes_of(&m));
        prop_assert_eq!(got, vec![m]);
        prop_assert_eq!(dec.buffered(), 0);
        prop_assert_eq!(dec.invalid_fields(), 0);
    }

    #[test]
    fn random_bytes_never_yield_messages_nor_panic(
        bytes in prop::collection::vec(prop_oneof![
            Just(0x4Du8), Just(0u8), Just(30u8), Just(41u8),
            Just(TYPE_POLL), Just(TYPE_SAMPLE), Just(TYPE_SCREEN), any::<u8>()
        ], 0..3000),
        chunk in 1usize..100,
    ) {
        let mut dec = Decoder::new();
        let mut got = Vec::new();
        for c in bytes.chunks(chunk) {
            got.extend(decode_all(&mut dec, c));
        }
        // An empty poll needs only a 16-bit CRC to line up after
        // "MM 00 10": by chance that is possible, anything else is not.
        prop_assert!(got.iter().all(|m| matches!(m, Message::Poll { .. })), "{:?}", got);
        prop_assert!(dec.buffered() < DECODER_CAPACITY);
    }

    #[test]
    fn messages_in_garbage_byte_at_a_time(
        parts in prop::collection::vec(
            (arb_message(), prop::collection::vec(any::<u8>(), 0..40)), 1..8),
    ) {
        let mut stream = Vec::new();
        for (m, junk) in &parts {
            stream.extend(junk);
            stream.extend(bytes_of(m));
        }
        let mut whole = Decoder::new();
        let a = decode_all(&mut whole, &stream);
        let mut single = Decoder::new();
        let mut b = Vec::new();
        for byte in &stream {
            b.extend(decode_all(&mut single, std::slice::from_ref(byte)));
        }
        let want: Vec<Message> = parts.iter().map(|(m, _)| *m).collect();
        prop_assert_eq!(&a, &want);
        prop_assert_eq!(&b, &want);
        prop_assert_eq!(whole.stats(), single.stats());
    }
}
