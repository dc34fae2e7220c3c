//! End-to-end tests of `hmctr-sim minimaster`: the real binary behind a real
//! pty, polled like a host would poll it.

use std::fs::File;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_master_link::*;
use nix::fcntl::OFlag;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

const CONFIG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/sim-minimaster.toml"
);
const HOME_DEG: [f64; 6] = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
const COUNTS_PER_RAD: f64 = 651.9;
/// Shipped config's noise, ± counts.
const NOISE: i32 = 1;

/// Timing-sensitive: one sim at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn counts(deg: f64) -> i32 {
    (deg.to_radians() * COUNTS_PER_RAD).round() as i32
}

fn deg(counts: i32) -> f64 {
    (f64::from(counts) / COUNTS_PER_RAD).to_degrees()
}

fn test_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hmctr-mm-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A running simulator; killed and cleaned up on drop.
struct Sim {
    _serial: MutexGuard<'static, ()>,
    child: Child,
    dir: PathBuf,
    link: PathBuf,
    control: PathBuf,
    /// When the READY line arrived (≈ the sim's time origin).
    ready_at: Instant,
    /// Stdout lines after READY (there must be none).
    extra_stdout: Arc<Mutex<Vec<String>>>,
}

impl Sim {
    fn start(name: &str, script: Option<&str>) -> Sim {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let dir = test_dir(name);
        let link = dir.join("minimaster");
        let control = dir.join("control.sock");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"));
        cmd.args(["minimaster", "--config", CONFIG, "--link"])
            .arg(&link)
            .arg("--control")
            .arg(&control)
            .env("HMCTR_LOG", "error")
            .stdout(Stdio::piped());
        if let Some(text) = script {
            let path = dir.join("script.txt");
            std::fs::write(&path, text).unwrap();
            cmd.arg("--script").arg(path);
        }
        let mut child = cmd.spawn().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let extra_stdout = Arc::new(Mutex::new(Vec::new()));
        let more = Arc::clone(&extra_stdout);
        std::thread::spawn(move || {
            let mut lines = BufReader::new(stdout).lines();
            let first = lines.next().and_then(Result::ok).unwrap_or_default();
            let _ = tx.send(first);
            // Anything more on stdout breaks the contract: keep it to check.
            for extra in lines.map_while(Result::ok) {
                more.lock().unwrap().push(extra);
            }
        });
        let line = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("no READY line within 10 s");
        let ready_at = Instant::now();
        let slave = line
            .strip_prefix("MINIMASTER_SIM_READY ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
        assert_eq!(std::fs::read_link(&link).unwrap(), Path::new(slave));
        Sim {
            _serial: serial,
            child,
            dir,
            link,
            control,
            ready_at,
            extra_stdout,
        }
    }

    fn open_port(&self) -> Host {
        let port = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags((OFlag::O_NOCTTY | OFlag::O_NONBLOCK).bits())
            .open(&self.link)
            .unwrap();
        Host {
            port,
            dec: Decoder::new(),
            seq: 0,
            rx: Vec::new(),
            t0: self.ready_at,
        }
    }

    fn control(&self, cmd: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self
            .dir
            .join(format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        sock.send_to(cmd.as_bytes(), &self.control).unwrap();
        let mut buf = [0u8; 1024];
        let n = sock.recv(&mut buf).expect("no control reply");
        let _ = std::fs::remove_file(&me);
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    fn status(&self, key: &str) -> String {
        let reply = self.control("status");
        assert!(reply.starts_with("ok "), "{reply}");
        reply
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(str::to_owned))
            .unwrap_or_else(|| panic!("no {key} in {reply}"))
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The host's side: poll, read samples.
struct Host {
    port: File,
    dec: Decoder,
    seq: u16,
    /// (seconds since READY, frame seq, sample)
    rx: Vec<(f64, u16, Sample)>,
    t0: Instant,
}

impl Host {
    fn send(&mut self, bytes: &[u8]) {
        self.port.write_all(bytes).unwrap();
    }

    fn poll(&mut self) {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_poll(self.seq, &mut buf);
        self.seq = self.seq.wrapping_add(1);
        self.send(&buf[..n]);
    }

    fn screen(&mut self, line: u8, text: &str) {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_screen(line, text, self.seq, &mut buf).unwrap();
        self.seq = self.seq.wrapping_add(1);
        self.send(&buf[..n]);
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
                        while let Some(m) = self.dec.next_message() {
                            match m {
                                Message::Sample { seq, sample } => {
                                    self.rx.push((self.t0.elapsed().as_secs_f64(), seq, sample))
                                }
                                other => panic!("sim sent {other:?}"),
                            }
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) => panic!("read: {e}"),
            }
        }
    }

    /// Poll every `period` for `dur`.
    fn poll_for(&mut self, dur: Duration, period: Duration) {
        let start = Instant::now();
        let mut next = start;
        while next - start < dur {
            self.poll();
            self.receive();
            next += period;
            if let Some(w) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
        }
        self.settle();
    }

    /// Wait (up to 1 s) for the answer to the last poll sent.
    fn settle(&mut self) {
        let last = self.seq.wrapping_sub(1);
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline && self.rx.last().is_none_or(|r| r.1 != last) {
            std::thread::sleep(Duration::from_millis(2));
            self.receive();
        }
        std::thread::sleep(Duration::from_millis(10));
        self.receive();
    }

    /// Poll once and return the answer.
    fn sample(&mut self) -> Sample {
        self.poll();
        self.settle();
        let (_, seq, s) = *self.rx.last().expect("no sample");
        assert_eq!(seq, self.seq.wrapping_sub(1), "no answer to the last poll");
        s
    }
}

fn assert_near_counts(sample: &Sample, want_deg: [f64; 6], tol: i32) {
    for (j, d) in want_deg.iter().enumerate() {
        let want = counts(*d);
        assert!(
            (sample.counts[j] - want).abs() <= tol,
            "joint {j}: {} counts, want {want} ± {tol} ({sample:?})",
            sample.counts[j]
        );
    }
}

#[test]
fn polls_are_answered_with_the_home_pose() {
    let sim = Sim::start("polls", None);
    let mut host = sim.open_port();
    host.poll_for(Duration::from_millis(300), Duration::from_millis(5));
    let n = host.rx.len();
    assert!(n > 30, "only {n} samples");
    assert_eq!(n as u16, host.seq, "one sample per poll");
    for (i, (_, seq, s)) in host.rx.iter().enumerate() {
        assert_eq!(*seq, i as u16, "reply seq echoes the poll");
        assert_eq!(s.sample_seq, i as u16, "master's own counter");
        assert_near_counts(s, HOME_DEG, NOISE);
        assert_eq!((s.keys, s.freeze, s.squeeze), (0, false, SQUEEZE_NONE));
    }
    // The noise is there (±1 count on six joints over many samples).
    assert!(host.rx.iter().any(|(_, _, s)| s.counts[1] != counts(45.0)));
    assert_eq!(host.dec.stats().bad_frames(), 0);
    assert_eq!(sim.status("polls"), n.to_string());
    assert_eq!(sim.status("bad_frames"), "0");
    assert_eq!(sim.status("script"), "none");
    assert!(sim.extra_stdout.lock().unwrap().is_empty());
}

#[test]
fn screen_lines_appear_in_the_lcd() {
    let sim = Sim::start("screen", None);
    let mut host = sim.open_port();
    host.screen(0, "HMCTR  mode: PAUSE");
    host.screen(7, &"0123456789".repeat(5));
    host.screen(3, "Grüße");
    // Frames are handled in order: once this poll is answered, the screens
    // before it are on the LCD.
    host.sample();
    let lcd = sim.control("screen");
    let lines: Vec<&str> = lcd.split('\n').collect();
    assert_eq!(lines.len(), 8, "{lcd:?}");
    assert_eq!(lines[0], "HMCTR  mode: PAUSE");
    assert_eq!(lines[3], "Gr??e");
    assert_eq!(lines[7], &"0123456789".repeat(4));
    assert!(lines[1].is_empty());
    assert_eq!(sim.status("screens"), "3");

    host.screen(0, "HMCTR  mode: TELEOP");
    host.sample();
    assert!(sim.control("screen").starts_with("HMCTR  mode: TELEOP\n"));
}

#[test]
fn script_plays_moves_and_keys_on_time() {
    let script = "\
        # joints change over time, keys at the right time\n\
        0.0 joints 0 45 -90 45 0 0\n\
        0.5 move 1.0 20 45 -90 45 0 0   # azimuth 0 -> 20 over 1 s\n\
        0.8 key 3 0.4\n\
        1.8 freeze on\n\
        1.8 squeeze close\n";
    let sim = Sim::start("script", Some(script));
    let mut host = sim.open_port();
    host.poll_for(Duration::from_millis(2200), Duration::from_millis(10));
    let rx = &host.rx;
    assert!(rx.len() > 100, "{} samples", rx.len());
    let az = |s: &Sample| deg(s.counts[0]);
    let slack = 0.15; // s: process start-up and scheduling

    for (t, _, s) in rx {
        if *t < 0.5 - slack {
            assert!(az(s).abs() < 0.2, "moved early: {} at {t}", az(s));
        }
        if *t > 1.5 + slack {
            assert!((az(s) - 20.0).abs() < 0.2, "not at goal: {} at {t}", az(s));
        }
        // Linear in time during the move (± the slack in time).
        if (0.5..1.5).contains(t) {
            let lo = 20.0 * (t - 0.5 - slack).clamp(0.0, 1.0);
            let hi = 20.0 * (t - 0.5 + slack).clamp(0.0, 1.0);
            assert!(az(s) >= lo - 0.2 && az(s) <= hi + 0.2, "{} at {t}", az(s));
        }
        // The other joints stay home.
        assert!((deg(s.counts[1]) - 45.0).abs() < 0.2);
    }
    // Monotone (within the noise).
    for w in rx.windows(2) {
        assert!(w[1].2.counts[0] >= w[0].2.counts[0] - 2 * NOISE);
    }

    let held: Vec<f64> = rx.iter().filter(|r| r.2.key_held(3)).map(|r| r.0).collect();
    assert!(!held.is_empty(), "key 3 never seen");
    let (first, last) = (held[0], *held.last().unwrap());
    assert!((first - 0.8).abs() < slack, "key 3 pressed at {first}");
    assert!((last - 1.2).abs() < slack, "key 3 released at {last}");
    assert!(rx.iter().all(|r| r.2.keys & !(1 << 3) == 0), "other keys");

    let (t_last, _, s_last) = rx.last().unwrap();
    assert!(*t_last > 1.9);
    assert!(s_last.freeze);
    assert_eq!(s_last.squeeze, SQUEEZE_CLOSED);
    assert!(rx.iter().filter(|r| r.0 < 1.8 - slack).all(|r| !r.2.freeze));
    assert_eq!(sim.status("script"), "finished");
}

#[test]
fn wait_screen_waits_for_the_text() {
    let script = "\
        0.0 wait-screen \"TELEOP\" 20\n\
        0.2 key 5 0.3\n\
        0.2 joints 10 45 -90 45 0 0\n";
    let sim = Sim::start("waitscreen", Some(script));
    let mut host = sim.open_port();
    host.screen(0, "mode: PAUSE");
    host.poll_for(Duration::from_millis(800), Duration::from_millis(10));
    assert!(host.rx.iter().all(|r| r.2.keys == 0), "key before the text");
    assert_near_counts(&host.rx.last().unwrap().2, HOME_DEG, NOISE);
    assert_eq!(sim.status("script"), "waiting");
    assert_eq!(sim.status("script_line"), "1");

    let before = host.rx.len();
    let shown = Instant::now();
    host.screen(0, "mode: TELEOP");
    host.poll_for(Duration::from_millis(700), Duration::from_millis(10));
    let after = &host.rx[before..];
    let t_key = after
        .iter()
        .find(|r| r.2.key_held(5))
        .map(|r| r.0 - shown.duration_since(host.t0).as_secs_f64())
        .expect("key 5 never pressed");
    // 0.2 s of script time after the text appeared.
    assert!(
        (0.1..0.4).contains(&t_key),
        "key 5 {t_key} s after the text"
    );
    assert_near_counts(
        &after.last().unwrap().2,
        [10.0, 45.0, -90.0, 45.0, 0.0, 0.0],
        NOISE,
    );
    assert_eq!(sim.status("script"), "finished");
    assert_eq!(sim.status("wait_timeouts"), "0");
}

#[test]
fn wait_screen_times_out_and_goes_on() {
    let sim = Sim::start(
        "waittimeout",
        Some("0 wait-screen \"NEVER\" 0.4\n0 key 2 0.3\n"),
    );
    let mut host = sim.open_port();
    host.poll_for(Duration::from_millis(900), Duration::from_millis(10));
    let first = host
        .rx
        .iter()
        .find(|r| r.2.key_held(2))
        .map(|r| r.0)
        .expect("script did not go on after the timeout");
    assert!((0.3..0.6).contains(&first), "key 2 at {first}");
    assert_eq!(sim.status("wait_timeouts"), "1");
}

#[test]
fn garbage_and_truncate_are_seen_by_the_host() {
    let sim = Sim::start("faults", None);
    let mut host = sim.open_port();
    host.poll_for(Duration::from_millis(100), Duration::from_millis(5));
    assert_eq!(host.dec.stats().bytes_skipped, 0);

    assert_eq!(sim.control("garbage 100"), "ok");
    host.poll_for(Duration::from_millis(100), Duration::from_millis(5));
    let s = host.dec.stats();
    assert!(s.bytes_skipped >= 100, "{s:?}");

    let got_before = host.rx.len();
    let sent_before = host.seq;
    assert_eq!(sim.control("truncate 3"), "ok");
    host.poll_for(Duration::from_millis(150), Duration::from_millis(5));
    let sent = host.seq.wrapping_sub(sent_before) as usize;
    let got = host.rx.len() - got_before;
    assert_eq!(got, sent - 3, "sent {sent} polls, got {got} samples");
    let s2 = host.dec.stats();
    assert_eq!(s2.crc_errors - s.crc_errors, 3, "{s2:?}");
    // The frame after each cut one still arrives: the seqs skip exactly 3.
    let seqs: Vec<u16> = host.rx[got_before..].iter().map(|r| r.1).collect();
    let missing = (sent_before..host.seq)
        .filter(|q| !seqs.contains(q))
        .count();
    assert_eq!(missing, 3);

    assert_eq!(sim.status("replies_truncated"), "3");
    assert_eq!(sim.status("garbage_bytes_sent"), "100");
    assert_eq!(sim.status("bad_frames"), "0");
    assert_eq!(sim.status("polls"), host.seq.to_string());
    assert!(sim.control("explode").starts_with("error: "));
}

#[test]
fn stall_silences_the_master() {
    let sim = Sim::start("stall", None);
    let mut host = sim.open_port();
    host.poll_for(Duration::from_millis(50), Duration::from_millis(5));
    assert_eq!(sim.control("stall 300"), "ok");
    let t = Instant::now();
    host.poll();
    host.settle(); // waits up to 1 s for the answer
    let waited = t.elapsed();
    assert!(
        waited >= Duration::from_millis(250) && waited < Duration::from_millis(1200),
        "{waited:?}"
    );
    assert_eq!(host.rx.last().unwrap().1, host.seq.wrapping_sub(1));
}

#[test]
fn control_drives_the_master() {
    let sim = Sim::start("drive", None);
    let mut host = sim.open_port();
    let pose = [10.0, 50.0, -80.0, 40.0, 5.0, -5.0];
    assert_eq!(sim.control("joints 10 50 -80 40 5 -5"), "ok");
    assert_eq!(sim.control("key 4 0.5"), "ok");
    assert_eq!(sim.control("key 11"), "ok");
    assert_eq!(sim.control("freeze on"), "ok");
    assert_eq!(sim.control("squeeze open"), "ok");
    let s = host.sample();
    assert_near_counts(&s, pose, NOISE);
    assert_eq!(s.keys, 1 << 4 | 1 << 11);
    assert!(s.freeze);
    assert_eq!(s.squeeze, SQUEEZE_OPEN);

    std::thread::sleep(Duration::from_millis(550));
    assert_eq!(sim.control("freeze off"), "ok");
    assert_eq!(sim.control("squeeze close"), "ok");
    let s = host.sample();
    assert_eq!((s.keys, s.freeze, s.squeeze), (0, false, SQUEEZE_CLOSED));

    let err = sim.control("joints 0 145 -90 45 0 0");
    assert!(err.starts_with("error: ") && err.contains("J2"), "{err}");
    assert_near_counts(&host.sample(), pose, NOISE);
    assert!(sim.control("key 12").starts_with("error: "));
    assert_eq!(sim.status("keys"), "0x0000");
    assert_eq!(sim.status("squeeze"), "-100");
}

#[test]
fn script_errors_name_line_and_expectation() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = test_dir("badscript");
    let script = dir.join("bad.txt");
    std::fs::write(&script, "# fine\n0 joints 0 45 -90 45 0 0\n1 move 2 0 45\n").unwrap();
    let link = dir.join("minimaster");
    let out = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"))
        .args(["minimaster", "--config", CONFIG, "--link"])
        .arg(&link)
        .arg("--script")
        .arg(&script)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(out.stdout.is_empty(), "READY printed for a bad script");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt:3: expected `T move DURATION J1 J2 J3 J4 J5 J6`"),
        "{err}"
    );
    assert!(err.contains("got 2 angles"), "{err}");
    assert!(
        link.symlink_metadata().is_err(),
        "link created for a bad script"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_removes_link_and_exits_cleanly() {
    let mut sim = Sim::start("sigterm", Some("0 key 1 5\n"));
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
