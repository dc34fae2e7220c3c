//! The whole servo cycle — link poll and send, every iceoryx2 poll, the core, the state
//! publish — allocates nothing, whatever arrives: modes, twists, master samples, segments,
//! e-stops, NaN, garbage on the wire.
//!
//! The binary's allocator (`rt_alloc::RtAllocator`) wraps a counting allocator here: it counts
//! every request that reaches the system allocator from the cycle thread while a cycle runs.
//! iceoryx2's per-loan `Rc` is served by the real-time pool, so the count must be 0. The test
//! plays the arm controller on the master side of a real pseudo-terminal between cycles.
//!
//! Excluded, and measured below: the first cycle after a peer process connects, where
//! iceoryx2 builds the connection (names, buffers) — a reconnect, not a steady-state cost.

mod common;

use std::alloc::System;
use std::os::fd::AsRawFd;
use std::sync::Arc;

use common::config;
use hmctr_kinematics::Titan2;
use hmctr_runtime::alloc_count::{allocations, CountingAlloc};
use hmctr_runtime::rt_alloc::RtAllocator;
use hmctr_servo::core::ServoCore;
use hmctr_servo::cycle::Servo;
use hmctr_servo::events::Shared;
use hmctr_servo::link::{open_device, TitanLink};
use hmctr_servo::rt::{now_ns, CycleTiming};
use hmctr_titan_link::{encode_feedback, Decoder, Feedback, Frame, StatusFlags, MAX_FRAME};
use shared_types::{
    AssistedTwist, ControllerMode, EstopAction, EstopRequest, ExecutiveMode, MasterState, Segment,
};

#[global_allocator]
static GLOBAL: RtAllocator<CountingAlloc<System>> = RtAllocator(CountingAlloc(System));

#[test]
fn a_cycle_never_allocates() {
    // The controller's side of the link.
    let pty = nix::pty::openpty(None, None).unwrap();
    let mut t = nix::sys::termios::tcgetattr(&pty.slave).unwrap();
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
    let slave_path =
        std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).unwrap();
    let fd = open_device(&slave_path, 2_000_000).unwrap();
    let master = pty.master;
    let mut flags = nix::fcntl::OFlag::from_bits_truncate(
        nix::fcntl::fcntl(master.as_raw_fd(), nix::fcntl::FcntlArg::F_GETFL).unwrap(),
    );
    flags |= nix::fcntl::OFlag::O_NONBLOCK;
    nix::fcntl::fcntl(master.as_raw_fd(), nix::fcntl::FcntlArg::F_SETFL(flags)).unwrap();

    let instance = format!("alloc{}", std::process::id());
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let ipc = hmctr_ipc::Ipc::open_instance("alloc_test", &instance).unwrap();
    let model = Titan2::nominal();
    let q0 = common::home(&model);
    let shared = Arc::new(Shared::new());
    let core = ServoCore::new(model, &config());
    let mut servo = Servo::new(core, TitanLink::new(Some(fd)), &ipc, shared).unwrap();

    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let mut twist = ipc.publisher::<AssistedTwist>().unwrap();
    let mut masterp = ipc.publisher::<MasterState>().unwrap();
    let mut seg = ipc.publisher::<Segment>().unwrap();
    let mut estop = ipc.publisher::<EstopRequest>().unwrap();

    let mut decoder = Decoder::new();
    let mut fb = Feedback {
        status: StatusFlags::HYDRAULICS_ON,
        q: q0,
        gripper: 0.5,
        ..Default::default()
    };
    let mut timing = CycleTiming::new(1_000_000);
    let mut buf = [0u8; 512];
    let mut out = [0u8; MAX_FRAME];
    let mut worst = 0u64;
    let mut goal = q0;
    goal[0] += 0.3;
    hmctr_runtime::rt_alloc::enter_rt_thread();
    let mut connect_allocs = 0;
    let mut allocs = 0;

    for k in 0u64..4000 {
        // --- the world, outside the counted window ---
        let phase = k / 500;
        let m = match phase % 4 {
            0 => ControllerMode::Traj,
            1 => ControllerMode::Teleopas,
            2 => ControllerMode::Teleop,
            _ => ControllerMode::Pause,
        };
        mode.publish(ExecutiveMode {
            controller_mode: m as u8,
            segment_id: 1 + phase,
            ..Default::default()
        })
        .unwrap();
        if k % 500 == 0 {
            seg.publish(Segment {
                segment_id: 1 + phase,
                q_goal: goal,
                duration_s: 0.3,
                gripper: 0.4,
                ..Default::default()
            })
            .unwrap();
        }
        let v = if k % 97 == 0 { f64::NAN } else { 0.02 };
        twist
            .publish(AssistedTwist {
                twist: [0.0, 0.0, v, 0.0, 0.0, 0.0],
                ..Default::default()
            })
            .unwrap();
        let mut joints = [0.1; 6];
        joints[0] += k as f64 * 1e-4;
        masterp
            .publish(MasterState {
                joints,
                link_healthy: 1,
                freeze: (k % 700 < 50) as u8,
                ..Default::default()
            })
            .unwrap();
        if k == 2100 {
            estop
                .publish(EstopRequest {
                    action: EstopAction::Stop as u8,
                    ..Default::default()
                })
                .unwrap();
        }
        if k == 2300 {
            estop
                .publish(EstopRequest {
                    action: EstopAction::Reset as u8,
                    ..Default::default()
                })
                .unwrap();
        }
        // The controller answers the last setpoint (perfect tracking), sometimes with garbage.
        while let Ok(n) = nix::unistd::read(master.as_raw_fd(), &mut buf) {
            if n == 0 {
                break;
            }
            decoder.push(&buf[..n]);
            while let Some(f) = decoder.next_frame() {
                if let Frame::Setpoint { seq, setpoint } = f {
                    if setpoint
                        .flags
                        .contains(hmctr_titan_link::SetpointFlags::DRIVE)
                    {
                        fb.q = setpoint.q;
                        fb.qd = setpoint.qd;
                        fb.gripper = setpoint.gripper;
                    }
                    fb.ack_seq = seq;
                }
            }
        }
        if k % 211 == 0 {
            let _ = nix::unistd::write(&master, b"\xA5\x5A\x10garbage\xA5");
        }
        let n = encode_feedback(&fb, k as u16, &mut out);
        let _ = nix::unistd::write(&master, &out[..n]);

        // --- one servo cycle, counted ---
        let now = now_ns();
        timing.woke(0);
        let ((), n) = allocations(|| servo.run(now, &timing));
        if k == 0 {
            // Every publisher connected in this first cycle.
            connect_allocs = n;
        } else {
            allocs += n;
        }
        worst = worst.max(now_ns() - now);
    }
    assert_eq!(allocs, 0, "{allocs} allocations inside servo cycles");
    // The cycles did real work: the link and the e-stop were exercised.
    assert!(servo.link.stats().frames_sent > 3900);
    assert!(servo.link.bad_frames() > 0, "garbage was seen and counted");
    assert!(
        servo.core.rejected_inputs() > 0,
        "NaN twists were seen and counted"
    );
    assert_eq!(
        hmctr_runtime::rt_alloc::rt_pool_misses(),
        connect_allocs,
        "only connecting missed the pool"
    );
    assert!(
        hmctr_runtime::rt_alloc::rt_pool_in_use() < 8,
        "pool blocks are returned"
    );
    eprintln!("worst cycle {worst} ns; connecting 5 publishers cost {connect_allocs} allocations");
}
