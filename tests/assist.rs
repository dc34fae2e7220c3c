//! The assist service between the mini-master and the servo (real processes): it applies the
//! definition in force to every operator twist, and killing it makes the servo hold until it
//! is back.

use std::time::{Duration, Instant};

use hmctr_system_tests::{hmctl, ArmLab};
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
    // The unassisted run has no plane to measure from: plot says so (issue #17: it fell
    // back to the world frame silently).
    let out = Command::new(hmctr_system_tests::bin_path("hmctl"))
        .arg("plot")
        .arg(&plain)
        .arg("--out")
        .arg(lab.dir.join("plain-plots"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("note:") && text.contains("distance.svg is not drawn"),
        "{text}"
    );
}

/// Plays the executive: TELEOPAS with `cfg` in force, every 20 ms, until `done`.
fn teleopas_until(
    ipc: &hmctr_ipc::Ipc,
    cfg: AssistConfig,
    d: Duration,
    mut done: impl FnMut() -> bool,
) -> bool {
    let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
    let mut config = ipc.publisher::<AssistConfig>().unwrap();
    let teleopas = ExecutiveMode {
        controller_mode: ControllerMode::Teleopas as u8,
        fsm_state: FsmState::ManualTeleop as u8,
        ..Default::default()
    };
    let end = Instant::now() + d;
    while Instant::now() < end {
        mode.publish(teleopas).unwrap();
        config.publish(cfg).unwrap();
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

/// Issue #17, assisted teleop as a newcomer found it. The master's handle jumps (as the
/// interactive simulator's arrow keys made it, 2° between two polls): the reader scales those
/// twists down to its limit and counts them, and the servo rejects none. The tool starts 30 mm
/// off the plane: `hmctl status` and the mini-master's LCD say what the approach waits for.
#[test]
fn a_jumping_master_is_clipped_not_rejected_and_the_operator_sees_what_the_assist_waits_for() {
    let mut lab = ArmLab::start("assistnote");
    lab.start_master("0.0 joints 0 45 -90 45 0 0\n600 end\n");
    lab.start_assist();
    let ipc = lab.ipc("test_exec");
    let mut state = ipc.subscriber::<ServoState>().unwrap();
    let mut masters = ipc.subscriber::<shared_types::MasterState>().unwrap();
    let tool = hmctr_system_tests::eventually(Duration::from_secs(5), "servo state", || {
        state
            .latest(monotonic_ns())
            .filter(|l| l.sample.link_healthy == 1)
            .map(|l| l.sample)
    });
    // A plane 30 mm beside the tool (normal along y).
    let p = tool.tool_position;
    let cfg = AssistConfig {
        p1: [p[0], p[1] + 0.03, p[2]],
        p2: [p[0], p[1] + 0.03, p[2] + 0.3],
        goal: [p[0] + 0.3, p[1] + 0.03, p[2]],
        ..hmctr_system_tests::cutting_plane_near_home()
    };
    let rejected_before = tool.rejected_inputs;
    let master = lab.master.as_ref().unwrap();
    let mut clipped = 0;
    // Jumps back and forth, a degree at a time: fast, but going nowhere.
    for k in 0..20 {
        let shoulder = if k % 2 == 0 { 46 } else { 45 };
        master.sim_control(&format!("joints 0 {shoulder} -90 45 0 0"));
        teleopas_until(&ipc, cfg, Duration::from_millis(100), || {
            masters.drain(|m| clipped = clipped.max(m.twists_clipped));
            false
        });
    }
    assert!(clipped >= 10, "{clipped} twists clipped of 20 jumps");
    let now = state.latest(monotonic_ns()).unwrap().sample;
    assert_eq!(
        now.rejected_inputs, rejected_before,
        "the servo rejected operator twists"
    );

    // The approach says how far the plane still is, on the status line and the LCD.
    let mut last = (0, String::new());
    let said = teleopas_until(&ipc, cfg, Duration::from_secs(5), || {
        let (code, out, _) = hmctl(&lab, &["status"]);
        last = (code, out);
        last.1
            .lines()
            .any(|l| l.contains("assist") && l.contains("APPROACH") && l.contains(" mm > 5.0 mm"))
    });
    assert!(said, "status: {}", last.1);
    let mut lcd = String::new();
    let shown = teleopas_until(&ipc, cfg, Duration::from_secs(5), || {
        lcd = master.lcd();
        lcd.lines()
            .any(|l| l.contains("APPROACH") && l.trim_end().ends_with("mm>5.0 mm"))
    });
    assert!(shown, "LCD:\n{lcd}");
}

/// Issue #17: a burst of rejected inputs is a degraded state the operator sees, with the rate
/// and the reason: `hmctl status` (exit 2) and the LCD. Here assisted twists of 5 m/s reach the
/// servo (past its 1 m/s limit) while TELEOPAS is requested.
#[test]
fn a_servo_rejecting_inputs_shows_on_status_and_the_lcd_with_the_rate_and_the_reason() {
    let mut lab = ArmLab::start("rejects");
    lab.start_master("0.0 joints 0 45 -90 45 0 0\n600 end\n");
    // The flood runs beside the checks: a status call takes a second or more, and the
    // servo would pause on a stale mode meanwhile.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let (instance, stop) = (lab.instance.clone(), stop.clone());
        std::thread::spawn(move || {
            let ipc = hmctr_ipc::Ipc::open_instance("test_exec", &instance).unwrap();
            let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
            let mut twist = ipc.publisher::<AssistedTwist>().unwrap();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                mode.publish(ExecutiveMode {
                    controller_mode: ControllerMode::Teleopas as u8,
                    fsm_state: FsmState::ManualTeleop as u8,
                    ..Default::default()
                })
                .unwrap();
                twist
                    .publish(AssistedTwist {
                        twist: [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                        scales: [1.0; 6],
                        ..Default::default()
                    })
                    .unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
        })
    };
    let end = Instant::now() + Duration::from_secs(10);
    let mut last = (0, String::new());
    while Instant::now() < end {
        let (code, out, _) = hmctl(&lab, &["status"]);
        last = (code, out);
        if last.0 == 2
            && last.1.contains("rejecting inputs")
            && last.1.contains("faster than the servo's speed limit")
        {
            break;
        }
    }
    let master = lab.master.as_ref().unwrap();
    let mut lcd = String::new();
    while Instant::now() < end + Duration::from_secs(5) {
        lcd = master.lcd();
        if lcd.contains("REJECTS") && lcd.contains("/s TWIST FAST") {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    flood.join().unwrap();
    assert!(
        last.0 == 2 && last.1.contains("rejecting inputs"),
        "status (exit {}):\n{}",
        last.0,
        last.1
    );
    assert!(
        lcd.contains("REJECTS") && lcd.contains("/s TWIST FAST"),
        "LCD:\n{lcd}"
    );
}
