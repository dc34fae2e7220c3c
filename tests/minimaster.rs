//! The mini-master reader against the mini-master simulator: real processes over a real
//! pseudo-terminal. The test process stands in for the executive where one is needed.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use hmctr_ipc::{Ipc, TopicSubscriber};
use hmctr_kinematics::{Joints, Titan2};
use hmctr_system_tests::{config_dir, eventually, MasterLab};
use nix::sys::signal::Signal;
use shared_types::{
    monotonic_ns, ControlKind, ControllerMode, EstopAction, EstopRequest, ExecutiveControl,
    ExecutiveMode, ExecutiveReply, ExecutiveRequest, FsmState, MasterState, Stimulus,
    SubchainState, Text,
};

const HOME: [f64; 6] = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];

/// Stands in for the executive's control service: accepts every request with `message` and
/// hands each to the returned channel.
fn fake_executive(instance: &str, message: &'static str) -> mpsc::Receiver<ExecutiveRequest> {
    let (tx, rx) = mpsc::channel();
    let instance = instance.to_string();
    std::thread::spawn(move || {
        let node = Ipc::open_instance("fake_exec", &instance).unwrap();
        let server = node.server::<ExecutiveControl>().unwrap();
        loop {
            server.serve(|r| {
                let _ = tx.send(*r);
                ExecutiveReply {
                    accepted: 1,
                    message: Text::new(message),
                    ..Default::default()
                }
            });
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    rx
}

/// Collects master samples for `d`.
fn collect(sub: &mut TopicSubscriber<MasterState>, d: Duration) -> Vec<MasterState> {
    let end = Instant::now() + d;
    let mut out = Vec::new();
    while Instant::now() < end {
        sub.drain(|s| out.push(*s));
        std::thread::sleep(Duration::from_millis(1));
    }
    out
}

fn wait_healthy(sub: &mut TopicSubscriber<MasterState>, lab: &MasterLab) {
    let end = Instant::now() + Duration::from_secs(10);
    while Instant::now() < end {
        if let Some(l) = sub.latest(monotonic_ns()) {
            if l.fresh && l.sample.link_healthy == 1 {
                return;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("reader never got a healthy link\n{}", lab.log());
}

fn norm3(v: &[f64]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn scripted_motion_gives_the_twist_of_the_master_kinematics() {
    // Shoulder +12° and elbow +9° over 3 s: a constant joint rate.
    let script = "0.0 joints 0 45 -90 45 0 0\n1.0 move 3.0 0 57 -81 45 0 0\n5.0 end\n";
    let lab = MasterLab::start("mmtwist", Some(script));
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let samples = collect(&mut sub, Duration::from_secs(5));

    // Independent expectation: J_master(q)·q̇, scaled to the slave and turned by its mount.
    let master = Titan2::load(config_dir().join("master-arm.toml")).unwrap();
    let slave = Titan2::load(config_dir().join("titan2.toml")).unwrap();
    let qd = nalgebra::Vector6::new(0.0, 4.0, 3.0, 0.0, 0.0, 0.0).map(|d: f64| d.to_radians());
    // Time-weighted means (Σ v·dt / Σ dt): with encoder quantisation and a jittery poll
    // (this VM stalls), a plain mean over samples is biased toward short-dt samples.
    let (mut n, mut t_sum, mut got_sum, mut want_sum) = (
        0,
        0.0,
        nalgebra::Vector6::zeros(),
        nalgebra::Vector6::zeros(),
    );
    for w in samples.windows(2) {
        let (prev, s) = (&w[0], &w[1]);
        // The middle of the move: shoulder between 48° and 54°.
        let sh = s.joints[1].to_degrees();
        if !(48.0..54.0).contains(&sh) || s.link_healthy != 1 || prev.link_healthy != 1 {
            continue;
        }
        let dt = s.stamp_ns.saturating_sub(prev.stamp_ns) as f64 * 1e-9;
        let v = master.jacobian(&Joints::from(s.joints)) * qd;
        let lin = slave.mount.rotation * (v.fixed_rows::<3>(0) * 6.9);
        let ang = slave.mount.rotation * v.fixed_rows::<3>(3).into_owned();
        let (got_lin, got_ang) = (
            nalgebra::Vector3::new(s.twist[0], s.twist[1], s.twist[2]),
            nalgebra::Vector3::new(s.twist[3], s.twist[4], s.twist[5]),
        );
        got_sum += nalgebra::Vector6::new(
            got_lin.x, got_lin.y, got_lin.z, got_ang.x, got_ang.y, got_ang.z,
        ) * dt;
        want_sum += nalgebra::Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z) * dt;
        t_sum += dt;
        n += 1;
    }
    assert!(
        n > 100,
        "only {n} samples in the middle of the move\n{}",
        lab.log()
    );
    // At 4°/s a joint moves a quarter of an encoder count per 5 ms sample, so single samples
    // are mostly 0 or a whole count: the mean over the window is what must agree.
    let (got, want) = (got_sum / t_sum, want_sum / t_sum);
    let (gl, wl) = (got.fixed_rows::<3>(0), want.fixed_rows::<3>(0));
    let (ga, wa) = (got.fixed_rows::<3>(3), want.fixed_rows::<3>(3));
    assert!(
        wl.norm() > 0.05,
        "expected a real motion, {} m/s",
        wl.norm()
    );
    assert!(
        (gl - wl).norm() < 0.1 * wl.norm(),
        "linear: got {:?}, FK says {:?}",
        gl.as_slice(),
        wl.as_slice()
    );
    assert!(
        (ga - wa).norm() < 0.1 * wa.norm(),
        "angular: got {:?}, FK says {:?}",
        ga.as_slice(),
        wa.as_slice()
    );
}

#[test]
fn freeze_zeroes_the_twist_and_release_re_indexes_without_a_jump() {
    let lab = MasterLab::start("mmfreeze", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    assert!(lab.sim_control("freeze on").starts_with("ok"));
    collect(&mut sub, Duration::from_millis(100));
    // Re-centre far away while frozen.
    lab.sim_control("joints 20 60 -70 30 10 0");
    let frozen = collect(&mut sub, Duration::from_millis(300));
    assert!(frozen.iter().any(|s| s.freeze == 1));
    for s in frozen.iter().filter(|s| s.freeze == 1) {
        assert_eq!(s.twist, [0.0; 6], "twist while frozen");
    }
    lab.sim_control("freeze off");
    let released = collect(&mut sub, Duration::from_millis(300));
    let worst = released.iter().map(|s| norm3(&s.twist)).fold(0.0, f64::max);
    assert!(worst < 0.05, "release jumped: {worst} m/s\n{}", lab.log());
}

#[test]
fn garbage_and_truncated_frames_are_counted_and_no_stale_sample_is_reused() {
    let lab = MasterLab::start("mmgarb", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let before = collect(&mut sub, Duration::from_millis(500));
    let bad0 = before.last().unwrap().bad_frames;
    let rate = before.iter().filter(|s| s.link_healthy == 1).count();

    lab.sim_control("garbage 300");
    lab.sim_control("truncate 60");
    let during = collect(&mut sub, Duration::from_millis(500));
    let healthy = during.iter().filter(|s| s.link_healthy == 1).count();
    let bad1 = during.last().unwrap().bad_frames;
    assert!(bad1 > bad0, "bad frames not counted ({bad0} → {bad1})");
    // Every truncated reply is a poll without a sample: nothing is republished for it.
    assert!(
        healthy + 40 <= rate + 10,
        "{healthy} samples with 60 truncated vs {rate} before"
    );
    for s in &during {
        assert!(s.joints.iter().all(|j| j.is_finite()));
        for (j, home) in s.joints.iter().zip(HOME) {
            assert!(
                (j.to_degrees() - home).abs() < 1.0,
                "garbage reached the joints"
            );
        }
    }
    // Sequence numbers only grow: each sample is new.
    assert!(during.windows(2).all(|w| w[1].seq > w[0].seq));
}

#[test]
fn a_killed_master_makes_the_link_unhealthy_and_a_restart_recovers() {
    let mut lab = MasterLab::start("mmkill", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let reader_pid = lab.reader.pid();
    lab.sim.as_ref().unwrap().signal(Signal::SIGKILL);
    let killed = Instant::now();
    let mut unhealthy_after = None;
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end && unhealthy_after.is_none() {
        sub.drain(|s| {
            if s.link_healthy == 0 && unhealthy_after.is_none() {
                assert_eq!(s.twist, [0.0; 6]);
                unhealthy_after = Some(killed.elapsed());
            }
        });
        std::thread::sleep(Duration::from_millis(1));
    }
    let t = unhealthy_after.expect("never reported unhealthy");
    // link.timeout_ms = 100, plus a poll period and room for one of this VM's stalls.
    assert!(t < Duration::from_millis(400), "unhealthy after {t:?}");
    lab.sim = None;
    lab.start_sim();
    wait_healthy(&mut sub, &lab);
    assert!(
        lab.reader.is_running() && lab.reader.pid() == reader_pid,
        "the reader was restarted"
    );
}

/// The key map the README documents, per executive state.
fn documented_keys(
    fsm: FsmState,
    sub: SubchainState,
    teleop: bool,
) -> Vec<(usize, Option<Stimulus>)> {
    use Stimulus::*;
    // (key, stimulus); None = e-stop. Assist toggles are checked separately.
    let mut keys = match (fsm, sub, teleop) {
        (FsmState::Idle, _, _) => vec![
            (0, Some(ManualTeleop)),
            (1, Some(Autoexec)),
            (2, Some(Idle)),
        ],
        (FsmState::Autoexec, SubchainState::UnplanTeleop, _) | (FsmState::Autoexec, _, true) => {
            vec![(6, Some(Next)), (7, Some(Pause))]
        }
        (FsmState::Autoexec, _, false) => vec![
            (0, Some(Execute)),
            (1, Some(Pause)),
            (2, Some(Teleop)),
            (3, Some(Continue)),
            (6, Some(Quit)),
        ],
        (FsmState::ManualTeleop, _, _) => vec![(6, Some(Idle))],
        (FsmState::Estop, _, _) => vec![(0, Some(Idle))],
    };
    keys.push((11, None));
    keys
}

#[test]
fn every_key_on_every_screen_maps_to_the_documented_stimulus() {
    let lab = MasterLab::start("mmkeys", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let mut estops = ipc.subscriber::<EstopRequest>().unwrap();
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();

    // The executive's control service, answering every request and reporting it.
    let rx = fake_executive(&lab.instance, "ok from test");

    let states = [
        (
            FsmState::Idle,
            SubchainState::None,
            ControllerMode::Pause,
            "WELCOME",
        ),
        (
            FsmState::Autoexec,
            SubchainState::Pause,
            ControllerMode::Pause,
            "CURRENT STATE: AUTO",
        ),
        (
            FsmState::Autoexec,
            SubchainState::UnplanTeleop,
            ControllerMode::Teleop,
            "TELEOP EPISODE",
        ),
        (
            FsmState::Autoexec,
            SubchainState::Exec,
            ControllerMode::Teleopas,
            "TELEOP EPISODE",
        ),
        (
            FsmState::ManualTeleop,
            SubchainState::None,
            ControllerMode::Teleop,
            "CURRENT STATE: TELEOP",
        ),
        (
            FsmState::Estop,
            SubchainState::None,
            ControllerMode::Pause,
            "E-STOP",
        ),
    ];
    for (fsm, subchain, cmode, title) in states {
        let m = ExecutiveMode {
            fsm_state: fsm as u8,
            subchain_state: subchain as u8,
            controller_mode: cmode as u8,
            ..Default::default()
        };
        let beat = |mode: &mut hmctr_ipc::TopicPublisher<ExecutiveMode>, d: Duration| {
            let end = Instant::now() + d;
            while Instant::now() < end {
                mode.publish(m).unwrap();
                std::thread::sleep(Duration::from_millis(20));
            }
        };
        // Longer than the reader's screen-settle time, so keys act on this screen.
        beat(&mut mode, Duration::from_millis(700));
        assert!(
            lab.lcd().contains(title),
            "{fsm:?}/{subchain:?}: LCD shows\n{}",
            lab.lcd()
        );
        let teleop = matches!(cmode, ControllerMode::Teleop | ControllerMode::Teleopas);
        for (key, want) in documented_keys(fsm, subchain, teleop) {
            while rx.try_recv().is_ok() {}
            estops.drain(|_| ());
            assert!(lab
                .sim_control(&format!("key {key} 0.05"))
                .starts_with("ok"));
            beat(&mut mode, Duration::from_millis(250));
            match want {
                Some(stim) => {
                    let r = rx.try_recv().unwrap_or_else(|_| {
                        panic!("{fsm:?}/{subchain:?} key {key}: no request\n{}", lab.log())
                    });
                    assert_eq!(r.kind, ControlKind::Stimulus as u8);
                    assert_eq!(
                        Stimulus::from_u8(r.stimulus),
                        Some(stim),
                        "{fsm:?}/{subchain:?} key {key}"
                    );
                    assert!(
                        lab.lcd().contains("ok from test"),
                        "answer not shown:\n{}",
                        lab.lcd()
                    );
                }
                None => {
                    let mut got = 0;
                    estops.drain(|e| {
                        assert_eq!(e.action, EstopAction::Stop as u8);
                        got += 1;
                    });
                    assert_eq!(got, 1, "{fsm:?}: Estop key");
                    assert!(
                        rx.try_recv().is_err(),
                        "Estop must not go through the executive"
                    );
                }
            }
        }
    }

    // The executive goes away: the screen says so and Estop still works.
    eventually(
        Duration::from_secs(5),
        "the LCD says the executive is gone",
        || lab.lcd().contains("EXECUTIVE NOT RUNNING").then_some(()),
    );
    estops.drain(|_| ());
    lab.sim_control("key 11 0.05");
    let mut got = 0;
    eventually(Duration::from_secs(2), "Estop without an executive", || {
        estops.drain(|_| got += 1);
        (got > 0).then_some(())
    });
    assert_eq!(got, 1, "one press, one e-stop request");
}

#[test]
fn the_teleop_screen_toggles_assist_functions() {
    let lab = MasterLab::start("mmassist", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let m = ExecutiveMode {
        fsm_state: FsmState::ManualTeleop as u8,
        controller_mode: ControllerMode::Teleop as u8,
        ..Default::default()
    };
    let rx = fake_executive(&lab.instance, "assist set");
    for _ in 0..35 {
        mode.publish(m).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    lab.sim_control("key 0 0.05"); // Planar
    for _ in 0..15 {
        mode.publish(m).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let r = rx.try_recv().expect("assist request");
    assert_eq!(r.kind, ControlKind::SelectAssist as u8);
    assert_eq!(r.assist_functions, shared_types::assist_fn::PLANAR);
    assert!(lab.lcd().contains("<-Planar [on]"), "{}", lab.lcd());
}

#[test]
fn a_key_pressed_as_the_screen_changes_is_refused_but_estop_always_acts() {
    let lab = MasterLab::start("mmsettle", None);
    let ipc = lab.ipc("test");
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    wait_healthy(&mut sub, &lab);
    let mut estops = ipc.subscriber::<EstopRequest>().unwrap();
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let rx = fake_executive(&lab.instance, "");
    let beat = |mode: &mut hmctr_ipc::TopicPublisher<ExecutiveMode>, fsm: FsmState, d: Duration| {
        let end = Instant::now() + d;
        while Instant::now() < end {
            mode.publish(ExecutiveMode {
                fsm_state: fsm as u8,
                ..Default::default()
            })
            .unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    beat(&mut mode, FsmState::Idle, Duration::from_millis(700));
    // The screen changes to AUTO and key 6 (Quit there) lands at once: refused.
    beat(&mut mode, FsmState::Autoexec, Duration::from_millis(60));
    lab.sim_control("key 6 0.05");
    beat(&mut mode, FsmState::Autoexec, Duration::from_millis(250));
    assert!(
        rx.try_recv().is_err(),
        "a key meant for the old screen was obeyed"
    );
    assert!(lab.lcd().contains("press again"), "{}", lab.lcd());
    // Estop acts even on a screen that just changed.
    estops.drain(|_| ());
    beat(&mut mode, FsmState::Idle, Duration::from_millis(60));
    lab.sim_control("key 11 0.05");
    beat(&mut mode, FsmState::Idle, Duration::from_millis(250));
    let mut got = 0;
    estops.drain(|_| got += 1);
    assert_eq!(got, 1);
    // Once settled, the same key acts.
    beat(&mut mode, FsmState::Autoexec, Duration::from_millis(700));
    lab.sim_control("key 6 0.05");
    beat(&mut mode, FsmState::Autoexec, Duration::from_millis(250));
    assert_eq!(
        rx.try_recv().map(|r| Stimulus::from_u8(r.stimulus)),
        Ok(Some(Stimulus::Quit))
    );
}
