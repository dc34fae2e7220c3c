//! Fuzzed inputs never panic the core, never produce a non-finite or out-of-range joint
//! command, and never exceed the joint speed limits.

mod common;

use common::*;
use hmctr_kinematics::Titan2;
use hmctr_servo::core::{Input, Inputs, ServoCore};
use hmctr_titan_link::{Feedback, SetpointFlags, StatusFlags};
use proptest::prelude::*;
use shared_types::{AssistedTwist, ExecutiveMode, MasterState, Segment};

fn wild_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -3.0f64..3.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => any::<f64>(),
    ]
}

fn six() -> impl Strategy<Value = [f64; 6]> {
    proptest::array::uniform6(wild_f64())
}

#[derive(Debug, Clone)]
struct Cycle {
    feedback: Option<([f64; 6], u16)>,
    mode: Option<(u8, u64, u64)>,
    twist: Option<([f64; 6], u64)>,
    master: Option<([f64; 6], u16, u8, u8, f64, u64)>,
    segment: Option<([f64; 6], f64, f64, u64)>,
    estop: Option<u8>,
}

fn cycle() -> impl Strategy<Value = Cycle> {
    (
        proptest::option::weighted(0.9, (six(), any::<u16>())),
        proptest::option::of((0u8..6, 0u64..4, 0u64..400_000_000)),
        proptest::option::of((six(), 0u64..200_000_000)),
        proptest::option::of((
            six(),
            any::<u16>(),
            0u8..3,
            0u8..3,
            wild_f64(),
            0u64..200_000_000,
        )),
        proptest::option::of((six(), wild_f64(), wild_f64(), 0u64..4)),
        proptest::option::weighted(0.02, 0u8..4),
    )
        .prop_map(|(feedback, mode, twist, master, segment, estop)| Cycle {
            feedback,
            mode,
            twist,
            master,
            segment,
            estop,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_input_sequence_keeps_commands_finite_and_within_limits(
        cycles in proptest::collection::vec(cycle(), 1..400)
    ) {
        let model = Titan2::nominal();
        let mut core = ServoCore::new(model.clone(), &config());
        let mut now = 1_000_000_000u64;
        // Where the arm was last commanded (or measured, before the first drive command).
        let mut prev_q: Option<[f64; 6]> = None;
        for c in &cycles {
            now += DT_NS;
            if let Some(a) = c.estop {
                core.estop_request(a);
            }
            let inputs = Inputs {
                now_ns: now,
                feedback: c.feedback.map(|(q, status)| Feedback {
                    status: StatusFlags(status),
                    q,
                    ..Feedback::default()
                }),
                mode: c.mode.map(|(m, id, age)| Input {
                    sample: ExecutiveMode { controller_mode: m, segment_id: id, ..Default::default() },
                    age_ns: age,
                }),
                twist: c.twist.map(|(v, age)| Input {
                    sample: AssistedTwist { twist: v, ..Default::default() },
                    age_ns: age,
                }),
                master: c.master.map(|(j, buttons, freeze, healthy, gripper, age)| Input {
                    sample: MasterState { joints: j, buttons, freeze, link_healthy: healthy, gripper, ..Default::default() },
                    age_ns: age,
                }),
                segment: c.segment.map(|(q, d, g, id)| Input {
                    sample: Segment { q_goal: q, duration_s: d, gripper: g, segment_id: id, ..Default::default() },
                    age_ns: 0,
                }),
            };
            let sp = core.step(&inputs);
            prop_assert!(sp.q.iter().chain(&sp.qd).all(|v| v.is_finite()) || !sp.flags.contains(SetpointFlags::DRIVE),
                "non-finite drive command {:?}", sp);
            if sp.flags.contains(SetpointFlags::DRIVE) {
                prop_assert!(sp.gripper.is_finite() && (0.0..=1.0).contains(&sp.gripper));
                for (i, l) in model.limits.iter().enumerate() {
                    let outside = |q: f64| (l.min - q).max(q - l.max).max(0.0);
                    // Inside the range, or (measured outside) no further out than before.
                    let allowed = prev_q.map(|p| outside(p[i])).unwrap_or(f64::INFINITY);
                    prop_assert!(outside(sp.q[i]) <= allowed + 1e-12, "joint {} driven out to {}", i, sp.q[i]);
                    prop_assert!(sp.qd[i].abs() <= l.max_vel + 1e-9, "joint {} speed {}", i, sp.qd[i]);
                }
                prev_q = Some(sp.q);
            } else {
                // Without drive the next command restarts from a measured pose.
                prev_q = None;
            }
        }
    }
}
