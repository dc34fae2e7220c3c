//! The assist service between the mini-master and the servo (real processes): it applies the
//! definition in force to every operator twist, and killing it makes the servo hold until it
//! is back.

use std::time::{Duration, Instant};

use hmctr_system_tests::ArmLab;
use nix::sys::signal::Signal;
use shared_types::{
    assist_fn, monotonic_ns, AssistConfig, AssistedTwist, ControllerMode, ExecutiveMode, FsmState,
    MotionState, ServoFaults, ServoState,
};

/// The operator keeps moving the master's shoulder back and forth.
const SCRIPT: &str = "0.0 joints 0 45 -90 45 0 0\n\
    0.5 move 2.0 0 52 -90 45 0 0\n2.5 move 2.0 0 38 -90 45 0 0\n\
    4.5 move 2.0 0 52 -90 45 0 0\n6.5 move 2.0 0 38 -90 45 0 0\n\
    8.5 move 2.0 0 52 -90 45 0 0\n10.5 move 2.0 0 38 -90 45 0 0\n\
    12.5 move 2.0 0 52 -90 45 0 0\n14.5 move 2.0 0 38 -90 45 0 0\n16.5 end\n";

#[test]
fn the_chain_shapes_every_twist_and_killing_the_service_makes_the_servo_hold() {
    let mut lab = ArmLab::start("assist");
    lab.start_master(SCRIPT);
    lab.start_assist();
    let ipc = lab.ipc("test_exec");
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let mut config = ipc.publisher::<AssistConfig>().unwrap();
    let mut twists = ipc.subscriber::<AssistedTwist>().unwrap();
    let mut state = ipc.subscriber::<ServoState>().unwrap();
    let teleopas = ExecutiveMode {
        controller_mode: ControllerMode::Teleopas as u8,
        fsm_state: FsmState::ManualTeleop as u8,
        ..Default::default()
    };
    let cfg = hmctr_system_tests::cutting_plane_near_home();
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        mode.publish(teleopas).unwrap();
        config.publish(cfg).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    // Twists arrive with the planar function active and its scale applied.
    let mut seen = None;
    twists.drain(|t| seen = Some(*t));
    let t = seen.expect("no assisted twist published");
    assert_eq!(t.active, assist_fn::PLANAR, "{t:?}");
    assert!(t.scales.contains(&0.1), "{t:?}");
    let following = |state: &mut hmctr_ipc::TopicSubscriber<ServoState>| {
        state
            .latest(monotonic_ns())
            .is_some_and(|l| l.sample.motion == MotionState::Following as u8)
    };

    // Plays the executive's heartbeat. A link glitch on this VM leaves the servo waiting to be
    // re-armed; the executive would pause and the operator continue: do that here.
    let mut rearm = ipc.subscriber::<ServoState>().unwrap();
    let mut diag = ipc.subscriber::<ServoState>().unwrap();
    let mut beat = |mode: &mut hmctr_ipc::TopicPublisher<ExecutiveMode>,
                    d: Duration,
                    mut f: Box<dyn FnMut() -> bool + '_>| {
        let end = Instant::now() + d;
        while Instant::now() < end {
            let not_armed = rearm.latest(monotonic_ns()).is_some_and(|l| {
                ServoFaults::from_bits_retain(l.sample.faults).contains(ServoFaults::NOT_ARMED)
            });
            if not_armed {
                let pause = ExecutiveMode {
                    controller_mode: ControllerMode::Pause as u8,
                    ..teleopas
                };
                mode.publish(pause).unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
            mode.publish(teleopas).unwrap();
            if f() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    };
    assert!(
        beat(
            &mut mode,
            Duration::from_secs(3),
            Box::new(|| following(&mut state))
        ),
        "the servo never followed the assisted twist: {:?}\n{}",
        diag.latest(monotonic_ns()).map(|l| (
            l.sample.motion,
            l.sample.mode,
            l.sample.faults,
            l.sample.link_healthy,
            l.age_ns
        )),
        lab.servo_log()
    );

    lab.assist.as_ref().unwrap().signal(Signal::SIGKILL);
    let killed = Instant::now();
    let held = beat(
        &mut mode,
        Duration::from_secs(2),
        Box::new(|| {
            state
                .latest(monotonic_ns())
                .is_some_and(|l| l.sample.motion == MotionState::Holding as u8)
        }),
    );
    assert!(held, "the servo did not hold after the assist service died");
    // twist timeout 50 ms + stop time 300 ms, plus room for one of this VM's stalls.
    assert!(
        killed.elapsed() < Duration::from_millis(800),
        "held after {:?}",
        killed.elapsed()
    );

    lab.start_assist();
    let resumed = beat(
        &mut mode,
        Duration::from_secs(5),
        Box::new(|| {
            config.publish(cfg).unwrap();
            following(&mut state)
        }),
    );
    assert!(
        resumed,
        "the servo did not follow again after the assist service restarted"
    );
}

/// The operator sweeps the master's shoulder and elbow: the tool moves up and down as well as
/// in and out. Gently, so that the servo's speed limits do not clip the unassisted motion
/// (clipping would shrink the unassisted deviation and hide the assist's effect).
const SWEEP: &str = "0.0 joints 0 45 -90 45 0 0\n\
    1.5 move 1.5 0 48 -92 45 0 0\n3.0 move 1.5 0 42 -88 45 0 0\n\
    4.5 move 1.5 0 48 -92 45 0 0\n6.0 move 1.5 0 45 -90 45 0 0\n9.0 end\n";

/// Issue #4's lab test: the same operator script with and without planar assist. Without it
/// the tool leaves the plane by centimetres; with it the deviation is several times smaller.
/// Both runs are recorded with `hmctl record`, and `hmctl plot` draws the assisted one.
#[test]
fn planar_assist_keeps_the_tool_near_the_plane_and_the_run_plots() {
    use hmctr_record::Recording;
    use nalgebra::{UnitQuaternion, Vector3};
    use std::process::Command;

    let mut lab = ArmLab::start("planar");
    lab.start_assist();
    let ipc = lab.ipc("test_exec");
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let mut config = ipc.publisher::<AssistConfig>().unwrap();
    let mut state = ipc.subscriber::<ServoState>().unwrap();
    let exec = |m: ControllerMode| ExecutiveMode {
        controller_mode: m as u8,
        fsm_state: FsmState::ManualTeleop as u8,
        ..Default::default()
    };
    let tool_pose = |state: &mut hmctr_ipc::TopicSubscriber<ServoState>| {
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(l) = state.latest(monotonic_ns()).filter(|l| l.fresh) {
                let [x, y, z, w] = l.sample.tool_orientation;
                let q = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z));
                return (Vector3::from(l.sample.tool_position), q);
            }
            assert!(Instant::now() < end, "no servo state");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // One run: the script from the start, recorded, with the executive's heartbeat (and a
    // re-arm through PAUSE if a VM stall cost the servo its link).
    let run = |lab: &mut ArmLab,
               mode: &mut hmctr_ipc::TopicPublisher<ExecutiveMode>,
               config: &mut hmctr_ipc::TopicPublisher<AssistConfig>,
               m: ControllerMode,
               cfg: AssistConfig,
               file: &std::path::Path| {
        let mut watch = lab.ipc("test_watch").subscriber::<ServoState>().unwrap();
        let end = Instant::now() + Duration::from_millis(600);
        while Instant::now() < end {
            mode.publish(exec(m)).unwrap();
            config.publish(cfg).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut rec = Command::new(hmctr_system_tests::bin_path("hmctl"));
        rec.arg("record")
            .arg(file)
            .args(["--duration", "10"])
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance);
        let mut rec = hmctr_system_tests::Proc::spawn("hmctl-record", rec);
        match &mut lab.master {
            None => lab.start_master(SWEEP),
            Some(master) => master.start_sim(),
        }
        let end = Instant::now() + Duration::from_millis(10_500);
        while Instant::now() < end {
            config.publish(cfg).unwrap();
            let not_armed = watch.latest(monotonic_ns()).is_some_and(|l| {
                ServoFaults::from_bits_retain(l.sample.faults).contains(ServoFaults::NOT_ARMED)
            });
            if not_armed {
                mode.publish(exec(ControllerMode::Pause)).unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
            mode.publish(exec(m)).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(
            rec.wait_exit(Duration::from_secs(10)),
            Some(0),
            "hmctl record failed"
        );
    };
    // Largest distance of the tool from the plane through `p0` with normal `n`.
    let deviation = |file: &std::path::Path, p0: Vector3<f64>, n: Vector3<f64>| {
        let r = Recording::load(file).unwrap();
        let s = r.samples::<ServoState>().unwrap();
        assert!(s.len() > 2000, "only {} servo samples recorded", s.len());
        let arm = hmctr_kinematics::Titan2::nominal();
        let cmd = s
            .iter()
            .map(|(_, s)| {
                let p = arm
                    .fk(&hmctr_kinematics::Joints::from(s.q_cmd))
                    .translation
                    .vector;
                (p - p0).dot(&n).abs()
            })
            .fold(0.0, f64::max);
        eprintln!("  commanded path: {:.1} mm", cmd * 1e3);
        s.iter()
            .map(|(_, s)| (Vector3::from(s.tool_position) - p0).dot(&n).abs())
            .fold(0.0, f64::max)
    };

    // Without assist (TELEOP).
    let (p0, q0) = tool_pose(&mut state);
    let n0 = q0 * Vector3::z();
    let plain = lab.dir.join("plain.rec");
    run(
        &mut lab,
        &mut mode,
        &mut config,
        ControllerMode::Teleop,
        AssistConfig::default(),
        &plain,
    );
    let d_plain = deviation(&plain, p0, n0);

    // With planar assist: the plane through the tool, its normal the tool's Z, its goal
    // ahead along the tool's X, so the constraint frame is the tool's own and the chain goes
    // straight to the task phase.
    let (p1, q1) = tool_pose(&mut state);
    let (x, y, n1) = (q1 * Vector3::x(), q1 * Vector3::y(), q1 * Vector3::z());
    let goal = p1 + x * 0.3;
    let cfg = AssistConfig {
        functions: assist_fn::PLANAR,
        goal: goal.into(),
        p1: p1.into(),
        p2: (goal - y * 0.3).into(),
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.005,
        rotation_accuracy: 0.06,
        ..Default::default()
    };
    let assisted = lab.dir.join("assisted.rec");
    run(
        &mut lab,
        &mut mode,
        &mut config,
        ControllerMode::Teleopas,
        cfg,
        &assisted,
    );
    let d_assisted = deviation(&assisted, p1, n1);
    if let Ok(keep) = std::env::var("HMCTR_KEEP_RUNS") {
        let _ = std::fs::create_dir_all(&keep);
        let _ = std::fs::copy(&assisted, std::path::Path::new(&keep).join("assisted.rec"));
        let _ = std::fs::copy(&plain, std::path::Path::new(&keep).join("plain.rec"));
    }

    eprintln!(
        "max distance from the plane: unassisted {:.1} mm, assisted {:.1} mm",
        d_plain * 1e3,
        d_assisted * 1e3
    );
    // The assist really ran its task phase (translation is held while aligning, which would
    // keep the tool on the plane for the wrong reason). Most of the run, not all: a VM stall
    // that costs the servo its link makes this test's executive pause and resume, and the
    // procedure then starts again from the approach.
    let r = Recording::load(&assisted).unwrap();
    let twists = r.samples::<AssistedTwist>().unwrap();
    let task = twists
        .iter()
        .filter(|(_, t)| t.phase == shared_types::AssistPhase::Task as u8)
        .count();
    assert!(
        task * 2 > twists.len() && !twists.is_empty(),
        "{task} of {} twists in the task phase; recorded {:?}\nassist log:\n{}",
        twists.len(),
        r.counts(),
        std::fs::read_to_string(lab.dir.join("assist.log")).unwrap_or_default()
            + &std::fs::read_to_string(lab.dir.join("reader.log")).unwrap_or_default()
            + &lab.master.as_ref().map(|m| m.log()).unwrap_or_default()
    );
    assert!(
        d_plain > 0.02,
        "the unassisted sweep left the plane by only {d_plain} m: the test would prove nothing"
    );
    assert!(
        d_assisted * 4.0 < d_plain,
        "assisted {d_assisted} m against unassisted {d_plain} m"
    );

    // The run's plots.
    let out = lab.dir.join("plots");
    let status = Command::new(hmctr_system_tests::bin_path("hmctl"))
        .arg("plot")
        .arg(&assisted)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let svg = std::fs::read_to_string(out.join("velocity.svg")).unwrap();
    assert!(svg.contains("non-scaled") && svg.contains("constraint frame"));
    assert!(svg.matches("<polyline").count() >= 12, "two lines per axis");
    let svg = std::fs::read_to_string(out.join("distance.svg")).unwrap();
    assert!(svg.contains("constraint plane"));
}
