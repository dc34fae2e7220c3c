//! The servo against the Titan II simulator: real processes, a real pseudo-terminal, real
//! signals. Each test runs its own lab instance.

#![allow(clippy::needless_range_loop)] // joint loops index several arrays at once

use std::process::Command;
use std::time::{Duration, Instant};

use hmctr_ipc::{Ipc, TopicPublisher, TopicSubscriber};
use hmctr_system_tests::{bin_path, ArmLab, Proc};
use nix::sys::signal::Signal;
use shared_types::{
    monotonic_ns, ControllerMode, EstopAction, EstopRequest, EstopSource, ExecutiveMode,
    MotionState, Segment, ServoFaults, ServoState,
};

use crate::estop_latency;

/// The test plays the executive: it publishes the mode heartbeat and segments.
struct Exec {
    mode: TopicPublisher<ExecutiveMode>,
    seg: TopicPublisher<Segment>,
    state: TopicSubscriber<ServoState>,
    estop: TopicPublisher<EstopRequest>,
    current: ExecutiveMode,
    last_beat: Instant,
    /// Re-arm the servo after a link loss as the executive's CONTINUE would: on this shared,
    /// stalling VM a test must survive a transient link timeout it is not about.
    rearm: bool,
    rearms: u32,
}

impl Exec {
    fn new(ipc: &Ipc) -> Exec {
        Exec {
            mode: ipc.publisher().unwrap(),
            seg: ipc.publisher().unwrap(),
            state: ipc.subscriber().unwrap(),
            estop: ipc.publisher().unwrap(),
            current: ExecutiveMode::default(),
            last_beat: Instant::now() - Duration::from_secs(1),
            rearm: false,
            rearms: 0,
        }
    }

    fn set_mode(&mut self, mode: ControllerMode, segment_id: u64) {
        self.current.controller_mode = mode as u8;
        self.current.segment_id = segment_id;
        self.mode.publish(self.current).unwrap();
        self.last_beat = Instant::now();
    }

    fn send_segment(&mut self, id: u64, q_goal: [f64; 6], duration_s: f64) {
        self.seg
            .publish(Segment {
                segment_id: id,
                q_goal,
                duration_s,
                gripper: 0.7,
                ..Default::default()
            })
            .unwrap();
    }

    fn estop(&mut self, action: EstopAction) {
        self.estop
            .publish(EstopRequest {
                action: action as u8,
                source: EstopSource::Test as u8,
                ..Default::default()
            })
            .unwrap();
    }

    /// Polls for `d`, keeping the mode heartbeat; calls `f` with every fresh state sample.
    /// Stops early when `f` returns true; returns whether it did.
    fn watch(&mut self, d: Duration, mut f: impl FnMut(&ServoState) -> bool) -> bool {
        let end = Instant::now() + d;
        while Instant::now() < end {
            if self.last_beat.elapsed() >= Duration::from_millis(50) {
                self.mode.publish(self.current).unwrap();
                self.last_beat = Instant::now();
            }
            if let Some(l) = self.state.latest(monotonic_ns()).filter(|l| l.fresh) {
                if self.rearm
                    && ServoFaults::from_bits_retain(l.sample.faults)
                        .contains(ServoFaults::NOT_ARMED)
                    && l.sample.link_healthy == 1
                {
                    let wanted = self.current;
                    self.set_mode(ControllerMode::Pause, 0);
                    std::thread::sleep(Duration::from_millis(5));
                    self.current = wanted;
                    self.mode.publish(wanted).unwrap();
                    self.rearms += 1;
                }
                if f(&l.sample) {
                    return true;
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        false
    }

    /// The newest state (waits for a fresh one).
    fn state(&mut self) -> ServoState {
        let mut out = None;
        assert!(
            self.watch(Duration::from_secs(5), |s| {
                out = Some(*s);
                true
            }),
            "no servo state"
        );
        out.unwrap()
    }

    fn wait_link(&mut self) -> ServoState {
        let mut out = None;
        assert!(
            self.watch(Duration::from_secs(10), |s| {
                out = Some(*s);
                s.link_healthy == 1
            }),
            "servo never got a link to the simulator"
        );
        out.unwrap()
    }
}

fn offset(q: [f64; 6], deg: [f64; 6]) -> [f64; 6] {
    let mut g = q;
    for (gi, d) in g.iter_mut().zip(deg) {
        *gi += d.to_radians();
    }
    g
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_joint_goal_is_reached_within_tolerance_and_limits() {
    let mut lab = ArmLab::start("goal");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    exec.rearm = true;
    let s0 = exec.wait_link();
    let model = hmctr_kinematics::Titan2::nominal();
    let goal = offset(s0.q, [25.0, 10.0, 15.0, -10.0, 15.0, 60.0]);
    exec.send_segment(1, goal, 3.0);
    exec.set_mode(ControllerMode::Traj, 1);
    let start = Instant::now();
    let mut worst_speed = [0.0f64; 6];
    let mut last = s0;
    let done = exec.watch(Duration::from_secs(15), |s| {
        for i in 0..6 {
            worst_speed[i] = worst_speed[i].max(s.qd[i].abs());
            let l = model.limits[i];
            assert!(
                s.q[i] >= l.min && s.q[i] <= l.max,
                "joint {i} left its range"
            );
        }
        last = *s;
        s.segment_id == 1 && s.segment_done == 1
    });
    assert!(
        done,
        "segment not done; last state {last:?}\n{}",
        lab.servo_log()
    );
    let t = start.elapsed().as_secs_f64();
    assert!(t >= 2.9, "3 s segment took {t:.2} s");
    assert!(
        exec.rearms > 0 || t < 5.0,
        "3 s segment took {t:.2} s without a link glitch"
    );
    assert!(max_abs_diff(&last.q, &goal) <= 0.5f64.to_radians() + 1e-9);
    for i in 0..6 {
        // Measured speed may exceed the command briefly through the valve lag; not by much.
        assert!(
            worst_speed[i] <= model.limits[i].max_vel * 1.1,
            "joint {i}: {:.1} deg/s over its limit {:.1}",
            worst_speed[i].to_degrees(),
            model.limits[i].max_vel.to_degrees()
        );
    }
    assert!(!ServoFaults::from_bits_retain(last.faults).contains(ServoFaults::JOINT_LIMIT));
    let _ = &mut lab;
}

fn twist_peer(lab: &ArmLab, v: &[&str]) -> Proc {
    let mut cmd = Command::new(bin_path("hmctr-test-peer"));
    cmd.arg("twist")
        .args(v)
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance);
    let mut p = Proc::spawn("twist-peer", cmd);
    p.wait_line("READY", Duration::from_secs(10));
    p
}

#[test]
fn killing_the_twist_publisher_stops_the_arm_within_the_stop_time() {
    let mut lab = ArmLab::start("killtw");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    exec.wait_link();
    let peer = twist_peer(&lab, &["0", "0", "0.05", "0", "0", "0"]);
    exec.set_mode(ControllerMode::Teleopas, 0);
    let moving = exec.watch(Duration::from_secs(3), |s| {
        s.motion == MotionState::Following as u8 && s.qd.iter().any(|v| v.abs() > 0.01)
    });
    assert!(
        moving,
        "the arm never followed the twist\n{}",
        lab.servo_log()
    );
    exec.watch(Duration::from_millis(300), |_| false);

    peer.signal(Signal::SIGKILL);
    let killed = Instant::now();
    let mut rest_after = None;
    let mut cycles_at_rest = 0;
    exec.watch(Duration::from_secs(2), |s| {
        if s.motion == MotionState::Holding as u8 && rest_after.is_none() {
            rest_after = Some(killed.elapsed());
            cycles_at_rest = s.timing.cycles;
        }
        false
    });
    let rest_after = rest_after.expect("the arm never came to rest");
    // twist timeout (50 ms) + stop time (300 ms), plus room for one of this VM's stalls.
    assert!(
        rest_after < Duration::from_millis(600),
        "at rest after {rest_after:?}"
    );
    let s = exec.state();
    assert!(
        s.timing.cycles > cycles_at_rest + 500,
        "the servo stopped cycling"
    );
    assert_eq!(s.motion, MotionState::Holding as u8);
    // Holding: the command does not move any more.
    let q_cmd = s.q_cmd;
    exec.watch(Duration::from_millis(300), |_| false);
    assert_eq!(exec.state().q_cmd, q_cmd);
    let _ = &mut lab;
}

#[test]
fn a_nan_twist_is_rejected_and_counted() {
    let mut lab = ArmLab::start("nantw");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    let s0 = exec.wait_link();
    let _peer = twist_peer(&lab, &["NaN", "0", "0", "0", "0", "0"]);
    exec.set_mode(ControllerMode::Teleopas, 0);
    let counted = exec.watch(Duration::from_secs(3), |s| s.rejected_inputs >= 50);
    assert!(counted, "NaN twists not counted\n{}", lab.servo_log());
    let s = exec.state();
    assert!(s.q_cmd.iter().all(|v| v.is_finite()));
    assert!(
        max_abs_diff(&s.q_cmd, &s0.q) < 1e-3,
        "the arm moved on NaN input"
    );
    let _ = &mut lab;
}

/// A garbled serial line (issue #13): random bytes, replies with a bad CRC and replies cut
/// short, in a flood, are counted and skipped; the link holds and the arm holds still.
#[test]
fn garbage_corrupt_and_truncated_replies_are_counted_and_skipped() {
    let mut lab = ArmLab::start("garble");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    let s0 = exec.wait_link();
    exec.set_mode(ControllerMode::Pause, 0);
    exec.watch(Duration::from_millis(200), |_| false);
    let before = exec.state();
    for command in ["garbage 4096", "corrupt 20", "truncate 20", "garbage 65536"] {
        lab.sim_control(command);
        exec.watch(Duration::from_millis(150), |_| false);
    }
    let counted = exec.watch(Duration::from_secs(3), |s| {
        s.bad_frames >= before.bad_frames + 40
    });
    let after = exec.state();
    assert!(
        counted,
        "{} bad frames counted for 40 bad replies and two bursts of garbage\n{}",
        after.bad_frames - before.bad_frames,
        lab.servo_log()
    );
    assert_eq!(after.link_losses, before.link_losses, "{}", lab.servo_log());
    assert_eq!(after.link_healthy, 1);
    assert!(
        max_abs_diff(&after.q_cmd, &s0.q) < 1e-3,
        "the arm moved on garbage"
    );
    let _ = &mut lab;
}

#[test]
fn estop_latches_and_holds_until_reset() {
    let mut lab = ArmLab::start("estop");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    let s0 = exec.wait_link();
    let goal = offset(s0.q, [40.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    exec.send_segment(5, goal, 4.0);
    exec.set_mode(ControllerMode::Traj, 5);
    assert!(exec.watch(Duration::from_secs(5), |s| s.segment_progress > 0.3));
    exec.estop(EstopAction::Stop);
    assert!(
        exec.watch(Duration::from_millis(200), |s| s.estop_latched == 1),
        "not latched"
    );
    // Braked to rest, and held for a second although TRAJ is still requested.
    exec.watch(Duration::from_millis(500), |_| false);
    let held = exec.state();
    assert_eq!(held.estop_latched, 1);
    assert!(ServoFaults::from_bits_retain(held.faults).contains(ServoFaults::ESTOP));
    exec.watch(Duration::from_secs(1), |s| {
        assert_eq!(s.estop_latched, 1);
        assert!(
            max_abs_diff(&s.q, &held.q) < 0.2f64.to_radians(),
            "moved while e-stopped"
        );
        false
    });
    exec.estop(EstopAction::Reset);
    assert!(
        exec.watch(Duration::from_millis(200), |s| s.estop_latched == 0),
        "reset ignored"
    );
    // Still holding: a reset alone never restarts motion.
    exec.watch(Duration::from_millis(500), |s| {
        assert!(
            max_abs_diff(&s.q, &held.q) < 0.2f64.to_radians(),
            "moved after reset alone"
        );
        false
    });
    exec.set_mode(ControllerMode::Pause, 0);
    exec.watch(Duration::from_millis(100), |_| false);
    exec.rearm = true;
    exec.set_mode(ControllerMode::Traj, 5);
    let done = exec.watch(Duration::from_secs(10), |s| {
        s.segment_id == 5 && s.segment_done == 1
    });
    assert!(
        done,
        "the interrupted move did not finish after re-arming\n{}",
        lab.servo_log()
    );
    let _ = &mut lab;
}

/// Issue #13, the e-stop at the wire, through the bench's own trials (`hmctr-estop-latency`):
/// every request brings a braking frame onto the arm's pty, after the request and within
/// 50 ms. Only a lost or stuck e-stop breaks that bound on this shared machine; the goal (p99
/// under 2 ms) is the bench's figure (scripts/bench-estop.sh), not a timed test.
#[test]
fn the_estop_reaches_the_wire_within_a_bound() {
    let lab = ArmLab::start("estopwire");
    let ipc = lab.ipc("test_estop");
    Exec::new(&ipc).wait_link();
    let mut bench =
        estop_latency::EstopBench::new(&ipc, &lab.dir.join("titan.ctl"), Duration::from_secs(2))
            .unwrap();
    let run = bench.run(20).unwrap();
    eprintln!("{run}");
    assert_eq!(run.timeouts, 0, "{run}\n{}", lab.servo_log());
    assert_eq!(run.latencies_ns.len(), 20, "{run}");
    for &ns in &run.latencies_ns {
        assert!((1..50_000_000).contains(&ns), "{ns} ns: {run}");
    }
}

/// E-stops while the arm's line carries truncated replies, a run of them before every few
/// trials: every e-stop reaches the wire (none lost or stuck). Returns the run.
fn estops_through_truncated_replies() -> estop_latency::Run {
    let lab = ArmLab::start("estoptrunc");
    let ipc = lab.ipc("test_estop");
    Exec::new(&ipc).wait_link();
    let mut bench =
        estop_latency::EstopBench::new(&ipc, &lab.dir.join("titan.ctl"), Duration::from_secs(2))
            .unwrap();
    let mut total = estop_latency::Run::default();
    for _ in 0..40 {
        lab.sim_control("truncate 10");
        let run = bench.run(5).unwrap();
        total.timeouts += run.timeouts;
        total.braked_before += run.braked_before;
        total.latencies_ns.extend(run.latencies_ns);
        total.elapsed += run.elapsed;
    }
    eprintln!("{total}");
    assert_eq!(total.timeouts, 0, "{total}\n{}", lab.servo_log());
    total
}

#[test]
fn the_estop_reaches_the_wire_through_truncated_replies() {
    estops_through_truncated_replies();
}

/// Found by the fault storm (issue #13): with replies cut short on the arm's line around an
/// e-stop reset, the servo took the last reply kept from before the gap (no ESTOP in it) for
/// the controller's confirmation, ended the reset early and then latched the controller's
/// still-latched e-stop as one of its own (8 trials in 200). The reset now waits for a reply
/// acknowledging its RESET_FAULT frame (`ControllerReset`).
#[test]
fn truncated_replies_around_a_reset_latch_no_estop_of_the_servos_own() {
    let run = estops_through_truncated_replies();
    assert_eq!(run.braked_before, 0, "{run}");
}

#[test]
fn a_stalled_link_faults_and_holds() {
    let mut lab = ArmLab::start("stall");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    let s0 = exec.wait_link();
    let goal = offset(s0.q, [0.0, 0.0, 30.0, 0.0, 0.0, 0.0]);
    exec.send_segment(2, goal, 4.0);
    exec.set_mode(ControllerMode::Traj, 2);
    assert!(exec.watch(Duration::from_secs(5), |s| s.segment_progress > 0.2));
    lab.sim_control("stall 800");
    let stalled = Instant::now();
    assert!(
        exec.watch(Duration::from_millis(300), |s| {
            ServoFaults::from_bits_retain(s.faults).contains(ServoFaults::LINK_STALE)
                && s.link_healthy == 0
        }),
        "link stall not detected"
    );
    assert!(stalled.elapsed() < Duration::from_millis(400));
    // The servo does not block on the silent controller: it keeps cycling at its rate.
    let c0 = exec.state().timing.cycles;
    let t0 = Instant::now();
    exec.watch(Duration::from_millis(300), |_| false);
    let ran = (exec.state().timing.cycles - c0) as f64;
    let expected = t0.elapsed().as_secs_f64() * 1000.0;
    assert!(
        ran > 0.5 * expected,
        "{ran} cycles in {expected:.0} ms of link stall"
    );
    // The link comes back; the servo re-arms only on a fresh request, then finishes the move.
    assert!(
        exec.watch(Duration::from_secs(3), |s| s.link_healthy == 1),
        "link never recovered"
    );
    let back = exec.state();
    exec.watch(Duration::from_millis(300), |s| {
        assert!(
            max_abs_diff(&s.q_cmd, &back.q_cmd) < 1e-9,
            "resumed without a fresh request"
        );
        false
    });
    exec.set_mode(ControllerMode::Pause, 0);
    exec.watch(Duration::from_millis(100), |_| false);
    // From here on a further glitch on this loaded VM is not what the test is about.
    exec.rearm = true;
    exec.set_mode(ControllerMode::Traj, 2);
    assert!(exec.watch(Duration::from_secs(10), |s| s.segment_id == 2
        && s.segment_done == 1));
    let _ = &mut lab;
}

#[test]
fn a_stopped_or_killed_state_subscriber_costs_the_servo_nothing() {
    let mut lab = ArmLab::start("slowsub");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    exec.wait_link();
    let mut cmd = Command::new(bin_path("hmctr-test-peer"));
    cmd.arg("subscribe-state")
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance);
    let mut sub = Proc::spawn("state-sub", cmd);
    sub.wait_line("READY", Duration::from_secs(10));
    exec.watch(Duration::from_millis(300), |_| false);

    for (what, sig) in [("SIGSTOP", Signal::SIGSTOP), ("SIGKILL", Signal::SIGKILL)] {
        let before = exec.state();
        sub.signal(sig);
        let t0 = Instant::now();
        let mut worst_cycle_ns = 0;
        exec.watch(Duration::from_secs(2), |s| {
            worst_cycle_ns = worst_cycle_ns.max(s.timing.cycle_ns);
            false
        });
        let after = exec.state();
        let expected = t0.elapsed().as_secs_f64() * 1000.0;
        let ran = (after.timing.cycles - before.timing.cycles) as f64;
        // The servo kept cycling, and no cycle blocked: a publisher waiting on a stopped or dead
        // subscriber stalls for about 2 s (DESIGN.md §6), which would leave almost no cycles.
        // The bounds (half the rate, 500 ms per cycle) leave room for this shared VM's stalls,
        // seen up to ~180 ms (BENCHMARKS.md); the benchmark measures lateness properly.
        assert!(
            ran > 0.5 * expected,
            "{what}: {ran} cycles in {expected:.0} ms"
        );
        assert!(
            worst_cycle_ns < 500_000_000,
            "{what}: a cycle took {worst_cycle_ns} ns"
        );
    }
    let _ = &mut lab;
}

#[test]
fn a_servo_restarted_after_sigkill_comes_back_without_cleaning() {
    let mut lab = ArmLab::start("restart");
    {
        let ipc = lab.ipc("test_exec");
        let mut exec = Exec::new(&ipc);
        exec.wait_link();
    }
    lab.servo().signal(Signal::SIGKILL);
    lab.servo().wait_exit(Duration::from_secs(5));
    lab.start_servo();
    let ipc = lab.ipc("test_exec2");
    let mut exec = Exec::new(&ipc);
    exec.rearm = true;
    let s = exec.wait_link();
    assert!(
        s.timing.cycles < 20_000,
        "state from the new servo, not a stale sample"
    );
    let goal = offset(s.q, [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    exec.send_segment(3, goal, 1.0);
    exec.set_mode(ControllerMode::Traj, 3);
    assert!(
        exec.watch(Duration::from_secs(8), |s| s.segment_id == 3
            && s.segment_done == 1),
        "{}",
        lab.servo_log()
    );
}

#[test]
fn the_servo_exits_cleanly_on_sigterm_with_a_timing_summary() {
    let mut lab = ArmLab::start("term");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    exec.wait_link();
    lab.servo().signal(Signal::SIGTERM);
    let line = lab
        .servo()
        .wait_line("SERVO_TIMING", Duration::from_secs(5));
    assert!(
        line.contains("cycles=") && line.contains("p999_us="),
        "{line}"
    );
    assert_eq!(lab.servo().wait_exit(Duration::from_secs(5)), Some(0));
}

#[test]
fn the_servo_runs_two_threads_sharing_only_atomics() {
    // The cycle thread and the supervisor; they share `hmctr_servo::events::Shared`, whose
    // fields are all atomics. A third thread (a logger, a runtime) would be a new sharing path.
    let mut lab = ArmLab::start("threads");
    let ipc = lab.ipc("test_exec");
    Exec::new(&ipc).wait_link();
    let pid = lab.servo().pid();
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .count();
    assert_eq!(tasks, 2, "hmctr-servo runs {tasks} threads");
}

/// READY means the servo is up and publishing its state, with or without the arm (issue #16:
/// with the arm powered off the unit never became active and restarted for ever); STATUS says
/// whether the arm link is up, and follows it; WATCHDOG only while the cycle turns.
#[test]
fn sd_notify_ready_while_cycling_with_the_arm_links_state_and_watchdog_only_while_cycling() {
    use std::os::unix::net::UnixDatagram;
    let instance = hmctr_system_tests::unique_instance("notify");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let dir = std::env::temp_dir().join(format!("hmctr-test-{instance}"));
    std::fs::create_dir_all(&dir).unwrap();
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let recv_all = |d: Duration| {
        let end = Instant::now() + d;
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        while Instant::now() < end {
            if let Ok(n) = sock.recv(&mut buf) {
                got.push(String::from_utf8_lossy(&buf[..n]).to_string());
            }
        }
        got
    };

    // The servo starts before its device exists.
    let mut cmd = hmctr_system_tests::LabMember::new("hmctr-servo", &dir, 1.0)
        .command(&instance, &dir.join("servo.log"));
    cmd.env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "100000");
    let servo = Proc::spawn("hmctr-servo", cmd);
    let before = recv_all(Duration::from_millis(1500));
    assert!(
        before
            .iter()
            .any(|m| m.contains("READY=1") && m.contains("arm controller link DOWN")),
        "no READY with the arm off: {before:?}"
    );

    let mut sim = hmctr_system_tests::LabMember::new("hmctr-sim titan", &dir, 1.0)
        .spawn(&instance, &dir.join("sim.log"));
    sim.wait_line("TITAN_SIM_READY", Duration::from_secs(10));
    let after = recv_all(Duration::from_millis(1500));
    assert!(
        after
            .iter()
            .any(|m| m.starts_with("STATUS=") && m.contains("arm controller link up")),
        "STATUS does not follow the link: {after:?}"
    );
    assert!(
        !after.iter().any(|m| m.contains("READY=1")),
        "READY twice: {after:?}"
    );
    let pings = after.iter().filter(|m| m.as_str() == "WATCHDOG=1").count();
    assert!(
        pings >= 10,
        "{pings} watchdog pings in 1.5 s at a 50 ms interval"
    );

    servo.signal(Signal::SIGSTOP);
    let _ = recv_all(Duration::from_millis(100));
    let stopped = recv_all(Duration::from_millis(500));
    assert!(
        !stopped.iter().any(|m| m == "WATCHDOG=1"),
        "pinged while stopped"
    );
    servo.signal(Signal::SIGCONT);
    let resumed = recv_all(Duration::from_millis(500));
    assert!(
        resumed.iter().any(|m| m == "WATCHDOG=1"),
        "no pings after SIGCONT"
    );
    drop(servo);
    drop(sim);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue #4's contact forces, end to end: the servo moves the tool down onto the mock-up's
/// table (config/scene/mockup.toml, top at z = 800 mm); the Titan II simulator's contact model
/// feels it at the F/T sensor, the link carries it, and the servo publishes it.
#[test]
fn the_tool_pressed_on_the_table_is_felt_in_the_servo_state() {
    use hmctr_kinematics::{Joints, Rpy, Titan2};
    let lab = ArmLab::start("contact");
    let ipc = lab.ipc("test_exec");
    let mut exec = Exec::new(&ipc);
    exec.rearm = true;
    let s0 = exec.wait_link();
    let arm = Titan2::nominal();
    let down = Rpy::from_degrees(0.0, 90.0, 0.0).to_quaternion();
    let at =
        |z: f64| nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(1.3, 0.0, z), down);
    let q_hover = arm.ik(&at(0.86), &Joints::from(s0.q)).unwrap();
    let q_press = arm.ik(&at(0.79), &q_hover).unwrap();
    let reach = |exec: &mut Exec, id: u64, q: &Joints, secs: f64| {
        exec.send_segment(id, (*q).into(), secs);
        exec.set_mode(ControllerMode::Traj, id);
        let mut last = None;
        let done = exec.watch(Duration::from_secs(40), |s| {
            last = Some(*s);
            s.segment_id == id && s.segment_done == 1
        });
        assert!(done, "segment {id} not done: {last:?}\n{}", lab.servo_log());
        // Let the hydraulic joints settle on the goal.
        let mut settled = None;
        exec.watch(Duration::from_millis(1500), |s| {
            settled = Some(*s);
            false
        });
        settled.unwrap()
    };
    let s = reach(&mut exec, 1, &q_hover, 6.0);
    assert_eq!(
        s.wrench, [0.0; 6],
        "45 mm above the table with a 15 mm tool: free"
    );
    let s = reach(&mut exec, 2, &q_press, 2.0);
    // 10 mm into the table: 25 mm deep at 2 N/mm, pushing the tool up (−X of the sensor,
    // whose X is the approach, pointing down).
    let [fx, fy, fz, ..] = s.wrench;
    assert!((fx + 50.0).abs() < 5.0, "wrench {:?}", s.wrench);
    assert!(fy.abs() < 3.0 && fz.abs() < 3.0, "wrench {:?}", s.wrench);
}
