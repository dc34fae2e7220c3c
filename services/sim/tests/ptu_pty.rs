//! End-to-end tests of `hmctr-sim ptu`: the real binary behind a real pty, driven by the
//! real `hmctr-ptu` driver. Expected numbers come from the sim's config file, never from the
//! driver. Timing asserts are one-sided where a slow machine could only make things later.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_ptu::{
    Axis, Command as PtuCommand, Error, ExecutionMode, Feedback, Ptu, Reply, SpeedParam,
};
use hmctr_sim::ptu::PtuConfig;
use nix::fcntl::OFlag;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim-ptu.toml");
const BAUD: u32 = 9600;
/// Ordinary reply timeout: generous for a loaded VM.
const REPLY: Duration = Duration::from_secs(2);
const MOVE: Duration = Duration::from_secs(20);

/// One sim at a time: timing tests should not starve each other on a small machine.
static SERIAL: Mutex<()> = Mutex::new(());

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// A running simulator; killed and cleaned up on drop.
struct Sim {
    _serial: MutexGuard<'static, ()>,
    child: Child,
    dir: PathBuf,
    config: PathBuf,
    link: PathBuf,
    control: PathBuf,
}

impl Sim {
    fn start(name: &str) -> Sim {
        Self::start_with(name, std::fs::read_to_string(CONFIG).unwrap())
    }

    /// A sim with this config text.
    fn start_with(name: &str, config: String) -> Sim {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let dir = std::env::temp_dir().join(format!("hmctr-ptu-it-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("sim-ptu.toml");
        std::fs::write(&path, config).unwrap();
        let link = dir.join("ptu");
        let control = dir.join("control.sock");
        let child = spawn(&path, &link, &control);
        Sim {
            _serial: serial,
            child,
            dir,
            config: path,
            link,
            control,
        }
    }

    fn config(&self) -> PtuConfig {
        PtuConfig::load(&self.config).unwrap()
    }

    /// The device is unplugged: SIGKILL, no cleanup (the link is left dangling).
    fn unplug(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Plugged back in: a new sim at the same link.
    fn plug_in(&mut self) {
        self.child = spawn(&self.config, &self.link, &self.control);
    }

    fn driver(&self) -> Ptu {
        self.driver_with(REPLY)
    }

    fn driver_with(&self, reply_timeout: Duration) -> Ptu {
        Ptu::open(&self.link, BAUD, reply_timeout).expect("driver connects")
    }

    /// Send a control command and wait for the reply.
    fn control(&self, cmd: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self
            .dir
            .join(format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        sock.send_to(cmd.as_bytes(), &self.control).unwrap();
        let mut buf = [0u8; 512];
        let n = sock.recv(&mut buf).expect("no control reply");
        let _ = std::fs::remove_file(&me);
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    /// One `status` field.
    fn status(&self, key: &str) -> String {
        let reply = self.control("status");
        assert!(reply.starts_with("ok "), "{reply}");
        reply
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(str::to_owned))
            .unwrap_or_else(|| panic!("no {key} in {reply}"))
    }

    fn status_f64(&self, key: &str) -> f64 {
        self.status(key).parse().unwrap()
    }

    fn status_u64(&self, key: &str) -> u64 {
        self.status(key).parse().unwrap()
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn spawn(config: &Path, link: &Path, control: &Path) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"))
        .arg("ptu")
        .arg("--config")
        .arg(config)
        .arg("--link")
        .arg(link)
        .arg("--control")
        .arg(control)
        .env("HMCTR_LOG", "error")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let line = rx
        .recv_timeout(Duration::from_secs(10))
        .expect("no READY line within 10 s");
    let slave = line
        .trim_end()
        .strip_prefix("PTU_SIM_READY ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
    assert_eq!(std::fs::read_link(link).unwrap(), Path::new(slave));
    child
}

/// |a − b| within `positions` of an axis's queried resolution `rad_per_position`.
fn near(rad_per_position: f64, a: f64, b: f64, positions: f64) -> bool {
    (a - b).abs() <= positions * rad_per_position + 1e-12
}

#[test]
fn connect_queries_resolution_limits_and_sets_modes() {
    let sim = Sim::start("connect");
    let cfg = sim.config();
    assert_eq!(sim.status("echo"), "on", "the unit powers up echoing");
    let mut ptu = sim.driver();
    for (axis, c) in [(Axis::Pan, &cfg.pan), (Axis::Tilt, &cfg.tilt)] {
        assert_eq!(ptu.axis(axis).resolution_arcsec, c.resolution_arcsec);
        let (lo, hi) = ptu.limits(axis);
        assert!(
            near(ptu.resolution(axis), lo, deg(c.min_deg), 0.5),
            "{axis} {lo}"
        );
        assert!(
            near(ptu.resolution(axis), hi, deg(c.max_deg), 0.5),
            "{axis} {hi}"
        );
        let (slo, shi) = ptu.speed_limits(axis);
        assert!(near(ptu.resolution(axis), slo, deg(c.min_speed_deg_s), 0.5));
        assert!(near(ptu.resolution(axis), shi, deg(c.max_speed_deg_s), 0.5));
    }
    // Terse, no echo, and the driver agrees with the unit.
    assert_eq!(sim.status("echo"), "off");
    assert_eq!(sim.status("feedback"), "terse");
    assert!(!ptu.echo().unwrap());
    assert_eq!(ptu.feedback().unwrap(), Feedback::Terse);
    let s = ptu.stats();
    assert_eq!(
        (s.garbled_lines, s.garbage_bytes, s.connects),
        (0, 0, 1),
        "{s:?}"
    );
    assert_eq!(ptu.position().unwrap(), (0.0, 0.0));
}

#[test]
fn resolution_is_queried_not_assumed() {
    // A PTU-46-17.5 (185.1428"/position) with its stock ranges.
    let text = std::fs::read_to_string(CONFIG)
        .unwrap()
        .replace(
            "resolution_arcsec = 46.2857",
            "resolution_arcsec = 185.1428",
        )
        .replace("min_deg = -160.0", "min_deg = -159.0")
        .replace("max_deg = 160.0", "max_deg = 159.0")
        .replace("min_deg = -70.0", "min_deg = -47.0");
    let sim = Sim::start_with("resolution", text);
    let mut ptu = sim.driver();
    assert_eq!(ptu.axis(Axis::Pan).resolution_arcsec, 185.1428);
    assert_eq!(ptu.axis(Axis::Tilt).resolution_arcsec, 185.1428);
    // 159° at 185.1428" per position (the manual's 46-17.5 example has PX 3090).
    let px = (159.0 * 3600.0 / 185.1428_f64).round() as i32;
    assert_eq!(ptu.axis(Axis::Pan).max_position, px);
    assert!(near(
        ptu.resolution(Axis::Tilt),
        ptu.limits(Axis::Tilt).0,
        deg(-47.0),
        0.5
    ));
    assert!(matches!(
        ptu.set_tilt(deg(-50.0)),
        Err(Error::OutOfRange { .. })
    ));
    ptu.set_pan_tilt(deg(21.3), deg(-10.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    // The unit's true angle is what the driver asked for, to one position.
    let r = 185.1428 / 3600.0;
    assert!((sim.status_f64("pan_deg") - 21.3).abs() <= r / 2.0 + 1e-4);
    assert!((sim.status_f64("tilt_deg") + 10.0).abs() <= r / 2.0 + 1e-4);
    let (pan, tilt) = ptu.position().unwrap();
    assert!(near(ptu.resolution(Axis::Pan), pan, deg(21.3), 0.5));
    assert!(near(ptu.resolution(Axis::Tilt), tilt, deg(-10.0), 0.5));
}

#[test]
fn moves_no_faster_than_the_commanded_speed() {
    let sim = Sim::start("speed");
    let mut ptu = sim.driver();
    ptu.set_speed(Axis::Pan, deg(20.0)).unwrap();
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.speed(Axis::Pan).unwrap(),
        deg(20.0),
        0.5
    ));
    let goal = deg(30.0);
    let t0 = Instant::now();
    ptu.set_pan(goal).unwrap();
    let mut samples = vec![];
    let mut fastest: f64 = 0.0;
    loop {
        let (pan, tilt) = ptu.position().unwrap();
        fastest = fastest.max(ptu.current_speed(Axis::Pan).unwrap());
        assert_eq!(tilt, 0.0);
        samples.push(pan);
        if near(ptu.resolution(Axis::Pan), pan, goal, 0.5) {
            break;
        }
        assert!(t0.elapsed() < MOVE, "never arrived: {samples:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let elapsed = t0.elapsed().as_secs_f64();
    // 30° at 20°/s cannot take less than 1.5 s; ramps and a slow host only add.
    assert!(elapsed >= 1.5, "{elapsed} s");
    assert!(elapsed < 1.5 + 5.0, "{elapsed} s");
    assert!(samples.windows(2).all(|w| w[1] >= w[0]), "{samples:?}");
    assert!(samples.len() > 3, "saw the motion, {samples:?}");
    assert!(
        fastest <= deg(20.0) + ptu.resolution(Axis::Pan),
        "{fastest}"
    );
    assert!(fastest > deg(10.0), "{fastest}");
    ptu.await_motion(REPLY).unwrap();
    assert!((sim.status_f64("pan_deg") - 30.0).abs() < 0.01);
}

#[test]
fn pan_tilt_offset_target_and_speed_settings() {
    let sim = Sim::start("settings");
    let mut ptu = sim.driver();
    ptu.set_pan_tilt(deg(-20.0), deg(10.0)).unwrap();
    let (tp, tt) = ptu.target().unwrap();
    assert!(near(ptu.resolution(Axis::Pan), tp, deg(-20.0), 0.5), "{tp}");
    assert!(near(ptu.resolution(Axis::Tilt), tt, deg(10.0), 0.5), "{tt}");
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert_eq!((p, t), (tp, tt));
    ptu.offset(Axis::Pan, deg(5.0)).unwrap();
    ptu.offset(Axis::Tilt, deg(-25.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert!(near(ptu.resolution(Axis::Pan), p, deg(-15.0), 1.0), "{p}");
    assert!(near(ptu.resolution(Axis::Tilt), t, deg(-15.0), 1.0), "{t}");
    // An offset beyond the limit is refused before it is sent.
    assert!(matches!(
        ptu.offset(Axis::Tilt, deg(-60.0)),
        Err(Error::OutOfRange {
            axis: Axis::Tilt,
            ..
        })
    ));

    ptu.set_acceleration(Axis::Tilt, deg(80.0)).unwrap();
    assert!(near(
        ptu.resolution(Axis::Tilt),
        ptu.acceleration(Axis::Tilt).unwrap(),
        deg(80.0),
        0.5
    ));
    ptu.set_base_speed(Axis::Pan, deg(5.0)).unwrap();
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.base_speed(Axis::Pan).unwrap(),
        deg(5.0),
        0.5
    ));
    ptu.set_speed_limits(Axis::Tilt, deg(1.0), deg(40.0))
        .unwrap();
    let (lo, hi) = ptu.speed_limits(Axis::Tilt);
    assert!(
        near(ptu.resolution(Axis::Tilt), lo, deg(1.0), 0.5)
            && near(ptu.resolution(Axis::Tilt), hi, deg(40.0), 0.5)
    );
    // The target speed was clamped by the unit into the new bounds (30°/s fits).
    assert!(near(
        ptu.resolution(Axis::Tilt),
        ptu.speed(Axis::Tilt).unwrap(),
        deg(30.0),
        0.5
    ));
    assert!(matches!(
        ptu.set_speed(Axis::Tilt, deg(45.0)),
        Err(Error::OutOfRange {
            axis: Axis::Tilt,
            ..
        })
    ));
    // Beyond the hardware: the unit refuses, the driver reports it and keeps its bounds.
    match ptu.set_speed_limits(Axis::Tilt, deg(1.0), deg(90.0)) {
        Err(Error::Refused { command, text }) => {
            assert!(command.starts_with("TU"), "{command}");
            assert!(text.contains("Tilt speed cannot exceed"), "{text}");
        }
        other => panic!("{other:?}"),
    }
    assert!(near(
        ptu.resolution(Axis::Tilt),
        ptu.speed_limits(Axis::Tilt).1,
        deg(40.0),
        0.5
    ));
    assert_eq!(ptu.stats().garbled_lines, 0);
}

#[test]
fn limits_are_refused_by_the_driver_and_by_the_unit() {
    let sim = Sim::start("limits");
    let cfg = sim.config();
    let mut ptu = sim.driver();
    let sent = sim.status_u64("commands");
    match ptu.set_tilt(deg(-75.0)) {
        Err(Error::OutOfRange {
            axis: Axis::Tilt,
            value,
            min,
            max,
            ..
        }) => {
            assert_eq!(value, deg(-75.0));
            assert!(near(
                ptu.resolution(Axis::Tilt),
                min,
                deg(cfg.tilt.min_deg),
                0.5
            ));
            assert!(near(
                ptu.resolution(Axis::Tilt),
                max,
                deg(cfg.tilt.max_deg),
                0.5
            ));
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        ptu.set_pan(deg(170.0)),
        Err(Error::OutOfRange {
            axis: Axis::Pan,
            ..
        })
    ));
    // Neither axis is sent when one is out of range.
    assert!(matches!(
        ptu.set_pan_tilt(deg(10.0), deg(40.0)),
        Err(Error::OutOfRange {
            axis: Axis::Tilt,
            ..
        })
    ));
    assert!(matches!(
        ptu.set_speed(Axis::Pan, deg(100.0)),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        ptu.set_pan(f64::NAN),
        Err(Error::OutOfRange { .. })
    ));
    assert_eq!(sim.status_u64("commands"), sent, "nothing reached the unit");

    // Past the driver's checks, the unit refuses too.
    let tn = ptu.axis(Axis::Tilt).min_position;
    let pu = ptu.axis(Axis::Pan).upper_speed;
    let r = ptu
        .command(&PtuCommand::SetPosition(Axis::Tilt, tn - 1), REPLY)
        .unwrap();
    assert_eq!(
        r,
        Reply::Refused(format!("Minimum allowable Tilt position is {tn}"))
    );
    let r = ptu
        .command(
            &PtuCommand::Set(Axis::Pan, SpeedParam::Target, pu + 1),
            REPLY,
        )
        .unwrap();
    assert_eq!(
        r,
        Reply::Refused(format!("Pan speed cannot exceed {pu} positions/sec"))
    );
    assert_eq!(sim.status_u64("refused"), 2);
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(ptu.position().unwrap(), (0.0, 0.0), "nothing moved");
}

#[test]
fn slaved_mode_waits_for_await_immediate_does_not() {
    let sim = Sim::start("modes");
    let mut ptu = sim.driver();
    ptu.set_execution_mode(ExecutionMode::Slaved).unwrap();
    assert_eq!(sim.status("mode"), "slaved");
    ptu.set_pan_tilt(deg(10.0), deg(-5.0)).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        ptu.position().unwrap(),
        (0.0, 0.0),
        "slaved: no motion before A"
    );
    let (tp, _) = ptu.target().unwrap();
    assert!(near(ptu.resolution(Axis::Pan), tp, deg(10.0), 0.5));
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert!(
        near(ptu.resolution(Axis::Pan), p, deg(10.0), 0.5)
            && near(ptu.resolution(Axis::Tilt), t, deg(-5.0), 0.5)
    );

    ptu.set_execution_mode(ExecutionMode::Immediate).unwrap();
    ptu.set_pan(0.0).unwrap();
    let t0 = Instant::now();
    while ptu.position().unwrap().0 != 0.0 {
        assert!(t0.elapsed() < MOVE, "immediate mode did not move");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn halt_stops_short_of_the_target() {
    let sim = Sim::start("halt");
    let mut ptu = sim.driver();
    ptu.set_pan(deg(150.0)).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    ptu.halt().unwrap();
    let t0 = Instant::now();
    ptu.await_motion(MOVE).unwrap();
    // 30°/s down to base speed at 60°/s²: well under a second.
    assert!(t0.elapsed() < Duration::from_secs(5));
    let (p1, _) = ptu.position().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (p2, _) = ptu.position().unwrap();
    assert_eq!(p1, p2, "stopped");
    assert!(p1 > 0.0 && p1 < deg(140.0), "{}", p1.to_degrees());

    ptu.set_pan_tilt(0.0, deg(-60.0)).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    ptu.halt_axis(Axis::Tilt).unwrap();
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert_eq!(p, 0.0, "pan was not halted");
    assert!(t < 0.0 && t > deg(-55.0), "{}", t.to_degrees());
}

#[test]
fn reset_sweeps_for_the_configured_time_and_homes() {
    let sim = Sim::start("reset");
    let reset_time = Duration::from_millis(sim.config().reset_time_ms);
    let mut ptu = sim.driver();
    ptu.set_pan_tilt(deg(20.0), deg(-10.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    let t0 = Instant::now();
    ptu.reset(reset_time + MOVE).unwrap();
    let took = t0.elapsed();
    assert!(took >= reset_time, "{took:?}");
    assert!(took < reset_time + Duration::from_secs(10), "{took:?}");
    assert_eq!(ptu.position().unwrap(), (0.0, 0.0));
    assert_eq!(sim.status("resets"), "1");
    assert_eq!(sim.status("busy"), "idle");
    // A reset too long for its timeout: Timeout, and the late answer does not confuse the
    // next command.
    let t0 = Instant::now();
    match ptu.reset(Duration::from_millis(300)) {
        Err(Error::Timeout { command, .. }) => assert_eq!(command, "R"),
        other => panic!("{other:?}"),
    }
    assert!(t0.elapsed() < Duration::from_secs(3));
    // The unit is still sweeping; let it finish.
    std::thread::sleep(reset_time);
    ptu.set_pan(deg(5.0)).unwrap();
    ptu.await_motion(reset_time + MOVE).unwrap();
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.position().unwrap().0,
        deg(5.0),
        0.5
    ));
    assert_eq!(sim.status("resets"), "2");
    assert_eq!(ptu.stats().stale_replies, 1);
}

#[test]
fn verbose_feedback_and_echo_are_understood() {
    let sim = Sim::start("verbose");
    let mut ptu = sim.driver();
    ptu.set_feedback(Feedback::Verbose).unwrap();
    ptu.set_echo(true).unwrap();
    assert_eq!(sim.status("feedback"), "verbose");
    assert_eq!(sim.status("echo"), "on");
    assert!(ptu.echo().unwrap());
    assert_eq!(ptu.feedback().unwrap(), Feedback::Verbose);
    ptu.set_pan_tilt(deg(3.0), deg(4.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert!(
        near(ptu.resolution(Axis::Pan), p, deg(3.0), 0.5)
            && near(ptu.resolution(Axis::Tilt), t, deg(4.0), 0.5)
    );
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.speed(Axis::Pan).unwrap(),
        deg(30.0),
        0.5
    ));
    assert!(ptu.acceleration(Axis::Tilt).unwrap() > 0.0);
    assert!(matches!(
        ptu.set_tilt(deg(40.0)),
        Err(Error::OutOfRange { .. })
    ));
    let r = ptu
        .command(&PtuCommand::SetPosition(Axis::Pan, i32::MAX), REPLY)
        .unwrap();
    assert!(
        matches!(r, Reply::Refused(ref t) if t.starts_with("Maximum allowable Pan")),
        "{r:?}"
    );
    // Echoed commands are not noise.
    assert_eq!(ptu.stats().garbled_lines, 0);
    // Reconnecting restores terse without echo.
    ptu.reconnect().unwrap();
    assert_eq!(sim.status("echo"), "off");
    assert_eq!(ptu.feedback().unwrap(), Feedback::Terse);
}

#[test]
fn garbage_from_the_unit_is_counted_and_skipped() {
    let sim = Sim::start("garbage");
    let mut ptu = sim.driver();
    ptu.set_pan(deg(7.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    assert_eq!(ptu.stats().garbage_bytes, 0);
    for round in 1..=3 {
        assert_eq!(sim.control("garbage 300"), "ok");
        let (p, t) = ptu.position().unwrap();
        assert!(
            near(ptu.resolution(Axis::Pan), p, deg(7.0), 0.5),
            "round {round}: {p}"
        );
        assert_eq!(t, 0.0);
        let s = ptu.stats();
        assert!(s.garbled_lines >= round, "{s:?}");
        // Random bytes: only the few CR/LF among them are not counted.
        assert!(s.garbage_bytes >= 250 * round, "{s:?}");
    }
    // The next commands work.
    assert_eq!(sim.control("garbage 200"), "ok");
    ptu.set_tilt(deg(5.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    let (p, t) = ptu.position().unwrap();
    assert!(
        near(ptu.resolution(Axis::Pan), p, deg(7.0), 0.5)
            && near(ptu.resolution(Axis::Tilt), t, deg(5.0), 0.5)
    );
    assert_eq!(sim.status_u64("garbage_bytes_sent"), 1100);
}

#[test]
fn garbage_from_the_host_is_refused_by_the_unit_and_skipped() {
    let sim = Sim::start("hostgarbage");
    let mut ptu = sim.driver();
    // Another writer on the line: noise, then a malformed command.
    let mut noise = std::fs::OpenOptions::new()
        .write(true)
        .custom_flags((OFlag::O_NOCTTY | OFlag::O_NONBLOCK).bits())
        .open(&sim.link)
        .unwrap();
    noise.write_all(b"\x00\x07zz!* PPxyz\r").unwrap();
    let t0 = Instant::now();
    while sim.status_u64("refused") < 2 {
        assert!(t0.elapsed() < REPLY, "the unit did not refuse the noise");
        std::thread::sleep(Duration::from_millis(10));
    }
    // Its `!` answers wait on the line; the driver skips them before its next command.
    ptu.set_pan(deg(2.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.position().unwrap().0,
        deg(2.0),
        0.5
    ));
    let s = ptu.stats();
    assert_eq!(s.garbled_lines, 2, "{s:?}");
}

#[test]
fn stall_times_out_then_recovers() {
    let sim = Sim::start("stall");
    let mut ptu = sim.driver_with(Duration::from_millis(500));
    ptu.set_pan(deg(10.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    assert_eq!(sim.control("stall 1500"), "ok");
    let t0 = Instant::now();
    match ptu.position() {
        Err(Error::Timeout { command, .. }) => assert_eq!(command, "PP"),
        other => panic!("{other:?}"),
    }
    let waited = t0.elapsed();
    assert!(
        waited >= Duration::from_millis(500) && waited < Duration::from_secs(3),
        "{waited:?}"
    );
    std::thread::sleep(Duration::from_millis(1500));
    // The late answer to PP is not taken for the next one.
    let (p, t) = ptu.position().unwrap();
    assert!(near(ptu.resolution(Axis::Pan), p, deg(10.0), 0.5), "{p}");
    assert_eq!(t, 0.0);
    assert!(ptu.is_connected());
}

#[test]
fn unplugged_then_plugged_back_in() {
    let mut sim = Sim::start("unplug");
    let mut ptu = sim.driver();
    ptu.set_pan(deg(12.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();

    sim.unplug();
    let t0 = Instant::now();
    let err = ptu.position().unwrap_err();
    assert!(
        matches!(err, Error::Gone(_) | Error::Timeout { .. }),
        "{err:?}"
    );
    assert!(t0.elapsed() < Duration::from_secs(5), "no hang");
    // Still unplugged: every call fails quickly, none hangs.
    let t0 = Instant::now();
    let err = ptu.set_pan(0.0).unwrap_err();
    assert!(
        matches!(err, Error::Gone(_) | Error::Timeout { .. }),
        "{err:?}"
    );
    assert!(t0.elapsed() < Duration::from_secs(5), "no hang");
    assert!(!ptu.is_connected());

    sim.plug_in();
    // The next call reopens the same path and connects again: a fresh unit at 0.
    assert_eq!(ptu.position().unwrap(), (0.0, 0.0));
    assert!(ptu.is_connected());
    assert_eq!(ptu.stats().connects, 2);
    assert_eq!(sim.status("echo"), "off");
    ptu.set_pan(deg(3.0)).unwrap();
    ptu.await_motion(MOVE).unwrap();
    assert!(near(
        ptu.resolution(Axis::Pan),
        ptu.position().unwrap().0,
        deg(3.0),
        0.5
    ));

    // And once more, with an explicit reconnect.
    sim.unplug();
    sim.plug_in();
    ptu.reconnect().unwrap();
    assert_eq!(ptu.position().unwrap(), (0.0, 0.0));
}

#[test]
fn sigterm_removes_link_and_exits_cleanly() {
    let mut sim = Sim::start("sigterm");
    assert!(sim
        .link
        .symlink_metadata()
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(sim.control.exists());
    kill(Pid::from_raw(sim.child.id() as i32), Signal::SIGTERM).unwrap();
    let deadline = Instant::now() + Duration::from_secs(3);
    let status = loop {
        if let Some(s) = sim.child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "sim did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "{status:?}");
    assert!(sim.link.symlink_metadata().is_err(), "link left behind");
    assert!(!sim.control.exists(), "control socket left behind");
}
