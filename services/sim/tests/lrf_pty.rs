//! End-to-end tests of `hmctr-sim lrf` with the real `hmctr-lrf` driver: the real binary
//! behind a real pty, its beam cast into the mock-up scene (config/sim-lrf.toml: the grid
//! panel, 2.4 m ahead). Timing bounds are generous (a loaded VM stalls for 100+ ms) and the
//! accuracy checks are statistics over many samples.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_lrf::{
    Error, Format, Lrf, Output, OutputMode, Range, Sample, Settings, DEFAULT_BAUD, INCH,
};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim-lrf.toml");
/// §4.1.3: 0.1 in accuracy, 0.02 in repeatability.
const ACCURACY: f64 = 0.1 * INCH;
const REPEATABILITY: f64 = 0.02 * INCH;
/// Generous bound for one sample at 50 samples/s on a slow machine.
const SAMPLE_TIMEOUT: Duration = Duration::from_secs(2);

/// Run the tests one at a time so they do not starve each other on a small machine.
static SERIAL: Mutex<()> = Mutex::new(());

/// A test's directory (link, control socket); removed on drop.
struct Lab {
    _serial: MutexGuard<'static, ()>,
    dir: PathBuf,
}

impl Lab {
    fn new(name: &str) -> Lab {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let dir = std::env::temp_dir().join(format!("hmctr-lrf-it-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Lab {
            _serial: serial,
            dir,
        }
    }

    fn link(&self) -> PathBuf {
        self.dir.join("lrf")
    }

    /// Start the simulator at this lab's link and control socket.
    fn start(&self) -> Sim {
        let control = self.dir.join("control.sock");
        let mut child = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"))
            .args(["lrf", "--config", CONFIG, "--link"])
            .arg(self.link())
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
        let slave: PathBuf = line
            .trim_end()
            .strip_prefix("LRF_SIM_READY ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .into();
        assert_eq!(std::fs::read_link(self.link()).unwrap(), slave);
        Sim {
            child,
            dir: self.dir.clone(),
            control,
        }
    }

    /// The driver on this lab's link, at 50 samples/s.
    fn driver(&self, output: OutputMode) -> Lrf {
        let settings = Settings {
            sample_interval: Duration::from_millis(20),
            output,
            ..Settings::default()
        };
        Lrf::open(self.link(), DEFAULT_BAUD, settings).unwrap()
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A running simulator; killed on drop.
struct Sim {
    child: Child,
    dir: PathBuf,
    control: PathBuf,
}

impl Sim {
    /// Send a control command and wait for the reply.
    fn control(&self, cmd: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self
            .dir
            .join(format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
        sock.send_to(cmd.as_bytes(), &self.control).unwrap();
        let mut buf = [0u8; 1024];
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

    /// Where the beam truly lands, m.
    fn true_distance(&self) -> f64 {
        self.status("true_mm").parse::<f64>().unwrap() * 1e-3
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.kill();
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn distances(lrf: &mut Lrf, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| match lrf.read_range(SAMPLE_TIMEOUT).unwrap() {
            Range::Distance(d) => d,
            Range::NoReturn => panic!("no return"),
        })
        .collect()
}

/// Samples counted by the driver while it polls for `dur`.
fn samples_during(lrf: &mut Lrf, dur: Duration) -> u64 {
    lrf.poll().unwrap();
    let before = lrf.stats().samples;
    let t0 = Instant::now();
    while t0.elapsed() < dur {
        std::thread::sleep(Duration::from_millis(20));
        lrf.poll().unwrap();
    }
    lrf.stats().samples - before
}

#[test]
fn reads_the_grid_panel_within_the_seed_accuracy() {
    let lab = Lab::new("accuracy");
    let sim = lab.start();
    let truth = sim.true_distance();
    assert!((truth - 2.4).abs() < 1e-6, "beam lands at {truth} m");
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    let v = distances(&mut lrf, 100);
    let (mean, std) = mean_std(&v);
    // Bias within the 0.1 in accuracy (standard error of the mean: 0.002 in).
    assert!((mean - truth).abs() < ACCURACY, "mean {mean} vs {truth}");
    // Repeatability 0.02 in (plus 0.01 in quantisation); its sampling error here is ~7 %.
    assert!(
        std > 0.6 * REPEATABILITY && std < 1.5 * REPEATABILITY,
        "σ {} in",
        std / INCH
    );
    assert!(v
        .iter()
        .all(|d| (d - truth).abs() < ACCURACY + 6.0 * REPEATABILITY));
    let s = lrf.stats();
    assert_eq!((s.garbled, s.opened), (0, 1), "{s:?}");
    // latest() is the newest of them.
    let latest = lrf.latest().unwrap();
    assert!(matches!(
        latest.sample,
        Sample::Calibrated(Range::Distance(_))
    ));
    assert!(latest.at.elapsed() < Duration::from_secs(5));
    assert!(lrf.version(SAMPLE_TIMEOUT).unwrap().contains("sim"));
}

#[test]
fn sample_interval_sets_the_rate_and_bad_values_are_refused() {
    let lab = Lab::new("rate");
    let sim = lab.start();
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    assert_eq!(sim.status("interval_us"), "20000");
    let fast = samples_during(&mut lrf, Duration::from_secs(2));
    lrf.set_sample_interval(Duration::from_millis(100)).unwrap();
    let slow = samples_during(&mut lrf, Duration::from_secs(2));
    assert_eq!(sim.status("interval_us"), "100000");
    // 100 and 20 nominally; a loaded machine loses some, never gains.
    assert!((50..=110).contains(&fast), "{fast} samples in 2 s at 50/s");
    assert!((8..=25).contains(&slow), "{slow} samples in 2 s at 10/s");
    assert!(fast > 3 * slow, "{fast} vs {slow}");
    // Refused by the driver: nothing reaches the sensor.
    let commands = sim.status("commands");
    let e = lrf
        .set_sample_interval(Duration::from_micros(10))
        .unwrap_err();
    assert!(matches!(e, Error::Refused(_)), "{e}");
    assert!(matches!(lrf.set_max_range(-1.0), Err(Error::Refused(_))));
    assert_eq!(sim.status("commands"), commands);
    assert_eq!(lrf.settings().sample_interval, Duration::from_millis(100));
}

#[test]
fn every_output_mode_gives_the_same_distance() {
    let lab = Lab::new("modes");
    let sim = lab.start();
    let truth = sim.true_distance();
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    let max_range = lrf.settings().max_range;
    for mode in OutputMode::all() {
        lrf.set_output(mode).unwrap();
        let name = match (mode.format, mode.output) {
            (Format::Ascii, Output::Inches) => "ascii-inches",
            (Format::Ascii, Output::Millimetres) => "ascii-mm",
            (Format::Ascii, Output::Uncalibrated) => "ascii-uncalibrated",
            (Format::Binary, Output::Inches) => "binary-inches",
            (Format::Binary, Output::Millimetres) => "binary-mm",
            (Format::Binary, Output::Uncalibrated) => "binary-uncalibrated",
        };
        let mut v = Vec::new();
        for _ in 0..30 {
            let r = lrf.read_sample(SAMPLE_TIMEOUT).unwrap();
            let d = match r.sample {
                Sample::Calibrated(range) => range.distance().unwrap(),
                Sample::Uncalibrated(raw) => {
                    assert!(raw.amplitude > 0, "{raw:?}");
                    raw.distance(max_range).unwrap()
                }
            };
            v.push(d);
        }
        assert_eq!(sim.status("output"), name);
        let (mean, std) = mean_std(&v);
        assert!(
            (mean - truth).abs() < ACCURACY,
            "{name}: mean {mean} vs {truth}"
        );
        assert!(std < 2.0 * REPEATABILITY, "{name}: σ {} in", std / INCH);
        if mode.output == Output::Uncalibrated {
            assert!(matches!(
                lrf.read_range(SAMPLE_TIMEOUT),
                Err(Error::Refused(_))
            ));
        }
    }
    let s = lrf.stats();
    // Samples of the previous mode may still arrive after a switch: stale, not garbled.
    assert_eq!(s.garbled, 0, "{s:?}");
    assert_eq!(sim.status("bad_commands"), "0");
}

#[test]
fn no_return_beyond_the_maximum_range_and_into_empty_space() {
    let lab = Lab::new("noreturn");
    let sim = lab.start();
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    assert!(matches!(
        lrf.read_range(SAMPLE_TIMEOUT),
        Ok(Range::Distance(_))
    ));
    // 2 m = 78.74 in → F79: the panel at 2.4 m is beyond it.
    lrf.set_max_range(2.0).unwrap();
    let r: Vec<Range> = (0..10)
        .map(|_| lrf.read_range(SAMPLE_TIMEOUT).unwrap())
        .collect();
    assert!(r.iter().all(|r| *r == Range::NoReturn), "{r:?}");
    assert_eq!(sim.status("max_range_in"), "79");
    // Uncalibrated: no return is zero counts and amplitude.
    lrf.set_output(OutputMode::new(Output::Uncalibrated, Format::Binary))
        .unwrap();
    let raw = match lrf.read_sample(SAMPLE_TIMEOUT).unwrap().sample {
        Sample::Uncalibrated(raw) => raw,
        other => panic!("{other:?}"),
    };
    assert_eq!((raw.counts, raw.amplitude, raw.distance(2.0)), (0, 0, None));
    lrf.set_output(OutputMode::DEFAULT).unwrap();
    lrf.set_max_range(5.0).unwrap();
    let d = distances(&mut lrf, 10);
    assert!(d.iter().all(|d| (d - 2.4).abs() < 2.0 * ACCURACY), "{d:?}");
    // Straight up: nothing in the scene.
    assert_eq!(sim.control("aim 0 0 1300 0 0 1"), "ok");
    assert_eq!(sim.status("true_mm"), "none");
    let r: Vec<Range> = (0..10)
        .map(|_| lrf.read_range(SAMPLE_TIMEOUT).unwrap())
        .collect();
    assert!(r[2..].iter().all(|r| *r == Range::NoReturn), "{r:?}");
    // Down at the table top (z = 800 mm), 500 mm below.
    assert_eq!(sim.control("aim 1500 0 1300 0 0 -1"), "ok");
    let d = distances(&mut lrf, 10);
    assert!(
        d[2..].iter().all(|d| (d - 0.5).abs() < 2.0 * ACCURACY),
        "{d:?}"
    );
    assert!(sim.control("aim 1 2 3").starts_with("error: "));
    assert_eq!(lrf.stats().garbled, 0);
}

#[test]
fn garbage_on_the_line_is_counted_and_later_samples_are_fine() {
    let lab = Lab::new("garbage");
    let sim = lab.start();
    let truth = sim.true_distance();
    for mode in [
        OutputMode::DEFAULT,
        OutputMode::new(Output::Inches, Format::Binary),
    ] {
        let mut lrf = lab.driver(mode);
        distances(&mut lrf, 5);
        let before = lrf.stats();
        assert_eq!(before.garbled, 0, "{before:?}");
        assert_eq!(sim.control("garbage 300"), "ok");
        // The garbage goes out before the next sample; let it pass.
        let t0 = Instant::now();
        while lrf.stats().garbled == before.garbled && t0.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(50));
            lrf.poll().unwrap();
        }
        std::thread::sleep(Duration::from_millis(200));
        lrf.poll().unwrap();
        let after = lrf.stats();
        assert!(after.garbled > before.garbled, "{mode:?}: {after:?}");
        let d = distances(&mut lrf, 20);
        assert!(
            d.iter()
                .all(|d| (d - truth).abs() < ACCURACY + 6.0 * REPEATABILITY),
            "{mode:?}: {d:?}"
        );
    }
    assert_eq!(sim.status("garbage_bytes_sent"), "600");
}

#[test]
fn host_junk_is_counted_by_the_sensor_and_commands_still_work() {
    let lab = Lab::new("hostjunk");
    let sim = lab.start();
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    distances(&mut lrf, 2);
    // Another writer on the same port sends junk.
    let mut port = std::fs::OpenOptions::new()
        .write(true)
        .open(lab.link())
        .unwrap();
    port.write_all(b"qq\x00\xff").unwrap();
    let t0 = Instant::now();
    while sim.status("bad_commands") != "4" && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(sim.status("bad_commands"), "4");
    lrf.set_output(OutputMode::new(Output::Millimetres, Format::Ascii))
        .unwrap();
    lrf.read_range(SAMPLE_TIMEOUT).unwrap();
    assert_eq!(sim.status("output"), "ascii-mm");
}

#[test]
fn stall_is_a_timeout_then_samples_resume() {
    let lab = Lab::new("stall");
    let sim = lab.start();
    let mut lrf = lab.driver(OutputMode::DEFAULT);
    distances(&mut lrf, 3);
    assert_eq!(sim.control("stall 1500"), "ok");
    let t0 = Instant::now();
    // Samples measured before the stall may still be in flight; then silence.
    let mut timed_out = false;
    while t0.elapsed() < Duration::from_millis(1000) {
        match lrf.read_range(Duration::from_millis(300)) {
            Ok(_) => continue,
            Err(Error::Timeout(_)) => {
                timed_out = true;
                break;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert!(timed_out, "no timeout during a stall");
    assert!(t0.elapsed() < Duration::from_secs(3));
    let d = distances(&mut lrf, 5);
    assert!(
        t0.elapsed() >= Duration::from_millis(1400),
        "{:?}",
        t0.elapsed()
    );
    assert!(d.iter().all(|d| (d - 2.4).abs() < 2.0 * ACCURACY));
    assert_ne!(sim.status("bytes_dropped"), "0");
}

#[test]
fn a_killed_sim_is_gone_at_once_and_its_restart_is_picked_up() {
    let lab = Lab::new("restart");
    let mut sim = lab.start();
    let binary_raw = OutputMode::new(Output::Uncalibrated, Format::Binary);
    let mut lrf = lab.driver(binary_raw);
    lrf.set_reconnect_interval(Duration::from_millis(100));
    lrf.read_sample(SAMPLE_TIMEOUT).unwrap();

    sim.kill();
    let t0 = Instant::now();
    let e = lrf.read_sample(Duration::from_secs(5)).unwrap_err();
    let noticed = t0.elapsed();
    assert!(matches!(e, Error::Gone(_) | Error::Timeout(_)), "{e}");
    assert!(
        noticed < Duration::from_secs(2),
        "noticed after {noticed:?}"
    );
    // While the device is away, every call returns promptly.
    for _ in 0..5 {
        let t = Instant::now();
        assert!(lrf.read_range(Duration::from_secs(5)).is_err());
        assert!(t.elapsed() < Duration::from_secs(2));
        std::thread::sleep(Duration::from_millis(50));
    }

    // Back at the same link (with its factory settings).
    let sim = lab.start();
    let t0 = Instant::now();
    let reading = loop {
        match lrf.read_sample(Duration::from_millis(500)) {
            Ok(r) => break r,
            Err(Error::Gone(_) | Error::Timeout(_)) => {
                assert!(t0.elapsed() < Duration::from_secs(15), "not reconnected");
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("{e}"),
        }
    };
    // The driver sent its settings again: binary uncalibrated, 50 samples/s.
    let Sample::Uncalibrated(raw) = reading.sample else {
        panic!("{reading:?}")
    };
    let d = raw.distance(lrf.settings().max_range).unwrap();
    assert!((d - 2.4).abs() < 2.0 * ACCURACY, "{d}");
    assert_eq!(sim.status("output"), "binary-uncalibrated");
    assert_eq!(sim.status("interval_us"), "20000");
    let s = lrf.stats();
    assert_eq!((s.opened, s.garbled), (2, 0), "{s:?}");
}

#[test]
fn sigterm_removes_the_link_and_exits_cleanly() {
    let lab = Lab::new("sigterm");
    let sim = lab.start();
    let pid = nix::unistd::Pid::from_raw(sim.child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let t0 = Instant::now();
    let mut sim = sim;
    let status = loop {
        if let Some(s) = sim.child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(3), "sim did not exit");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "{status:?}");
    assert!(!Path::new(&lab.link()).exists());
}
