//! Titan codec tests: layout, wire values, round trips, the Titan's own
//! sync and types. The generic framing properties (garbage, byte at a time,
//! no panic, counters) are tested once in `hmctr-serial-frame`.

use hmctr_titan_link::*;
use proptest::prelude::*;

/// Push all of `bytes`, draining frames whenever the buffer fills.
fn decode_all(dec: &mut Decoder, mut bytes: &[u8]) -> Vec<Frame> {
    let mut frames = Vec::new();
    loop {
        let n = dec.push(bytes);
        bytes = &bytes[n..];
        while let Some(f) = dec.next_frame() {
            frames.push(f);
        }
        if bytes.is_empty() {
            return frames;
        }
        assert!(n > 0 || dec.buffered() < DECODER_CAPACITY, "decoder wedged");
    }
}

fn setpoint_bytes(sp: &Setpoint, seq: u16) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_setpoint(sp, seq, &mut buf);
    buf[..n].to_vec()
}

fn feedback_bytes(fb: &Feedback, seq: u16) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_feedback(fb, seq, &mut buf);
    buf[..n].to_vec()
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

const Q_TOL: f64 = 0.5e-6 + 1e-12; // half a µrad
const GRIP_TOL: f64 = 0.5e-4 + 1e-12;
const WRENCH_TOL: f64 = 0.5e-3 + 1e-9;

fn arb_joints() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-20.0f64..20.0)
}

fn arb_setpoint() -> impl Strategy<Value = Setpoint> {
    (any::<u8>(), arb_joints(), arb_joints(), 0.0f64..=1.0).prop_map(|(f, q, qd, g)| Setpoint {
        flags: SetpointFlags(f),
        q,
        qd,
        gripper: g,
    })
}

fn arb_feedback() -> impl Strategy<Value = Feedback> {
    (
        any::<u16>(),
        arb_joints(),
        arb_joints(),
        0.0f64..=1.0,
        prop::array::uniform6(-1e5f64..1e5),
        any::<u16>(),
    )
        .prop_map(|(s, q, qd, g, wrench, ack)| Feedback {
            status: StatusFlags(s),
            q,
            qd,
            gripper: g,
            wrench,
            ack_seq: ack,
        })
}

#[derive(Clone, Debug)]
enum Msg {
    Sp(Setpoint, u16),
    Fb(Feedback, u16),
}

fn arb_msg() -> impl Strategy<Value = Msg> {
    prop_oneof![
        (arb_setpoint(), any::<u16>()).prop_map(|(s, q)| Msg::Sp(s, q)),
        (arb_feedback(), any::<u16>()).prop_map(|(f, q)| Msg::Fb(f, q)),
    ]
}

fn msg_bytes(m: &Msg) -> Vec<u8> {
    match m {
        Msg::Sp(s, seq) => setpoint_bytes(s, *seq),
        Msg::Fb(f, seq) => feedback_bytes(f, *seq),
    }
}

fn matches(m: &Msg, f: &Frame) -> bool {
    match (m, f) {
        (Msg::Sp(a, sa), Frame::Setpoint { seq, setpoint: b }) => {
            sa == seq
                && a.flags == b.flags
                && close(&a.q, &b.q, Q_TOL)
                && close(&a.qd, &b.qd, Q_TOL)
                && (a.gripper - b.gripper).abs() <= GRIP_TOL
        }
        (Msg::Fb(a, sa), Frame::Feedback { seq, feedback: b }) => {
            sa == seq
                && a.status == b.status
                && close(&a.q, &b.q, Q_TOL)
                && close(&a.qd, &b.qd, Q_TOL)
                && (a.gripper - b.gripper).abs() <= GRIP_TOL
                && close(&a.wrench, &b.wrench, WRENCH_TOL)
                && a.ack_seq == b.ack_seq
        }
        _ => false,
    }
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
fn frame_lengths_and_layout() {
    let bytes = setpoint_bytes(&Setpoint::default(), 0x1234);
    assert_eq!(bytes.len(), SETPOINT_FRAME_LEN);
    assert_eq!(SETPOINT_FRAME_LEN, 59);
    assert_eq!(FEEDBACK_FRAME_LEN, 86);
    assert_eq!(&bytes[..6], &[0xA5, 0x5A, 51, 0x01, 0x34, 0x12]);
    let crc = crc16_ccitt_false(&bytes[2..57]);
    assert_eq!(&bytes[57..], &crc.to_le_bytes());

    let fb = feedback_bytes(&Feedback::default(), 7);
    assert_eq!(&fb[..6], &[0xA5, 0x5A, 78, 0x81, 7, 0]);
}

#[test]
fn known_wire_values() {
    let sp = Setpoint {
        flags: SetpointFlags::DRIVE | SetpointFlags::RESET_FAULT,
        q: [1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        qd: [0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        gripper: 0.25,
    };
    let b = setpoint_bytes(&sp, 1);
    assert_eq!(b[6], 0b1001);
    assert_eq!(&b[7..11], &1_000_000i32.to_le_bytes());
    assert_eq!(&b[11..15], &(-1_000_000i32).to_le_bytes());
    assert_eq!(&b[31..35], &500_000i32.to_le_bytes());
    assert_eq!(&b[55..57], &2500u16.to_le_bytes());
}

#[test]
fn non_finite_and_out_of_range_saturate() {
    let sp = Setpoint {
        flags: SetpointFlags::empty(),
        q: [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e12, -1e12, 0.0],
        qd: [0.0; 6],
        gripper: f64::NAN,
    };
    let mut dec = Decoder::new();
    let frames = decode_all(&mut dec, &setpoint_bytes(&sp, 0));
    let Frame::Setpoint { setpoint, .. } = frames[0] else {
        panic!("expected setpoint")
    };
    let max = f64::from(i32::MAX) / 1e6;
    let min = f64::from(i32::MIN) / 1e6;
    assert_eq!(setpoint.q, [0.0, max, min, max, min, 0.0]);
    assert_eq!(setpoint.gripper, 0.0);

    for (g, want) in [(2.0, 1.0), (-1.0, 0.0), (f64::INFINITY, 1.0)] {
        let sp = Setpoint {
            gripper: g,
            ..Setpoint::default()
        };
        let frames = decode_all(&mut dec, &setpoint_bytes(&sp, 0));
        let Frame::Setpoint { setpoint, .. } = frames[0] else {
            panic!("expected setpoint")
        };
        assert_eq!(setpoint.gripper, want);
    }
}

#[test]
fn flags_behave() {
    let mut f = SetpointFlags::DRIVE | SetpointFlags::BRAKE;
    assert!(f.contains(SetpointFlags::DRIVE));
    assert!(f.contains(SetpointFlags::DRIVE | SetpointFlags::BRAKE));
    assert!(!f.contains(SetpointFlags::DRIVE | SetpointFlags::ESTOP));
    assert!(f.intersects(SetpointFlags::BRAKE | SetpointFlags::ESTOP));
    f.remove(SetpointFlags::BRAKE);
    assert_eq!(f, SetpointFlags::DRIVE);
    f.set(SetpointFlags::ESTOP, true);
    assert_eq!(f.bits(), 0b101);
    let mut s = StatusFlags::empty();
    assert!(s.is_empty());
    s |= StatusFlags::FAULT;
    assert_eq!(s.bits(), 1 << 5);
}

#[test]
fn every_single_bit_flip_is_rejected() {
    let fb = Feedback {
        q: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        ack_seq: 42,
        ..Feedback::default()
    };
    let good = feedback_bytes(&fb, 9);
    for bit in 0..good.len() * 8 {
        let mut bad = good.clone();
        bad[bit / 8] ^= 1 << (bit % 8);
        let mut dec = Decoder::new();
        let frames = decode_all(&mut dec, &bad);
        assert!(frames.is_empty(), "bit {bit} flip decoded: {frames:?}");
    }
}

#[test]
fn counters_count() {
    let mut dec = Decoder::new();
    let good = setpoint_bytes(&Setpoint::default(), 1);

    // Plain garbage without any sync byte.
    decode_all(&mut dec, &[0u8; 10]);
    assert_eq!(dec.stats().bytes_skipped, 10);

    // CRC error: corrupt a payload byte.
    let mut bad = good.clone();
    bad[10] ^= 0x40;
    decode_all(&mut dec, &bad);
    assert_eq!(dec.stats().crc_errors, 1);

    // Unknown type.
    decode_all(&mut dec, &[0xA5, 0x5A, 51, 0x42, 0, 0]);
    assert_eq!(dec.stats().unknown_type, 1);

    // Known type, wrong length.
    decode_all(&mut dec, &[0xA5, 0x5A, 50, 0x01, 0, 0]);
    assert_eq!(dec.stats().bad_length, 1);

    let frames = decode_all(&mut dec, &good);
    assert_eq!(frames.len(), 1);
    let s = dec.stats();
    assert_eq!(s.frames_ok, 1);
    assert_eq!(dec.buffered(), 0);
    // Every byte that was not part of the good frame was skipped.
    assert_eq!(s.bytes_skipped, (10 + bad.len() + 6 + 6) as u64);
}

#[test]
fn mixed_stream_with_garbage_decodes_in_order() {
    let sp = Setpoint {
        q: [0.1; 6],
        ..Setpoint::default()
    };
    let fb = Feedback {
        ack_seq: 4,
        ..Feedback::default()
    };
    let mut stream = vec![0x00, SYNC0, 0x13];
    stream.extend(setpoint_bytes(&sp, 1));
    stream.extend([SYNC0, SYNC1, 51]);
    stream.extend(feedback_bytes(&fb, 2));
    let mut dec = Decoder::new();
    let mut frames = Vec::new();
    for b in &stream {
        frames.extend(decode_all(&mut dec, std::slice::from_ref(b)));
    }
    assert!(matches(&Msg::Sp(sp, 1), &frames[0]));
    assert!(matches(&Msg::Fb(fb, 2), &frames[1]));
    assert_eq!(frames.len(), 2);
    assert_eq!(dec.stats().bytes_skipped, 6);
}

#[test]
fn sync_pair_inside_payload_does_not_lose_following_frames() {
    // q[0] = 0x5AA5 µrad puts "A5 5A" inside the payload.
    let sp = Setpoint {
        q: [
            f64::from(0x005A_A5A5u32 as i32) / 1e6,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        ..Setpoint::default()
    };
    let one = setpoint_bytes(&sp, 0x5AA5);
    let mut stream = one[20..].to_vec(); // tail of a frame: starts mid-payload
    stream.extend_from_slice(&one);
    stream.extend_from_slice(&one);
    let mut dec = Decoder::new();
    assert_eq!(decode_all(&mut dec, &stream).len(), 2);
}

// ---------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------

proptest! {
    #[test]
    fn valid_frames_round_trip(msg in arb_msg()) {
        let mut dec = Decoder::new();
        let frames = decode_all(&mut dec, &msg_bytes(&msg));
        prop_assert_eq!(frames.len(), 1);
        prop_assert!(matches(&msg, &frames[0]), "{:?} vs {:?}", msg, frames[0]);
        prop_assert_eq!(dec.buffered(), 0);
    }
}
