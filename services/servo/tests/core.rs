//! The servo core's behaviour, cycle by cycle, against a perfect plant (no processes).

#![allow(clippy::needless_range_loop)] // joint loops index several arrays at once

mod common;

use common::*;
use hmctr_kinematics::Titan2;
use hmctr_servo::core::{Input, Inputs, ModeRequest, Safety, SafetyEvent, ServoEvents};
use hmctr_servo::ServoConfig;
use hmctr_titan_link::SetpointFlags;
use shared_types::{
    AssistedTwist, ControllerMode, EstopAction, ExecutiveMode, MasterButtons, MasterState,
    MotionState, ServoFaults,
};

fn twist(v: [f64; 6], age_ns: u64) -> Option<Input<AssistedTwist>> {
    Some(Input {
        sample: AssistedTwist {
            twist: v,
            ..Default::default()
        },
        age_ns,
    })
}

#[test]
fn pause_holds_where_the_arm_is() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    for _ in 0..100 {
        let m = b.mode(ControllerMode::Pause, 0);
        let sp = b.step(Inputs {
            mode: m,
            ..Default::default()
        });
        assert!(sp.flags.contains(SetpointFlags::DRIVE));
        assert_eq!(sp.q, q0);
    }
    assert_eq!(b.core.motion(), MotionState::Holding);
}

#[test]
fn traj_reaches_the_goal_within_limits_and_reports_done() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut goal = q0;
    goal[0] += 0.4;
    goal[1] -= 0.2;
    goal[2] += 0.3;
    goal[5] -= 0.5;
    let mut b = Bench::new(q0);
    let mut prev_qd = [0.0; 6];
    let mut done_at = None;
    for k in 0..6000 {
        let m = b.mode(ControllerMode::Traj, 7);
        let sp = b.step(Inputs {
            mode: m,
            segment: segment(7, goal, 2.0),
            ..Default::default()
        });
        for (i, l) in model.limits.iter().enumerate() {
            assert!(
                sp.qd[i].abs() <= l.max_vel + 1e-9,
                "joint {i} speed {}",
                sp.qd[i]
            );
            let acc = (sp.qd[i] - prev_qd[i]) / 1e-3;
            assert!(
                acc.abs() <= l.max_acc + 1e-6,
                "joint {i} acceleration {acc} at {k}"
            );
            assert!(sp.q[i] >= l.min && sp.q[i] <= l.max);
        }
        prev_qd = sp.qd;
        let (id, progress, done) = b.core.segment();
        assert_eq!(id, 7);
        if done {
            done_at = Some(k);
            assert!((progress - 1.0).abs() < 1e-12);
            break;
        }
    }
    let k = done_at.expect("segment never reported done");
    assert!(
        (1990..2200).contains(&k),
        "done after {k} cycles for a 2 s segment"
    );
    for i in 0..6 {
        assert!((b.fb.q[i] - goal[i]).abs() < 1e-3);
    }
}

#[test]
fn a_segment_too_fast_for_the_joints_is_stretched_not_forced() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut goal = q0;
    goal[0] += 1.0;
    let mut b = Bench::new(q0);
    let mut peak: f64 = 0.0;
    for _ in 0..20_000 {
        let m = b.mode(ControllerMode::Traj, 3);
        let sp = b.step(Inputs {
            mode: m,
            segment: segment(3, goal, 0.05),
            ..Default::default()
        });
        peak = peak.max(sp.qd[0].abs());
        if b.core.segment().2 {
            break;
        }
    }
    assert!(b.core.segment().2);
    assert!(peak <= model.limits[0].max_vel + 1e-9);
}

#[test]
fn bad_segments_are_rejected_and_the_arm_holds() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    for (name, goal, dur) in [
        (
            "NaN goal",
            {
                let mut g = q0;
                g[2] = f64::NAN;
                g
            },
            1.0,
        ),
        (
            "outside limits",
            {
                let mut g = q0;
                g[1] = model.limits[1].max + 0.1;
                g
            },
            1.0,
        ),
        ("zero duration", q0, 0.0),
        ("infinite duration", q0, f64::INFINITY),
    ] {
        let mut b = Bench::new(q0);
        for _ in 0..50 {
            let m = b.mode(ControllerMode::Traj, 9);
            let sp = b.step(Inputs {
                mode: m,
                segment: segment(9, goal, dur),
                ..Default::default()
            });
            assert_eq!(sp.q, q0, "{name}");
        }
        assert!(
            b.core.faults().contains(ServoFaults::SEGMENT_REJECTED),
            "{name}"
        );
        assert_eq!(b.core.rejected_inputs(), 1, "{name}: counted once");
    }
}

#[test]
fn stale_twist_decelerates_to_rest_within_stop_time_and_holds() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    let v = [0.15, 0.0, 0.0, 0.0, 0.0, 0.0];
    for _ in 0..500 {
        let m = b.mode(ControllerMode::Teleopas, 0);
        b.step(Inputs {
            mode: m,
            twist: twist(v, 0),
            ..Default::default()
        });
    }
    assert_eq!(b.core.motion(), MotionState::Following);
    assert!(b.last.qd.iter().any(|v| v.abs() > 1e-3));
    // The twist publisher dies: its last sample only ages.
    let stop_time_cycles = 300;
    let mut rest_at = None;
    for k in 0..1000u64 {
        let m = b.mode(ControllerMode::Teleopas, 0);
        let sp = b.step(Inputs {
            mode: m,
            twist: twist(v, 60_000_000 + k * DT_NS),
            ..Default::default()
        });
        if sp.qd.iter().all(|v| *v == 0.0) && rest_at.is_none() {
            rest_at = Some(k);
        }
        if let Some(r) = rest_at {
            assert!(
                sp.qd.iter().all(|v| *v == 0.0),
                "moved again at {k} after rest at {r}"
            );
        }
    }
    let r = rest_at.expect("never came to rest");
    assert!(
        r <= stop_time_cycles + 1,
        "rest after {r} cycles, stop time is {stop_time_cycles}"
    );
    assert_eq!(b.core.motion(), MotionState::Holding);
}

#[test]
fn nan_and_implausible_twists_are_rejected_and_counted() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    for (bad, why) in [
        (
            [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
            shared_types::Rejection::TwistNotFinite,
        ),
        (
            [0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
            shared_types::Rejection::TwistNotFinite,
        ),
        (
            [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            shared_types::Rejection::TwistTooFast,
        ),
    ] {
        let m = b.mode(ControllerMode::Teleopas, 0);
        let sp = b.step(Inputs {
            mode: m,
            twist: twist(bad, 0),
            ..Default::default()
        });
        assert!(sp.q.iter().chain(&sp.qd).all(|v| v.is_finite()));
        assert_eq!(sp.q, q0);
        // The state says why, not only how many.
        let mut s = shared_types::ServoState::default();
        b.core.fill_state(&mut s);
        assert_eq!(s.last_rejection, why as u8, "{bad:?}");
    }
    assert_eq!(b.core.rejected_inputs(), 3);
}

#[test]
fn estop_latches_holds_until_reset_and_needs_a_fresh_request() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut goal = q0;
    goal[0] += 0.5;
    let mut b = Bench::new(q0);
    for _ in 0..300 {
        let m = b.mode(ControllerMode::Traj, 1);
        b.step(Inputs {
            mode: m,
            segment: segment(1, goal, 2.0),
            ..Default::default()
        });
    }
    b.core.estop_request(EstopAction::Stop as u8);
    for _ in 0..500 {
        let m = b.mode(ControllerMode::Traj, 1);
        let sp = b.step(Inputs {
            mode: m,
            segment: segment(1, goal, 2.0),
            ..Default::default()
        });
        assert!(sp.flags.contains(SetpointFlags::ESTOP) && sp.flags.contains(SetpointFlags::BRAKE));
        assert!(!sp.flags.contains(SetpointFlags::DRIVE));
    }
    let held = b.fb.q;
    assert!(b.core.estop_latched());
    b.core.estop_request(EstopAction::Reset as u8);
    // Reset alone does not resume the interrupted move.
    for _ in 0..200 {
        let m = b.mode(ControllerMode::Traj, 1);
        let sp = b.step(Inputs {
            mode: m,
            segment: segment(1, goal, 2.0),
            ..Default::default()
        });
        assert!(sp.flags.contains(SetpointFlags::DRIVE));
        assert_eq!(sp.q, held);
        assert!(
            b.core.faults().contains(ServoFaults::NOT_ARMED),
            "the hold says why"
        );
    }
    // PAUSE acknowledges; TRAJ again resumes toward the same goal.
    let m = b.mode(ControllerMode::Pause, 0);
    b.step(Inputs {
        mode: m,
        ..Default::default()
    });
    for _ in 0..5000 {
        let m = b.mode(ControllerMode::Traj, 1);
        b.step(Inputs {
            mode: m,
            segment: segment(1, goal, 2.0),
            ..Default::default()
        });
        if b.core.segment().2 {
            break;
        }
    }
    assert!(b.core.segment().2, "resumed move finished");
    assert!((b.fb.q[0] - goal[0]).abs() < 1e-3);
}

#[test]
fn unreadable_estop_requests_stop_too() {
    let mut b = Bench::new(home(&Titan2::nominal()));
    b.step(Inputs::default());
    b.core.estop_request(200);
    assert!(b.core.estop_latched());
    assert_eq!(b.core.rejected_inputs(), 1);
}

#[test]
fn the_master_estop_key_latches() {
    let mut b = Bench::new(home(&Titan2::nominal()));
    let master = Some(Input {
        sample: MasterState {
            buttons: MasterButtons::ESTOP.bits(),
            link_healthy: 1,
            ..Default::default()
        },
        age_ns: 0,
    });
    let sp = b.step(Inputs {
        master,
        ..Default::default()
    });
    assert!(sp.flags.contains(SetpointFlags::ESTOP));
}

#[test]
fn stale_link_brakes_and_restarts_from_the_measured_pose() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    b.step(Inputs::default());
    assert_eq!(b.core.link_losses(), 0);
    // No feedback for longer than link.timeout_ms (50 ms): the bench always supplies
    // feedback, so step the core directly.
    let mut now = b.now;
    let mut sp = b.last;
    for _ in 0..60 {
        now += DT_NS;
        sp = b.core.step(&Inputs {
            now_ns: now,
            ..Default::default()
        });
    }
    assert!(sp.flags.contains(SetpointFlags::BRAKE) && !sp.flags.contains(SetpointFlags::DRIVE));
    assert!(b.core.faults().contains(ServoFaults::LINK_STALE));
    assert_eq!(
        b.core.link_losses(),
        1,
        "one loss, counted once however long it lasts"
    );
    // The arm was moved by hand meanwhile; the servo resumes from where it is.
    let mut moved = q0;
    moved[3] += 0.1;
    b.now = now;
    b.fb.q = moved;
    let sp = b.step(Inputs::default());
    assert!(sp.flags.contains(SetpointFlags::DRIVE));
    assert_eq!(sp.q, moved);
    assert_eq!(b.core.link_losses(), 1, "the link's return is not a loss");
}

#[test]
fn teleop_is_position_indexed_and_freeze_reindexes_without_a_jump() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    let master = |joints: [f64; 6], freeze: u8| {
        Some(Input {
            sample: MasterState {
                joints,
                freeze,
                link_healthy: 1,
                gripper: 0.5,
                ..Default::default()
            },
            age_ns: 0,
        })
    };
    let m0 = [0.1, 0.2, -0.3, 0.0, 0.1, 0.0];
    // Indexing: the slave does not jump to the master's absolute pose.
    for _ in 0..10 {
        let m = b.mode(ControllerMode::Teleop, 0);
        let sp = b.step(Inputs {
            mode: m,
            master: master(m0, 0),
            ..Default::default()
        });
        assert_eq!(sp.q, q0);
    }
    // The master moves joint 0 by +0.1 rad: the slave follows by +0.1.
    let mut m1 = m0;
    m1[0] += 0.1;
    for _ in 0..2000 {
        let m = b.mode(ControllerMode::Teleop, 0);
        b.step(Inputs {
            mode: m,
            master: master(m1, 0),
            ..Default::default()
        });
    }
    assert!((b.fb.q[0] - (q0[0] + 0.1)).abs() < 1e-6);
    let slave_before = b.fb.q;
    // Freeze, re-centre the master back to m0, release: the slave stays put.
    for _ in 0..100 {
        let m = b.mode(ControllerMode::Teleop, 0);
        let sp = b.step(Inputs {
            mode: m,
            master: master(m0, 1),
            ..Default::default()
        });
        assert_eq!(sp.q, slave_before);
    }
    for _ in 0..500 {
        let m = b.mode(ControllerMode::Teleop, 0);
        let sp = b.step(Inputs {
            mode: m,
            master: master(m0, 0),
            ..Default::default()
        });
        assert_eq!(sp.q, slave_before, "re-indexed: no jump");
    }
}

#[test]
fn teleopas_moves_the_tool_along_the_twist() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    let p0 = model.fk(&q0.into()).translation.vector;
    let v = [0.0, 0.0, 0.05, 0.0, 0.0, 0.0];
    for _ in 0..1000 {
        let m = b.mode(ControllerMode::Teleopas, 0);
        b.step(Inputs {
            mode: m,
            twist: twist(v, 0),
            ..Default::default()
        });
    }
    let p1 = model.fk(&b.fb.q.into()).translation.vector;
    let d = p1 - p0;
    // About 5 cm up in one second, minus the acceleration ramp; no sideways drift.
    assert!(d.z > 0.04 && d.z < 0.051, "moved {d:?}");
    assert!(d.x.abs() < 2e-3 && d.y.abs() < 2e-3, "drift {d:?}");
}

/// A twist too fast for the joints is slowed as a whole, not joint by joint: clamping each joint
/// on its own would bend the path (and break an assist's plane). A noisy operator twist —
/// alternating hard left and right along a line, far beyond every joint's acceleration — keeps
/// the tool on that line.
#[test]
fn saturated_twists_keep_their_direction() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut b = Bench::new(q0);
    let p0 = model.fk(&q0.into()).translation.vector;
    let dir = nalgebra::Vector3::new(0.6, -0.3, 0.74).normalize();
    for k in 0..2000 {
        let s = if (k / 5) % 2 == 0 { 0.9 } else { -0.6 };
        let v = dir * s;
        let m = b.mode(ControllerMode::Teleopas, 0);
        let sp = b.step(Inputs {
            mode: m,
            twist: twist([v.x, v.y, v.z, 0.0, 0.0, 0.0], 0),
            ..Default::default()
        });
        for (i, l) in model.limits.iter().enumerate() {
            assert!(sp.qd[i].abs() <= l.max_vel + 1e-9);
        }
    }
    let p1 = model.fk(&b.fb.q.into()).translation.vector;
    let d = p1 - p0;
    let off_line = (d - dir * d.dot(&dir)).norm();
    assert!(d.dot(&dir) > 0.005, "moved only {d:?}");
    eprintln!("along {:.4} m, off the line {off_line:.6} m", d.dot(&dir));
    assert!(
        off_line < 0.02 * d.norm(),
        "{off_line} m off the line after {d:?}"
    );
}

#[test]
fn the_controllers_own_estop_latches_ours_and_a_reset_clears_both() {
    use hmctr_titan_link::StatusFlags;
    let mut b = Bench::new(home(&Titan2::nominal()));
    b.step(Inputs::default());
    b.fb.status = StatusFlags::ESTOP;
    let sp = b.step(Inputs::default());
    assert!(b.core.estop_latched() && sp.flags.contains(SetpointFlags::ESTOP));
    b.core.estop_request(EstopAction::Reset as u8);
    // The controller still reports ESTOP for a few cycles: RESET_FAULT goes out, no re-latch.
    for _ in 0..5 {
        let sp = b.step(Inputs::default());
        assert!(!b.core.estop_latched());
        assert!(
            sp.flags.contains(SetpointFlags::RESET_FAULT)
                && !sp.flags.contains(SetpointFlags::ESTOP)
        );
    }
    b.fb.status = StatusFlags::HYDRAULICS_ON;
    let sp = b.step(Inputs::default());
    assert!(!sp.flags.contains(SetpointFlags::RESET_FAULT));
    // A controller that refuses the reset (ESTOP for over a second) re-latches ours.
    b.fb.status = StatusFlags::ESTOP;
    b.step(Inputs::default());
    assert!(b.core.estop_latched());
    b.core.estop_request(EstopAction::Reset as u8);
    for _ in 0..1100 {
        b.step(Inputs::default());
    }
    assert!(
        b.core.estop_latched(),
        "a refused reset must not leave the arm driven"
    );
}

/// Issue #13: replies cut short on the arm's line around an e-stop reset. The last reply kept
/// from before the gap predates the e-stop (no ESTOP in it), and a reply still in flight when
/// the reset goes out carries the controller's ESTOP: neither is the controller's answer to
/// RESET_FAULT, so the reset goes on until a reply acknowledges it, and no e-stop of the
/// servo's own is latched.
#[test]
fn a_reset_waits_for_the_reply_to_its_reset_frame_not_for_a_stale_one() {
    use hmctr_titan_link::StatusFlags;
    let mut b = Bench::new(home(&Titan2::nominal()));
    for _ in 0..10 {
        b.step(Inputs::default());
    }
    // The e-stop; the controller latches it, but its replies are lost from here on.
    b.core.estop_request(EstopAction::Stop as u8);
    for _ in 0..3 {
        let sp = b.step_without_reply(Inputs::default());
        assert!(sp.flags.contains(SetpointFlags::ESTOP));
    }
    let estop_acked = b.seq;
    b.core.estop_request(EstopAction::Reset as u8);
    for _ in 0..3 {
        let sp = b.step_without_reply(Inputs::default());
        assert!(
            sp.flags.contains(SetpointFlags::RESET_FAULT),
            "the reset stopped on the stale pre-e-stop reply"
        );
    }
    // A late reply to an ESTOP frame: the controller's e-stop, not a refusal, not ours.
    let late = hmctr_titan_link::Feedback {
        status: StatusFlags::ESTOP,
        ack_seq: estop_acked,
        ..b.fb
    };
    let sp = b.step(Inputs {
        feedback: Some(late),
        ..Default::default()
    });
    assert!(
        !b.core.estop_latched(),
        "a spurious e-stop of the servo's own"
    );
    assert!(sp.flags.contains(SetpointFlags::RESET_FAULT));
    // The reply to a RESET_FAULT frame without ESTOP: confirmed, the reset ends.
    b.fb.status = StatusFlags::HYDRAULICS_ON;
    b.step(Inputs::default());
    let sp = b.step(Inputs::default());
    assert!(!b.core.estop_latched());
    assert!(!sp.flags.contains(SetpointFlags::RESET_FAULT));
}

// ---- The safety state machine -------------------------------------------------------------

fn req(mode: ControllerMode, segment_id: u64) -> ModeRequest {
    ModeRequest { mode, segment_id }
}

/// An executive mode sample with an explicit `seq` and age (the bench's is always seq 1, age 0).
fn mode_sample(mode: u8, segment_id: u64, seq: u64, age_ns: u64) -> Option<Input<ExecutiveMode>> {
    Some(Input {
        sample: ExecutiveMode {
            seq,
            segment_id,
            controller_mode: mode,
            ..Default::default()
        },
        age_ns,
    })
}

/// Runs TRAJ toward `goal` as segment `id` for `n` cycles.
fn run_traj(b: &mut Bench, id: u64, goal: [f64; 6], n: usize) -> hmctr_titan_link::Setpoint {
    let mut sp = b.last;
    for _ in 0..n {
        let m = b.mode(ControllerMode::Traj, id);
        sp = b.step(Inputs {
            mode: m,
            segment: segment(id, goal, 2.0),
            ..Default::default()
        });
    }
    sp
}

#[test]
fn safety_transitions_follow_the_rule() {
    use Safety::*;
    let traj1 = req(ControllerMode::Traj, 1);
    let traj2 = req(ControllerMode::Traj, 2);
    let teleop1 = req(ControllerMode::Teleop, 1);
    let pause = ModeRequest::PAUSE;
    let estop = |r| SafetyEvent::Estop { in_force: r };
    let lost = |r| SafetyEvent::LinkLost { in_force: r };
    let ask = SafetyEvent::Request;
    let latched = EstopLatched { since: traj1 };
    let not_armed = NotArmed { since: traj1 };
    // Any e-stop latches, from every state; a second one keeps the first `since`.
    assert_eq!(Armed.next(estop(traj1)), latched);
    assert_eq!(not_armed.next(estop(traj2)), EstopLatched { since: traj2 });
    assert_eq!(latched.next(estop(traj2)), latched);
    // Nothing but a reset clears the latch, and it clears it to not-armed.
    for r in [pause, traj1, traj2] {
        assert_eq!(latched.next(ask(r)), latched, "{r:?}");
    }
    assert_eq!(latched.next(lost(traj2)), EstopLatched { since: traj2 });
    assert_eq!(latched.next(SafetyEvent::Reset), not_armed);
    assert_eq!(Armed.next(SafetyEvent::Reset), Armed);
    assert_eq!(not_armed.next(SafetyEvent::Reset), not_armed);
    // Link loss disarms.
    assert_eq!(Armed.next(lost(traj1)), not_armed);
    // Not armed: the request in force when it disarmed does not re-arm; PAUSE, another segment
    // or another mode does.
    assert_eq!(not_armed.next(ask(traj1)), not_armed);
    assert_eq!(not_armed.next(ask(pause)), Armed);
    assert_eq!(not_armed.next(ask(traj2)), Armed);
    assert_eq!(not_armed.next(ask(teleop1)), Armed);
    assert_eq!(NotArmed { since: pause }.next(ask(pause)), Armed);
    assert_eq!(Armed.next(ask(traj1)), Armed);
}

#[test]
fn after_an_estop_reset_only_a_fresh_request_rearms() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut goal = q0;
    goal[0] += 0.5;
    let mut b = Bench::new(q0);
    run_traj(&mut b, 1, goal, 300);
    b.core.take_events();
    b.core.estop_request(EstopAction::Stop as u8);
    let sp = run_traj(&mut b, 1, goal, 300);
    assert!(sp.flags.contains(SetpointFlags::ESTOP));
    assert_eq!(
        b.core.safety(),
        Safety::EstopLatched {
            since: req(ControllerMode::Traj, 1)
        }
    );
    assert!(b.core.take_events().contains(ServoEvents::ESTOP_LATCHED));
    let held = b.fb.q;

    // The reset clears the latch, not the hold.
    b.core.estop_request(EstopAction::Reset as u8);
    assert_eq!(
        b.core.safety(),
        Safety::NotArmed {
            since: req(ControllerMode::Traj, 1)
        }
    );
    assert!(b.core.take_events().contains(ServoEvents::ESTOP_RESET));
    let not_armed_holds = |b: &mut Bench, inputs: Inputs, what: &str| {
        for _ in 0..100 {
            let sp = b.step(inputs);
            assert!(sp.flags.contains(SetpointFlags::DRIVE), "{what}");
            assert_eq!(sp.q, held, "{what}: held");
            assert!(b.core.faults().contains(ServoFaults::NOT_ARMED), "{what}");
            assert!(matches!(b.core.safety(), Safety::NotArmed { .. }), "{what}");
        }
    };
    // The interrupted request again, even republished with a new seq (a heartbeat): old.
    for seq in [1, 2, 3] {
        let inputs = Inputs {
            mode: mode_sample(ControllerMode::Traj as u8, 1, seq, 0),
            segment: segment(1, goal, 2.0),
            ..Default::default()
        };
        not_armed_holds(&mut b, inputs, "same request");
    }
    // A PAUSE or another segment that is stale, or a mode that cannot be read: no request.
    let stale = 400_000_000;
    for (mode, seg, what) in [
        (ControllerMode::Pause as u8, 0, "stale pause"),
        (ControllerMode::Traj as u8, 2, "stale new segment"),
    ] {
        let inputs = Inputs {
            mode: mode_sample(mode, seg, 9, stale),
            segment: segment(2, q0, 2.0),
            ..Default::default()
        };
        not_armed_holds(&mut b, inputs, what);
    }
    let rejected = b.core.rejected_inputs();
    let inputs = Inputs {
        mode: mode_sample(77, 2, 9, 0),
        ..Default::default()
    };
    not_armed_holds(&mut b, inputs, "unreadable mode");
    assert_eq!(b.core.rejected_inputs(), rejected + 100);

    // A fresh request (another segment) re-arms and runs.
    let mut goal2 = held;
    goal2[1] -= 0.2;
    let sp = run_traj(&mut b, 2, goal2, 1);
    assert_eq!(b.core.safety(), Safety::Armed);
    assert!(!b.core.faults().contains(ServoFaults::NOT_ARMED));
    assert!(sp.flags.contains(SetpointFlags::DRIVE));
    run_traj(&mut b, 2, goal2, 5000);
    assert_eq!(b.core.segment().0, 2);
    assert!(b.core.segment().2, "the new segment finished");
}

#[test]
fn link_loss_holds_not_armed_until_a_fresh_request() {
    let model = Titan2::nominal();
    let q0 = home(&model);
    let mut goal = q0;
    goal[0] += 0.5;
    let mut b = Bench::new(q0);
    run_traj(&mut b, 1, goal, 300);
    assert_eq!(b.core.safety(), Safety::Armed);
    // No feedback for longer than link.timeout_ms, while the executive keeps asking.
    let mut now = b.now;
    for _ in 0..60 {
        now += DT_NS;
        let m = b.mode(ControllerMode::Traj, 1);
        let sp = b.core.step(&Inputs {
            now_ns: now,
            mode: m,
            segment: segment(1, goal, 2.0),
            ..Default::default()
        });
        assert!(!sp.flags.contains(SetpointFlags::ESTOP));
    }
    assert!(b.core.faults().contains(ServoFaults::LINK_STALE));
    assert_eq!(
        b.core.safety(),
        Safety::NotArmed {
            since: req(ControllerMode::Traj, 1)
        }
    );
    assert!(!b.core.estop_latched(), "a link loss is not an e-stop");
    // The link returns; the same request does not pick the move up again.
    b.now = now;
    let held = b.fb.q;
    for _ in 0..200 {
        let sp = run_traj(&mut b, 1, goal, 1);
        assert!(sp.flags.contains(SetpointFlags::DRIVE));
        assert_eq!(sp.q, held);
        assert!(b.core.faults().contains(ServoFaults::NOT_ARMED));
        assert!(!b.core.faults().contains(ServoFaults::LINK_STALE));
    }
    // PAUSE re-arms; TRAJ again then resumes toward the same goal.
    let m = b.mode(ControllerMode::Pause, 0);
    b.step(Inputs {
        mode: m,
        ..Default::default()
    });
    assert_eq!(b.core.safety(), Safety::Armed);
    assert!(!b.core.faults().contains(ServoFaults::NOT_ARMED));
    for _ in 0..5000 {
        run_traj(&mut b, 1, goal, 1);
        if b.core.segment().2 {
            break;
        }
    }
    assert!(b.core.segment().2, "resumed move finished");
    assert!((b.fb.q[0] - goal[0]).abs() < 1e-3);
}

#[test]
fn an_estop_while_not_armed_stays_latched() {
    let mut b = Bench::new(home(&Titan2::nominal()));
    let pause = |b: &Bench| Inputs {
        mode: b.mode(ControllerMode::Pause, 0),
        ..Default::default()
    };
    b.step(pause(&b));
    b.core.estop_request(EstopAction::Stop as u8);
    b.step(pause(&b));
    b.core.estop_request(EstopAction::Reset as u8);
    assert!(matches!(b.core.safety(), Safety::NotArmed { .. }));
    // Stop again before anything re-armed: latched, and fresh requests do not change that.
    b.core.estop_request(EstopAction::Stop as u8);
    for _ in 0..100 {
        let sp = b.step(pause(&b));
        assert!(
            sp.flags.contains(SetpointFlags::ESTOP) && !sp.flags.contains(SetpointFlags::DRIVE)
        );
        assert!(b.core.faults().contains(ServoFaults::ESTOP));
        assert!(b.core.estop_latched());
    }
    // A link loss while latched leaves it latched.
    let mut now = b.now;
    for _ in 0..60 {
        now += DT_NS;
        let sp = b.core.step(&Inputs {
            now_ns: now,
            ..Default::default()
        });
        assert!(sp.flags.contains(SetpointFlags::ESTOP));
    }
    b.now = now;
    let sp = b.step(pause(&b));
    assert!(b.core.estop_latched() && sp.flags.contains(SetpointFlags::ESTOP));
    // The master's key while not armed latches too.
    b.core.estop_request(EstopAction::Reset as u8);
    let master = Some(Input {
        sample: MasterState {
            buttons: MasterButtons::ESTOP.bits(),
            link_healthy: 1,
            ..Default::default()
        },
        age_ns: 0,
    });
    let sp = b.step(Inputs {
        master,
        ..pause(&b)
    });
    assert!(b.core.estop_latched() && sp.flags.contains(SetpointFlags::ESTOP));
    // Reset, then PAUSE: armed again.
    b.core.estop_request(EstopAction::Reset as u8);
    let sp = b.step(pause(&b));
    assert_eq!(b.core.safety(), Safety::Armed);
    assert!(sp.flags.contains(SetpointFlags::DRIVE));
    assert!(!b
        .core
        .faults()
        .intersects(ServoFaults::ESTOP | ServoFaults::NOT_ARMED));
}

#[test]
fn tuning_defaults_are_todays_and_bad_values_are_refused_by_name() {
    const MIN: &str = "[link]\ndevice = \"/dev/null\"\n";
    let c = ServoConfig::parse(MIN, "servo.toml").unwrap();
    assert_eq!(
        c.motion.position_gain,
        0.2 * c.rate_hz,
        "error closes in ~5 cycles"
    );
    assert_eq!(c.motion.gripper_settle_tolerance, 0.02);
    assert_eq!(c.link.reset_confirm_ms, 1000.0);
    for (table, key, value) in [
        ("motion", "position_gain", "-1"),
        ("motion", "position_gain", "0"),
        ("motion", "position_gain", "nan"),
        ("motion", "position_gain", "5000"),
        ("motion", "gripper_settle_tolerance", "0"),
        ("motion", "gripper_settle_tolerance", "1.5"),
        ("link", "reset_confirm_ms", "-3"),
    ] {
        let text = if table == "link" {
            format!("{MIN}{key} = {value}\n")
        } else {
            format!("{MIN}[{table}]\n{key} = {value}\n")
        };
        let e = ServoConfig::parse(&text, "servo.toml").unwrap_err();
        let field = format!("{table}.{key}");
        assert!(
            e.0.contains("servo.toml") && e.0.contains(&field),
            "{field} = {value}: {e}"
        );
    }
    // A gain is relative to the rate: 5000 /s is fine at 10 kHz.
    let c = ServoConfig::parse(
        &format!("rate_hz = 10000\n{MIN}[motion]\nposition_gain = 5000\n"),
        "servo.toml",
    )
    .unwrap();
    assert_eq!(c.motion.position_gain, 5000.0);
}
