//! End-to-end tests of `hmctr-sim titan`: the real binary behind a real pty,
//! driven like the servo drives it (one setpoint per millisecond).

use std::fs::File;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_titan_link::*;
use nix::fcntl::OFlag;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim-titan.toml");
const HOME_DEG: [f64; 6] = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
const AZIMUTH_MAX_VEL_DEG_S: f64 = 60.0;

/// The tests are soft real-time (1 ms cycles, 50 ms watchdog): run them one
/// at a time so they do not starve each other on a small machine.
static SERIAL: Mutex<()> = Mutex::new(());

/// A running simulator; killed and cleaned up on drop.
struct Sim {
    _serial: MutexGuard<'static, ()>,
    child: Child,
    dir: PathBuf,
    link: PathBuf,
    control: PathBuf,
    slave: PathBuf,
}

impl Sim {
    fn start(name: &str) -> Sim {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let dir = std::env::temp_dir().join(format!("hmctr-sim-it-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("titan");
        let control = dir.join("control.sock");
        // A stale link from a previous run must be replaced.
        std::os::unix::fs::symlink("/dev/pts/nonexistent", &link).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"))
            .args(["titan", "--config", CONFIG, "--link"])
            .arg(&link)
            .arg("--control")
            .arg(&control)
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
            .strip_prefix("TITAN_SIM_READY ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .into();
        Sim {
            _serial: serial,
            child,
            dir,
            link,
            control,
            slave,
        }
    }

    /// Open the port like a host would: through the link, non-blocking.
    fn open_port(&self) -> File {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags((OFlag::O_NOCTTY | OFlag::O_NONBLOCK).bits())
            .open(&self.link)
            .unwrap()
    }

    /// Send a control command and wait for the reply.
    fn control(&self, cmd: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self
            .dir
            .join(format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        sock.send_to(cmd.as_bytes(), &self.control).unwrap();
        let mut buf = [0u8; 512];
        let n = sock.recv(&mut buf).expect("no control reply");
        let _ = std::fs::remove_file(&me);
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    /// `status` reply as key → value.
    fn status(&self, key: &str) -> String {
        let reply = self.control("status");
        assert!(reply.starts_with("ok "), "{reply}");
        reply
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(str::to_owned))
            .unwrap_or_else(|| panic!("no {key} in {reply}"))
    }

    fn wait_exit(&mut self, within: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(Instant::now() < deadline, "sim did not exit");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The servo's side, simplified: one setpoint per tick, read what came back.
struct Host {
    port: File,
    dec: Decoder,
    /// Seq of the next setpoint.
    seq: u16,
    /// Unsent bytes of the last setpoint.
    tx: Vec<u8>,
    /// Setpoints not sent because the pty was full.
    dropped: u64,
    /// (arrival, frame seq, feedback)
    rx: Vec<(Instant, u16, Feedback)>,
}

impl Host {
    fn new(port: File) -> Host {
        Host {
            port,
            dec: Decoder::new(),
            seq: 0,
            tx: Vec::new(),
            dropped: 0,
            rx: Vec::new(),
        }
    }

    /// Queue one setpoint and write what the pty takes. A partial write is
    /// completed before anything new is sent (a half frame would corrupt the
    /// stream); while a previous frame is still pending, new setpoints are
    /// dropped rather than queued — stale commands are worthless.
    fn send(&mut self, sp: &Setpoint) {
        self.flush();
        if !self.tx.is_empty() {
            self.dropped += 1;
            return;
        }
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_setpoint(sp, self.seq, &mut buf);
        self.seq = self.seq.wrapping_add(1);
        self.tx.extend_from_slice(&buf[..n]);
        self.flush();
    }

    fn flush(&mut self) {
        while !self.tx.is_empty() {
            match self.port.write(&self.tx) {
                Ok(n) => {
                    self.tx.drain(..n);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) => panic!("write: {e}"),
            }
        }
    }

    fn receive(&mut self) {
        let mut buf = [0u8; 4096];
        loop {
            match self.port.read(&mut buf) {
                Ok(0) => return,
                Ok(n) => {
                    let mut rest = &buf[..n];
                    while !rest.is_empty() {
                        let k = self.dec.push(rest);
                        rest = &rest[k..];
                        while let Some(f) = self.dec.next_frame() {
                            match f {
                                Frame::Feedback { seq, feedback } => {
                                    self.rx.push((Instant::now(), seq, feedback))
                                }
                                Frame::Setpoint { .. } => panic!("sim echoed a setpoint"),
                            }
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) => panic!("read: {e}"),
            }
        }
    }

    /// Send `sp` every millisecond for `dur`.
    fn cycle_for(&mut self, dur: Duration, sp: &Setpoint) {
        let start = Instant::now();
        let mut next = start;
        while next - start < dur {
            self.send(sp);
            self.receive();
            next += Duration::from_millis(1);
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }

    /// Collect replies still in flight: until the last setpoint sent is
    /// acknowledged, or 1 s on a loaded machine (then 20 ms more for luck).
    fn settle(&mut self) {
        let last = self.seq.wrapping_sub(1);
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline && self.rx.last().is_none_or(|r| r.2.ack_seq != last) {
            std::thread::sleep(Duration::from_millis(2));
            self.flush();
            self.receive();
        }
        std::thread::sleep(Duration::from_millis(20));
        self.receive();
    }
}

fn rad(deg: [f64; 6]) -> [f64; 6] {
    deg.map(f64::to_radians)
}

fn drive(q: [f64; 6]) -> Setpoint {
    Setpoint {
        flags: SetpointFlags::DRIVE,
        q,
        qd: [0.0; 6],
        gripper: 0.0,
    }
}

#[test]
fn tracks_goal_no_faster_than_plant_limit() {
    let sim = Sim::start("track");
    assert_eq!(std::fs::read_link(&sim.link).unwrap(), sim.slave);
    let mut host = Host::new(sim.open_port());
    let mut goal_deg = HOME_DEG;
    goal_deg[0] += 30.0;
    let sp = drive(rad(goal_deg));
    let t0 = Instant::now();
    host.cycle_for(Duration::from_millis(500), &sp);
    // ~20° in 0.5 s nominally. On a starved machine the host can miss the
    // 50 ms watchdog, and each trip brakes the arm: give it up to 2 s more.
    let moved_deg = |h: &Host| (h.rx.last().unwrap().2.q[0] - h.rx[0].2.q[0]).to_degrees();
    while moved_deg(&host) < 10.0 && t0.elapsed() < Duration::from_millis(2500) {
        host.cycle_for(Duration::from_millis(100), &sp);
    }
    host.settle();
    let elapsed = t0.elapsed().as_secs_f64();

    let n = host.rx.len();
    // One reply per setpoint; allow a loaded machine to lose cycles.
    assert!(n > 250, "only {n} replies");
    assert_eq!(host.dec.stats().crc_errors, 0);
    assert_eq!(host.rx.last().unwrap().2.ack_seq, host.seq.wrapping_sub(1));

    let first = &host.rx[0].2;
    let last = &host.rx[n - 1].2;
    assert!((first.q[0] - rad(HOME_DEG)[0]).abs() < 1f64.to_radians());
    let moved = (last.q[0] - first.q[0]).to_degrees();
    assert!(moved > 10.0, "azimuth moved only {moved}°");
    assert!(last.q[0] <= rad(goal_deg)[0] + 1e-6);
    // No faster than the plant's 60°/s, measured against wall time.
    assert!(
        moved <= AZIMUTH_MAX_VEL_DEG_S * elapsed + 0.1,
        "{moved}° in {elapsed} s"
    );
    for (_, _, fb) in &host.rx {
        assert!(fb.qd[0].to_degrees().abs() <= AZIMUTH_MAX_VEL_DEG_S + 1e-3);
        // Other joints were commanded to stay home.
        assert!((fb.q[1] - rad(HOME_DEG)[1]).abs() < 1e-5);
    }
    let s = last.status;
    assert!(s.contains(StatusFlags::HYDRAULICS_ON));
    assert!(!s.intersects(StatusFlags::BRAKES_ENGAGED | StatusFlags::SETPOINT_TIMEOUT));
}

#[test]
fn watchdog_trips_when_host_goes_silent() {
    let sim = Sim::start("watchdog");
    let mut host = Host::new(sim.open_port());
    let mut goal_deg = HOME_DEG;
    goal_deg[0] += 90.0;
    host.cycle_for(Duration::from_millis(200), &drive(rad(goal_deg)));
    host.settle();
    // Silence: 50 ms until the watchdog trips + < 125 ms of braking from 50°/s.
    std::thread::sleep(Duration::from_millis(250));
    let before = host.rx.len();
    host.cycle_for(Duration::from_millis(20), &drive(rad(goal_deg)));
    host.settle();
    let after = &host.rx[before..];
    assert!(!after.is_empty());
    // The first reply after the silence reports the timeout, later ones not.
    assert!(after[0].2.status.contains(StatusFlags::SETPOINT_TIMEOUT));
    assert!(!after
        .last()
        .unwrap()
        .2
        .status
        .contains(StatusFlags::SETPOINT_TIMEOUT));
    // Braked to rest during the silence (the reply shows the state just
    // before the resuming setpoint was applied).
    assert_eq!(after[0].2.qd, [0.0; 6]);
    let coast = (after[0].2.q[0] - host.rx[before - 1].2.q[0]).to_degrees();
    assert!(coast < 8.0, "coasted {coast}° while the host was silent");
}

#[test]
fn stall_silences_replies_for_the_given_time() {
    let sim = Sim::start("stall");
    let mut host = Host::new(sim.open_port());
    let sp = drive(rad(HOME_DEG));
    host.cycle_for(Duration::from_millis(100), &sp);
    // No setpoint is sent while the command is in flight, so every setpoint
    // from `first_seq` on reaches the sim after the stall began.
    let first_seq = host.seq;
    assert_eq!(sim.control("stall 300"), "ok");
    let t_cmd = Instant::now();
    host.cycle_for(Duration::from_millis(600), &sp);
    host.settle();
    // Arrival of the first answer to a post-command setpoint. Host-side
    // scheduling delays can only make this later, never earlier.
    let (first_answer, _, _) = host
        .rx
        .iter()
        .find(|r| r.2.ack_seq.wrapping_sub(first_seq) < 0x8000)
        .expect("no reply after the stall");
    let silence = *first_answer - t_cmd;
    assert!(
        silence >= Duration::from_millis(280) && silence <= Duration::from_millis(1500),
        "silence {silence:?}"
    );
    let resumed: Vec<_> = host.rx.iter().filter(|r| r.0 > t_cmd).collect();
    assert!(resumed.len() > 50, "{} replies after stall", resumed.len());
    // The sim's own watchdog saw the stall.
    assert!(resumed
        .iter()
        .any(|r| r.2.status.contains(StatusFlags::SETPOINT_TIMEOUT)));
    assert_eq!(host.dec.stats().crc_errors, 0);
}

#[test]
fn garbage_corrupt_and_drop_are_seen_by_the_host() {
    let sim = Sim::start("faults");
    let mut host = Host::new(sim.open_port());
    let sp = drive(rad(HOME_DEG));
    host.cycle_for(Duration::from_millis(50), &sp);
    host.settle();
    let clean = host.dec.stats();
    assert_eq!(clean.bytes_skipped, 0);

    assert_eq!(sim.control("garbage 200"), "ok");
    host.cycle_for(Duration::from_millis(50), &sp);
    host.settle();
    let s = host.dec.stats();
    assert!(s.bytes_skipped >= 200, "{s:?}");

    assert_eq!(sim.control("corrupt 5"), "ok");
    host.cycle_for(Duration::from_millis(50), &sp);
    host.settle();
    let s2 = host.dec.stats();
    assert_eq!(s2.crc_errors - s.crc_errors, 5, "{s2:?}");

    let replies_before = host.rx.len();
    let sent_before = host.seq;
    assert_eq!(sim.control("drop 20"), "ok");
    host.cycle_for(Duration::from_millis(60), &sp);
    host.settle();
    let sent = u64::from(host.seq.wrapping_sub(sent_before));
    let got = (host.rx.len() - replies_before) as u64;
    assert_eq!(got, sent - 20, "sent {sent}, got {got}");

    assert_eq!(sim.status("setpoints_dropped"), "20");
    assert_eq!(sim.status("replies_corrupted"), "5");
    assert_eq!(sim.status("garbage_bytes_sent"), "200");
    assert_eq!(sim.status("bad_frames"), "0");
    let ok: u64 = sim.status("setpoints_ok").parse().unwrap();
    let replied: u64 = sim.status("replies_sent").parse().unwrap();
    assert_eq!(ok, u64::from(host.seq));
    assert_eq!(replied, ok - 20);
    let q = sim.status("q_deg");
    assert_eq!(q.split(',').count(), 6, "{q}");

    // Bad commands are answered, not fatal.
    assert!(sim.control("explode").starts_with("error: "));
}

/// `brake-edge`: the read of the first setpoint raising BRAKE, and of the first dropping it, on
/// the samples' clock (the e-stop latency at the wire, issue #13).
#[test]
fn brake_edges_are_stamped_when_their_frames_are_read() {
    let sim = Sim::start("brakeedge");
    // (rise_ns, fall_ns, brake)
    let edges = || -> (u64, u64, u64) {
        let reply = sim.control("brake-edge");
        let v: Vec<u64> = reply
            .strip_prefix("ok ")
            .unwrap_or_else(|| panic!("{reply}"))
            .split(' ')
            .map(|n| n.parse().unwrap())
            .collect();
        assert_eq!(v.len(), 3, "{reply}");
        (v[0], v[1], v[2])
    };
    let mut host = Host::new(sim.open_port());
    let drive = drive(rad(HOME_DEG));
    let brake = Setpoint {
        flags: SetpointFlags::BRAKE,
        ..drive
    };
    // The sim starts braked: braking frames first are no edge.
    host.cycle_for(Duration::from_millis(20), &brake);
    host.settle();
    assert_eq!(edges(), (0, 0, 1));

    let t0 = shared_types::monotonic_ns();
    host.cycle_for(Duration::from_millis(20), &drive);
    host.settle();
    let (rise, fall, b) = edges();
    assert_eq!((rise, b), (0, 0));
    assert!(
        fall > t0,
        "fall {fall} before the first drive frame was sent at {t0}"
    );

    // One braking frame: its edge lies between its write and its reply.
    let before = shared_types::monotonic_ns();
    host.send(&brake);
    host.settle();
    let after = shared_types::monotonic_ns();
    let (rise, fall2, b) = edges();
    assert!(
        (before..=after).contains(&rise),
        "rise {rise} outside [{before}, {after}]"
    );
    assert_eq!((fall2, b), (fall, 1), "no drive frame since");
    // More braking frames raise nothing new.
    host.cycle_for(Duration::from_millis(20), &brake);
    host.settle();
    assert_eq!(edges(), (rise, fall, 1));

    host.cycle_for(Duration::from_millis(5), &drive);
    host.settle();
    let (rise2, fall3, b) = edges();
    assert_eq!((rise2, b), (rise, 0));
    assert!(fall3 > after, "a new falling edge after the braking frames");
    assert!(sim.control("brake-edge now").starts_with("error: "));
}

#[test]
fn host_garbage_is_counted_and_skipped() {
    let sim = Sim::start("hostgarbage");
    let mut host = Host::new(sim.open_port());
    let sp = drive(rad(HOME_DEG));
    host.port
        .write_all(&[0x00, 0x11, SYNC0, SYNC1, 0x33, 0x99])
        .unwrap();
    host.cycle_for(Duration::from_millis(30), &sp);
    host.settle();
    assert!(!host.rx.is_empty());
    assert_ne!(sim.status("bytes_skipped"), "0");
    assert_eq!(sim.status("bad_frames"), "1"); // the fake header, unknown type
}

#[test]
fn host_can_reopen_the_port() {
    let sim = Sim::start("reopen");
    let sp = drive(rad(HOME_DEG));
    {
        let mut host = Host::new(sim.open_port());
        host.cycle_for(Duration::from_millis(30), &sp);
        host.settle();
        assert!(!host.rx.is_empty());
    }
    // Closed: the sim must survive (its own slave fd keeps the pty alive).
    std::thread::sleep(Duration::from_millis(100));
    let mut host = Host::new(sim.open_port());
    host.cycle_for(Duration::from_millis(30), &sp);
    host.settle();
    assert!(host.rx.len() > 10);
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
    assert!(Path::new(&sim.control).exists());
    kill(Pid::from_raw(sim.child.id() as i32), Signal::SIGTERM).unwrap();
    let status = sim.wait_exit(Duration::from_secs(3));
    assert!(status.success(), "{status:?}");
    assert!(sim.link.symlink_metadata().is_err(), "link left behind");
    assert!(!sim.control.exists(), "control socket left behind");
}

/// The contact model: the tool tip pressed into the mock-up's table top (z = 800 mm in
/// config/scene/mockup.toml) makes the F/T sensor in the feedback feel the table push back.
#[test]
fn pressing_the_tool_into_the_table_is_felt_by_the_ft_sensor() {
    use hmctr_kinematics::{Joints, Rpy, Titan2};
    let arm = Titan2::nominal();
    // Tool pointing straight down (approach = −z: pitch 90°) at x = 1.3 m over the table.
    let down = Rpy::from_degrees(0.0, 90.0, 0.0).to_quaternion();
    let at =
        |z: f64| nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(1.3, 0.0, z), down);
    let home = Joints::from(rad(HOME_DEG));
    let q_hover = arm.ik(&at(0.85), &home).unwrap();
    let q_press = arm.ik(&at(0.79), &q_hover).unwrap();
    let sim = Sim::start("contact");
    let mut host = Host::new(sim.open_port());
    let reach = |host: &mut Host, q: &Joints| {
        let sp = drive((*q).into());
        let t0 = Instant::now();
        loop {
            host.cycle_for(Duration::from_millis(200), &sp);
            let fb = host.rx.last().unwrap().2;
            let err = (0..6).map(|i| (fb.q[i] - q[i]).abs()).fold(0.0, f64::max);
            if err < 2e-4 || t0.elapsed() > Duration::from_secs(20) {
                return fb;
            }
        }
    };
    // 35 mm above the table top with a 15 mm tool sphere: free.
    let fb = reach(&mut host, &q_hover);
    assert_eq!(fb.wrench, [0.0; 6], "{fb:?}");
    // 10 mm into the table: 25 mm deep at 2 N/mm = 50 N, pushing up = −X of the sensor
    // (its X is the tool's approach, pointing down).
    let fb = reach(&mut host, &q_press);
    let [fx, fy, fz, ..] = fb.wrench;
    assert!((fx + 50.0).abs() < 2.0, "{:?}", fb.wrench);
    assert!(fy.abs() < 1.0 && fz.abs() < 1.0, "{:?}", fb.wrench);
    // The contact point is on the approach axis, in line with the force: no moment.
    assert!(
        fb.wrench[3..].iter().all(|m| m.abs() < 0.2),
        "{:?}",
        fb.wrench
    );
    // The control socket's status shows it too.
    let w = sim.status("wrench");
    let fx_status: f64 = w.split(',').next().unwrap().parse().unwrap();
    assert!((fx_status + 50.0).abs() < 2.0, "{w}");
}
