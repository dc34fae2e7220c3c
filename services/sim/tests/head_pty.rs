//! End-to-end tests of `hmctr-sim head` with the real `hmctr-ptu` and `hmctr-lrf` drivers:
//! one process behind two real ptys, the laser riding on the pan/tilt unit
//! (config/sim-head.toml: the mock-up scene, the seed's −2.0° LRF tilt offset). Timing bounds
//! are generous: this VM stalls for 100+ ms under load.

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_head_frames::HeadGeometry;
use hmctr_lrf::{Format, Lrf, Output, OutputMode, Range, Settings, DEFAULT_BAUD, INCH};
use hmctr_ptu::Ptu;
use nalgebra::Point3;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim-head.toml");
const REPLY: Duration = Duration::from_millis(500);
const SAMPLE: Duration = Duration::from_secs(2);
/// §4.1.3: 0.1 in accuracy.
const ACCURACY: f64 = 0.1 * INCH;

static SERIAL: Mutex<()> = Mutex::new(());

struct Lab {
    _serial: MutexGuard<'static, ()>,
    dir: PathBuf,
}

impl Lab {
    fn new(name: &str) -> Lab {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let dir = std::env::temp_dir().join(format!("hmctr-head-it-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Lab {
            _serial: serial,
            dir,
        }
    }

    fn ptu_link(&self) -> PathBuf {
        self.dir.join("ptu")
    }

    fn lrf_link(&self) -> PathBuf {
        self.dir.join("lrf")
    }

    fn start(&self) -> Sim {
        let control = self.dir.join("control.sock");
        let mut child = Command::new(env!("CARGO_BIN_EXE_hmctr-sim"))
            .args(["head", "--config", CONFIG, "--ptu-link"])
            .arg(self.ptu_link())
            .arg("--lrf-link")
            .arg(self.lrf_link())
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
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(words.len(), 3, "{line:?}");
        assert_eq!(words[0], "HEAD_SIM_READY");
        assert_eq!(
            std::fs::read_link(self.ptu_link()).unwrap(),
            PathBuf::from(words[1])
        );
        assert_eq!(
            std::fs::read_link(self.lrf_link()).unwrap(),
            PathBuf::from(words[2])
        );
        Sim {
            child,
            dir: self.dir.clone(),
            control,
        }
    }

    fn ptu(&self) -> Ptu {
        Ptu::open(&self.ptu_link(), 9600, REPLY).unwrap()
    }

    fn lrf(&self) -> Lrf {
        let settings = Settings {
            sample_interval: Duration::from_millis(20),
            output: OutputMode::new(Output::Millimetres, Format::Ascii),
            ..Settings::default()
        };
        Lrf::open(self.lrf_link(), DEFAULT_BAUD, settings).unwrap()
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

struct Sim {
    child: Child,
    dir: PathBuf,
    control: PathBuf,
}

impl Sim {
    fn control(&self, cmd: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self
            .dir
            .join(format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
        sock.send_to(cmd.as_bytes(), &self.control).unwrap();
        let mut buf = [0u8; 2048];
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

    fn number(&self, key: &str) -> f64 {
        self.status(key).parse().unwrap()
    }

    fn spot(&self) -> Point3<f64> {
        let v: Vec<f64> = self
            .status("spot_mm")
            .split(',')
            .map(|x| x.parse::<f64>().unwrap() * 1e-3)
            .collect();
        Point3::new(v[0], v[1], v[2])
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn mean_range(lrf: &mut Lrf, n: usize) -> f64 {
    // The first sample may have been measured before the unit settled.
    lrf.read_range(SAMPLE).unwrap();
    let v: Vec<f64> = (0..n)
        .map(|_| match lrf.read_range(SAMPLE).unwrap() {
            Range::Distance(d) => d,
            Range::NoReturn => panic!("no return"),
        })
        .collect();
    v.iter().sum::<f64>() / n as f64
}

fn point(ptu: &mut Ptu, pan_deg: f64, tilt_deg: f64) {
    ptu.set_pan_tilt(pan_deg.to_radians(), tilt_deg.to_radians())
        .unwrap();
    ptu.await_motion(Duration::from_secs(20)).unwrap();
}

fn true_geometry() -> HeadGeometry {
    hmctr_sim::head::HeadConfig::load(std::path::Path::new(CONFIG))
        .unwrap()
        .true_geometry()
}

#[test]
fn the_lrf_reads_where_the_unit_points_it_through_the_true_frames() {
    let lab = Lab::new("follow");
    let sim = lab.start();
    let (mut ptu, mut lrf) = (lab.ptu(), lab.lrf());
    let truth = true_geometry();
    // The grid panel, then the floor, then the back wall: each reading is the true beam's.
    for (pan, tilt, surface) in [
        (-40.0, -10.0, "grid-panel"),
        (60.0, -45.0, "floor"),
        (-20.0, 20.0, "back-wall"),
    ] {
        point(&mut ptu, pan, tilt);
        assert!((sim.number("pan_deg") - pan).abs() < 0.02);
        assert!((sim.number("tilt_deg") - tilt).abs() < 0.02);
        assert_eq!(sim.status("surface"), surface);
        let true_mm = sim.number("true_mm") * 1e-3;
        let d = mean_range(&mut lrf, 20);
        assert!(
            (d - true_mm).abs() < ACCURACY,
            "{surface}: read {d} m, true {true_mm} m"
        );
        // The true spot is the true geometry's spot at the unit's angles and that distance.
        let (p, t) = ptu.position().unwrap();
        let expect = truth.spot(p, t, true_mm);
        assert!(
            (sim.spot() - expect).norm() < 2e-3,
            "{surface}: {} vs {expect}",
            sim.spot()
        );
    }
    assert_eq!(lrf.stats().garbled, 0);
    assert_eq!(ptu.stats().garbled_lines, 0);
}

#[test]
fn faults_hit_one_device_and_leave_the_other_alone() {
    let lab = Lab::new("faults");
    let sim = lab.start();
    let (mut ptu, mut lrf) = (lab.ptu(), lab.lrf());
    point(&mut ptu, -40.0, -10.0);
    mean_range(&mut lrf, 3);
    // Garbage on the LRF line: counted by the LRF driver only.
    assert_eq!(sim.control("garbage lrf 200"), "ok");
    let t0 = Instant::now();
    while lrf.stats().garbled == 0 && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(50));
        lrf.poll().unwrap();
    }
    assert!(lrf.stats().garbled > 0, "{:?}", lrf.stats());
    ptu.position().unwrap();
    assert_eq!(ptu.stats().garbled_lines, 0);
    // Garbage on the PTU line: the PTU driver skips it, the next command works.
    assert_eq!(sim.control("garbage ptu 50"), "ok");
    point(&mut ptu, -35.0, -8.0);
    ptu.position().unwrap();
    assert!(ptu.stats().garbage_bytes > 0, "{:?}", ptu.stats());
    // A stalled PTU times out while the LRF keeps sampling.
    assert_eq!(sim.control("stall ptu 1500"), "ok");
    assert!(ptu.position().is_err());
    mean_range(&mut lrf, 10);
    std::thread::sleep(Duration::from_millis(1600));
    ptu.position().unwrap();
    // And a stalled LRF is silent while the PTU answers.
    assert_eq!(sim.control("stall lrf 1500"), "ok");
    std::thread::sleep(Duration::from_millis(100));
    let _ = lrf.read_range(Duration::from_millis(50));
    assert!(lrf.read_range(Duration::from_millis(600)).is_err());
    ptu.position().unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    mean_range(&mut lrf, 3);
    assert!(sim.control("stall cam 10").starts_with("error: "));
}

#[test]
fn an_unplugged_device_is_gone_and_comes_back_where_it_was() {
    let lab = Lab::new("unplug");
    let sim = lab.start();
    let (mut ptu, mut lrf) = (lab.ptu(), lab.lrf());
    point(&mut ptu, -40.0, -10.0);
    let before = mean_range(&mut lrf, 5);

    assert_eq!(sim.control("unplug lrf"), "ok");
    assert_eq!(sim.status("lrf"), "unplugged");
    assert!(std::fs::symlink_metadata(lab.lrf_link()).is_err());
    let t0 = Instant::now();
    let e = loop {
        match lrf.read_range(Duration::from_millis(300)) {
            Err(e) => break e,
            Ok(_) => assert!(t0.elapsed() < Duration::from_secs(3), "still reading"),
        }
    };
    assert!(matches!(e, hmctr_lrf::Error::Gone(_)), "{e}");
    // The PTU is another cable: it still answers.
    ptu.position().unwrap();
    assert_eq!(sim.control("plug lrf"), "ok");
    let t0 = Instant::now();
    let after = loop {
        match lrf.read_range(Duration::from_millis(500)) {
            Ok(Range::Distance(_)) => break mean_range(&mut lrf, 5),
            _ => assert!(
                t0.elapsed() < Duration::from_secs(5),
                "LRF did not come back"
            ),
        }
    };
    assert!((after - before).abs() < ACCURACY, "{before} vs {after}");

    assert_eq!(sim.control("unplug ptu"), "ok");
    assert!(matches!(ptu.position(), Err(hmctr_ptu::Error::Gone(_))));
    // The unit keeps its place while its cable is out.
    assert!((sim.number("pan_deg") + 40.0).abs() < 0.02);
    assert_eq!(sim.control("plug ptu"), "ok");
    let (pan, tilt) = ptu.position().unwrap();
    assert!((pan.to_degrees() + 40.0).abs() < 0.02 && (tilt.to_degrees() + 10.0).abs() < 0.02);
    assert_eq!(ptu.stats().connects, 2);
}
