//! The sensor head across real processes: `hmctr-sim head` (PTU and LRF behind two ptys, the
//! laser riding on the unit through the true geometry of config/sim-head.toml) and
//! `hmctr-sensor-head` with its real drivers, reached over iceoryx2 like any client.
//!
//! Build first (same target dir): `cargo build --bins -p hmctr-sim -p hmctr-sensor-head
//! -p hmctl`. One lab at a time (the VM has two cores); every wait is bounded and generous.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hmctr_head_frames::{Calibration, HeadGeometry};
use hmctr_ipc::{Ipc, ServiceClient, TopicSubscriber};
use hmctr_system_tests::{bin_path, config_dir, eventually, unique_instance, LabMember, Proc};
use nalgebra::Point3;
use shared_types::{
    monotonic_ns, HeadControlKind, ModelPartKind, SensorHeadControl, SensorHeadReply,
    SensorHeadRequest, SensorHeadState, StereoFrame, Text, TextAssembly,
};

static SERIAL: Mutex<()> = Mutex::new(());

const REQUEST: Duration = Duration::from_secs(60);
const CALIBRATE: Duration = Duration::from_secs(900);

fn truth() -> HeadGeometry {
    hmctr_sim::head::HeadConfig::load(&config_dir().join("sim-head.toml"))
        .unwrap()
        .true_geometry()
}

/// The simulated head's truth as a calibration file: a service that loads it sees the
/// world as the simulator makes it.
fn true_calibration() -> Calibration {
    let t = truth();
    Calibration {
        lrf_pan_offset: t.errors.lrf_pan_offset,
        lrf_tilt_offset: t.errors.lrf_tilt_offset,
        mount: t.mount,
        fit: None,
    }
}

/// A config file of config/ as a table, for a test to change a few keys of.
fn shipped_config(name: &str) -> toml::Table {
    let text = std::fs::read_to_string(config_dir().join(name)).unwrap();
    toml::from_str(&text).unwrap()
}

/// The pan/tilt speed of the test lab's head, deg/s: five times the PTU-46-70's 60, so the
/// calibration's 66 pointings and the modelling sweeps take seconds, not a minute. Nothing
/// under test depends on the speed: the driver queries the unit's bounds and every wait is
/// for the unit's own "arrived".
const FAST_PTU_DEG_S: f64 = 300.0;

/// `sim-head.toml` for a test lab in `dir`: the shipped head on `scene`, its PTU faster
/// (speed, acceleration, reset) so tests do not wait on a slow motor.
fn write_fast_sim_config(dir: &Path, scene: &Path) -> PathBuf {
    let c = config_dir();
    let mut ptu = shipped_config("sim-ptu.toml");
    ptu.insert("reset_time_ms".into(), 300.into());
    for axis in ["pan", "tilt"] {
        let a = ptu[axis].as_table_mut().unwrap();
        a.insert("max_speed_deg_s".into(), FAST_PTU_DEG_S.into());
        a.insert("speed_deg_s".into(), FAST_PTU_DEG_S.into());
        a.insert("accel_deg_s2".into(), (10.0 * FAST_PTU_DEG_S).into());
    }
    std::fs::write(dir.join("sim-ptu.toml"), toml::to_string(&ptu).unwrap()).unwrap();
    let mut head = shipped_config("sim-head.toml");
    let path = |p: PathBuf| toml::Value::from(p.display().to_string());
    head.insert("ptu".into(), path(dir.join("sim-ptu.toml")));
    head.insert("lrf".into(), path(c.join("sim-lrf.toml")));
    head.insert("geometry".into(), path(c.join("sensor-head.toml")));
    head.insert("scene".into(), path(scene.to_path_buf()));
    let file = dir.join("sim-head.toml");
    std::fs::write(&file, toml::to_string(&head).unwrap()).unwrap();
    file
}

/// A head simulator, the service and a client, in their own instance and directory.
struct HeadLab {
    _serial: MutexGuard<'static, ()>,
    instance: String,
    dir: PathBuf,
    sim_config: PathBuf,
    scene: PathBuf,
    sim: Option<Proc>,
    service: Option<Proc>,
    ipc: Ipc,
    client: ServiceClient<SensorHeadControl>,
    state: TopicSubscriber<SensorHeadState>,
    /// Last: the instance's files go after its processes and nodes.
    _files: hmctr_ipc::InstanceFiles,
}

impl HeadLab {
    /// A lab on the mock-up; `calibration` is put in the service's state directory before it
    /// starts.
    fn start(tag: &str, calibration: Option<Calibration>) -> HeadLab {
        Self::start_with(tag, calibration, None, true)
    }

    /// `scene` (a scene file's text) replaces the mock-up for both the simulator and the
    /// service; without
    /// `service`, only the simulator runs (a test drives the devices itself).
    fn start_with(
        tag: &str,
        calibration: Option<Calibration>,
        scene: Option<String>,
        service: bool,
    ) -> HeadLab {
        let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let instance = unique_instance(tag);
        let dir = std::env::temp_dir().join(format!("hmctr-test-{instance}"));
        std::fs::create_dir_all(dir.join("state")).unwrap();
        if let Some(c) = calibration {
            c.save(dir.join("state/calibration.toml")).unwrap();
        }
        let scene = match scene {
            Some(text) => {
                std::fs::write(dir.join("scene.toml"), text).unwrap();
                dir.join("scene.toml")
            }
            None => config_dir().join("scene/mockup.toml"),
        };
        let sim_config = write_fast_sim_config(&dir, &scene);
        let ipc = Ipc::open_instance("sensor_head_test", &instance).unwrap();
        let client = ipc.client::<SensorHeadControl>().unwrap();
        let state = ipc.subscriber::<SensorHeadState>().unwrap();
        let mut lab = HeadLab {
            _serial: serial,
            _files: hmctr_ipc::InstanceFiles::new(&instance),
            instance,
            dir,
            sim_config,
            scene,
            sim: None,
            service: None,
            ipc,
            client,
            state,
        };
        lab.start_sim();
        if service {
            lab.write_service_config();
            lab.start_service();
            lab.wait_state("both devices healthy", Duration::from_secs(30), |s| {
                s.ptu_healthy == 1 && s.lrf_healthy == 1
            });
        }
        lab
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn start_sim(&mut self) {
        let mut cmd = LabMember::new("hmctr-sim head", &self.dir, 1.0)
            .set("--config", &self.sim_config)
            .command(&self.instance, &self.path("sim.log"));
        cmd.env("HMCTR_LOG", "warn");
        let mut sim = Proc::spawn("hmctr-sim head", cmd);
        sim.wait_line("HEAD_SIM_READY", Duration::from_secs(20));
        self.sim = Some(sim);
    }

    /// The shipped service config with this lab's devices, state directory, scene and speed.
    fn write_service_config(&self) {
        let c = config_dir();
        let mut cfg = shipped_config("sensor-head-service.toml");
        let path = |p: PathBuf| toml::Value::from(p.display().to_string());
        cfg.insert("state_dir".into(), path(self.path("state")));
        cfg.insert("geometry".into(), path(c.join("sensor-head.toml")));
        cfg.insert("scene".into(), path(self.scene.clone()));
        let ptu = cfg["ptu"].as_table_mut().unwrap();
        ptu.insert("device".into(), path(self.path("ptu.tty")));
        ptu.insert("speed_deg_s".into(), FAST_PTU_DEG_S.into());
        let lrf = cfg["lrf"].as_table_mut().unwrap();
        lrf.insert("device".into(), path(self.path("lrf.tty")));
        let text = toml::to_string(&cfg).unwrap();
        std::fs::write(self.path("service.toml"), text).unwrap();
    }

    fn start_service(&mut self) {
        let mut cmd = LabMember::new("hmctr-sensor-head", &self.dir, 1.0)
            .set("--config", self.path("service.toml"))
            .set("--state-dir", self.path("state"))
            .command(&self.instance, &self.path("service.log"));
        cmd.env("HMCTR_LOG", "info");
        self.service = Some(Proc::spawn("hmctr-sensor-head", cmd));
    }

    fn service_log(&self) -> String {
        std::fs::read_to_string(self.path("service.log")).unwrap_or_default()
    }

    /// Sends a command to the head simulator's control socket; its reply.
    fn sim_control(&self, command: &str) -> String {
        static N: AtomicU32 = AtomicU32::new(0);
        let me = self.path(&format!("client-{}", N.fetch_add(1, Ordering::Relaxed)));
        let sock = UnixDatagram::bind(&me).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        sock.send_to(command.as_bytes(), self.path("head.ctl"))
            .unwrap_or_else(|e| panic!("sim control {command:?}: {e}"));
        let mut buf = [0u8; 2048];
        let n = sock.recv(&mut buf).expect("no reply from the head sim");
        let _ = std::fs::remove_file(&me);
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    fn sim_status(&self, key: &str) -> String {
        let reply = self.sim_control("status");
        reply
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&format!("{key}=")).map(str::to_owned))
            .unwrap_or_else(|| panic!("no {key} in {reply}"))
    }

    /// Where the simulator's true beam meets the scene.
    fn true_spot(&self) -> Point3<f64> {
        let v: Vec<f64> = self
            .sim_status("spot_mm")
            .split(',')
            .map(|x| x.parse::<f64>().unwrap() * 1e-3)
            .collect();
        Point3::new(v[0], v[1], v[2])
    }

    /// The reply with its whole body (the parts after the first fetched as a client must).
    fn ask(&mut self, r: SensorHeadRequest, timeout: Duration) -> Reply {
        let mut send = |r: SensorHeadRequest, timeout: Duration| {
            self.client
                .request(r, timeout)
                .unwrap_or_else(|e| panic!("{e}\nservice log:\n{}", self.service_log()))
        };
        let reply = send(r, timeout);
        let mut body = TextAssembly::start(&reply.body).unwrap();
        for k in 1..reply.body.count() {
            let part = send(
                SensorHeadRequest {
                    kind: HeadControlKind::ReplyPart as u8,
                    reply_id: reply.body.transfer_id,
                    reply_part: k,
                    ..Default::default()
                },
                REQUEST,
            );
            assert_eq!(part.accepted, 1, "part {k}: {}", part.message.as_str());
            body.push(&part.body).unwrap();
        }
        Reply {
            reply,
            body: body.into_text(),
        }
    }

    fn ask_kind(&mut self, kind: HeadControlKind) -> Reply {
        self.ask(
            SensorHeadRequest {
                kind: kind as u8,
                ..Default::default()
            },
            REQUEST,
        )
    }

    fn point(&mut self, pan_deg: f64, tilt_deg: f64) -> Reply {
        self.ask(
            SensorHeadRequest {
                kind: HeadControlKind::Point as u8,
                values: [pan_deg.to_radians(), tilt_deg.to_radians(), 0.0],
                ..Default::default()
            },
            REQUEST,
        )
    }

    /// The first state sample (published from now on) that satisfies `ok`.
    fn wait_state(
        &mut self,
        what: &str,
        timeout: Duration,
        ok: impl Fn(&SensorHeadState) -> bool,
    ) -> SensorHeadState {
        let deadline = Instant::now() + timeout;
        let since = monotonic_ns();
        loop {
            if let Some(l) = self.state.latest(monotonic_ns()) {
                if l.sample.stamp_ns >= since && ok(&l.sample) {
                    return l.sample;
                }
            }
            if Instant::now() > deadline {
                panic!(
                    "no state with {what} within {timeout:?}; last {:?}\nservice log:\n{}",
                    self.state.latest(monotonic_ns()).map(|l| l.sample),
                    self.service_log()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for HeadLab {
    fn drop(&mut self) {
        self.service = None;
        self.sim = None;
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn spot(s: &SensorHeadState) -> Point3<f64> {
    Point3::from(s.spot)
}

/// A reply with its whole body (`body` is that text, not the first part's).
struct Reply {
    reply: SensorHeadReply,
    body: String,
}

impl std::ops::Deref for Reply {
    type Target = SensorHeadReply;
    fn deref(&self) -> &SensorHeadReply {
        &self.reply
    }
}

fn text(r: &Reply) -> String {
    format!("{} {}", r.message.as_str(), r.body.as_str())
}

/// The frame chain end to end: the service's spot, from the PTU's angles and the LRF's
/// range through the (here: true) geometry, lands where the simulator's true beam meets the
/// scene; the nominal geometry misses it by the LRF's tilt offset.
#[test]
fn the_published_spot_is_the_simulators_true_spot() {
    let mut lab = HeadLab::start("headspot", Some(true_calibration()));
    for (pan, tilt) in [(-40.0, -10.0), (-35.0, -20.0), (50.0, -45.0), (-60.0, 15.0)] {
        let r = lab.point(pan, tilt);
        assert_eq!(r.accepted, 1, "{}", text(&r));
        // Readings measured after the unit settled.
        std::thread::sleep(Duration::from_millis(200));
        let truth = lab.true_spot();
        let mut misses = Vec::new();
        for _ in 0..10 {
            let s = lab.wait_state("a range", Duration::from_secs(5), |s| s.range_valid == 1);
            assert!(
                (s.pan.to_degrees() - pan).abs() < 0.02,
                "pan {}",
                s.pan.to_degrees()
            );
            assert!((s.tilt.to_degrees() - tilt).abs() < 0.02);
            misses.push((spot(&s) - truth).norm());
        }
        let mean = misses.iter().sum::<f64>() / misses.len() as f64;
        // The AccuRange's 0.04 in bias and 0.02 in noise, and its spot averaged over a
        // surface seen obliquely: a few mm.
        assert!(
            mean < 4e-3,
            "({pan}, {tilt}): spot {:.1} mm from the true spot",
            mean * 1e3
        );
        // The Range request's reading agrees.
        let r = lab.ask_kind(HeadControlKind::Range);
        assert_eq!(r.range_valid, 1, "{}", text(&r));
        assert!((Point3::from(r.spot) - truth).norm() < 6e-3);
    }
}

#[test]
fn point_aim_range_and_clear_refusals() {
    let mut lab = HeadLab::start("headpoint", None);
    let r = lab.point(-40.0, -10.0);
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert!((r.pan.to_degrees() + 40.0).abs() < 0.01 && (r.tilt.to_degrees() + 10.0).abs() < 0.01);
    assert!((lab.sim_status("pan_deg").parse::<f64>().unwrap() + 40.0).abs() < 0.01);
    let r = lab.ask_kind(HeadControlKind::Range);
    assert_eq!((r.accepted, r.range_valid), (1, 1), "{}", text(&r));
    // Uncalibrated, the spot is off by the seed's −2.0° tilt offset (about 9 cm at 2.6 m).
    let miss = (Point3::from(r.spot) - lab.true_spot()).norm();
    assert!(
        miss > 0.05 && miss < 0.2,
        "nominal spot {:.1} mm off",
        miss * 1e3
    );

    // Aim at the panel's centre: accepted, the reply says where the spot is.
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Aim as u8,
            values: [2.4, 0.0, 1.3],
            ..Default::default()
        },
        REQUEST,
    );
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert!(
        r.message.as_str().contains("from the aim point"),
        "{}",
        text(&r)
    );
    assert_eq!(lab.sim_status("surface"), "grid-panel");

    // Refusals, each with its reason; the service goes on.
    let r = lab.point(200.0, 0.0);
    assert_eq!(r.accepted, 0);
    assert!(r.message.as_str().contains("outside"), "{}", text(&r));
    let r = lab.point(f64::NAN, 0.0);
    assert_eq!(r.accepted, 0);
    assert!(r.message.as_str().contains("finite"), "{}", text(&r));
    let r = lab.ask(
        SensorHeadRequest {
            kind: 99,
            ..Default::default()
        },
        REQUEST,
    );
    assert!(r.accepted == 0 && r.message.as_str().contains("unknown request kind 99"));
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Model as u8,
            part_kind: ModelPartKind::Pipe as u8,
            nominal_size_in: 3.0,
            schedule: 40,
            ..Default::default()
        },
        REQUEST,
    );
    assert!(
        r.accepted == 0 && r.message.as_str().contains("needs 2 marked spots"),
        "{}",
        text(&r)
    );
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Model as u8,
            part_kind: ModelPartKind::Pipe as u8,
            nominal_size_in: 3.5,
            schedule: 40,
            ..Default::default()
        },
        REQUEST,
    );
    assert!(
        r.accepted == 0 && r.message.as_str().contains("3.5"),
        "{}",
        text(&r)
    );
    // Aiming inside the head.
    let g = HeadGeometry::load(config_dir().join("sensor-head.toml")).unwrap();
    let inside = g.mount * Point3::new(0.0, 0.1, 0.0);
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Aim as u8,
            values: [inside.x, inside.y, inside.z],
            ..Default::default()
        },
        REQUEST,
    );
    assert!(
        r.accepted == 0 && r.message.as_str().contains("too close"),
        "{}",
        text(&r)
    );

    // The CLI, in degrees, with the service's reasons.
    let hmctl = |args: &[&str]| {
        let out = Command::new(bin_path("hmctl"))
            .arg("head")
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (ok, out) = hmctl(&["point", "-30", "-12.5"]);
    // "at pan -29.996 deg, tilt -12.497 deg": whole PTU steps (46.2857").
    let numbers: Vec<f64> = out
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .filter_map(|w| w.parse().ok())
        .collect();
    assert!(ok && numbers.len() >= 2, "{out}");
    assert!(
        (numbers[0] + 30.0).abs() < 0.01 && (numbers[1] + 12.5).abs() < 0.01,
        "{out}"
    );
    let (ok, out) = hmctl(&["status"]);
    assert!(
        ok && out.contains("PTU healthy") && out.contains("geometry: nominal"),
        "{out}"
    );
    let (ok, out) = hmctl(&["point", "10", "45"]);
    assert!(
        !ok && out.contains("refused") && out.contains("tilt"),
        "{out}"
    );
    assert!(lab.service.as_mut().unwrap().is_running());
}

#[test]
fn hmctl_says_when_the_service_is_not_running() {
    let instance = unique_instance("headnone");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let out = Command::new(bin_path("hmctl"))
        .args(["head", "range"])
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    // No lab at all: said so, with what starts one (and nothing created).
    assert!(
        err.contains("no lab is running") && err.contains("hmctl up"),
        "{err}"
    );
}

/// Device loss is reported (healthy 0, a log line) and recovered from without restarting
/// the service: the sim killed and restarted, then one cable pulled and put back.
#[test]
fn device_loss_is_reported_and_recovered_without_a_restart() {
    let mut lab = HeadLab::start("headloss", None);
    assert_eq!(lab.point(-40.0, -10.0).accepted, 1);
    lab.sim = None; // SIGKILL
    lab.wait_state("both devices lost", Duration::from_secs(10), |s| {
        s.ptu_healthy == 0 && s.lrf_healthy == 0 && s.range_valid == 0
    });
    let r = lab.ask_kind(HeadControlKind::Range);
    assert_eq!(r.accepted, 0, "{}", text(&r));
    let r = lab.point(-30.0, -10.0);
    assert_eq!(r.accepted, 0, "{}", text(&r));
    let r = lab.ask_kind(HeadControlKind::Status);
    assert!(
        r.accepted == 1 && r.body.as_str().contains("NOT ANSWERING"),
        "{}",
        text(&r)
    );
    assert!(lab.service.as_mut().unwrap().is_running());
    let log = lab.service_log();
    assert!(
        log.contains("PTU unhealthy") && log.contains("LRF unhealthy"),
        "{log}"
    );

    // Plugged back in: a new simulator (the unit at 0, 0) behind the same links.
    lab.start_sim();
    lab.wait_state("both devices back", Duration::from_secs(30), |s| {
        s.ptu_healthy == 1 && s.lrf_healthy == 1 && s.range_valid == 1
    });
    let r = lab.point(-40.0, -10.0);
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert_eq!(lab.ask_kind(HeadControlKind::Range).range_valid, 1);

    // One cable: the LRF's. The PTU stays healthy.
    assert_eq!(lab.sim_control("unplug lrf"), "ok");
    lab.wait_state("the LRF lost, the PTU not", Duration::from_secs(10), |s| {
        s.lrf_healthy == 0 && s.ptu_healthy == 1
    });
    assert_eq!(lab.sim_control("plug lrf"), "ok");
    lab.wait_state("the LRF back", Duration::from_secs(20), |s| {
        s.lrf_healthy == 1 && s.range_valid == 1
    });
    // And the PTU's: pointing is refused while it is out, works once it is back.
    assert_eq!(lab.sim_control("unplug ptu"), "ok");
    lab.wait_state("the PTU lost", Duration::from_secs(10), |s| {
        s.ptu_healthy == 0
    });
    assert_eq!(lab.point(-35.0, -10.0).accepted, 0);
    assert_eq!(lab.sim_control("plug ptu"), "ok");
    lab.wait_state("the PTU back", Duration::from_secs(20), |s| {
        s.ptu_healthy == 1
    });
    let r = lab.point(-35.0, -10.0);
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert!(lab.service.as_mut().unwrap().is_running());
}

#[test]
fn stereo_frames_are_taken_on_demand_with_the_pan_tilt_and_pose_at_exposure() {
    let mut lab = HeadLab::start("headstereo", Some(true_calibration()));
    let camera_frames = |lab: &HeadLab| lab.sim_status("camera_frames").parse::<u64>().unwrap();
    // Nobody subscribes: the camera is never triggered (the idle rate is 0).
    assert_eq!(lab.point(-30.0, -15.0).accepted, 1);
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(camera_frames(&lab), 0, "pairs rendered for nobody");
    let mut frames = lab.ipc.subscriber::<StereoFrame>().unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut seen = 0;
    loop {
        let mut got = None;
        frames.drain_ref(|f| {
            if (f.pan.to_degrees() + 30.0).abs() < 0.02 && (f.tilt.to_degrees() + 15.0).abs() < 0.02
            {
                let mean =
                    |img: &[u8]| img.iter().map(|&p| f64::from(p)).sum::<f64>() / img.len() as f64;
                let var = |img: &[u8]| {
                    let m = mean(img);
                    img.iter().map(|&p| (f64::from(p) - m).powi(2)).sum::<f64>() / img.len() as f64
                };
                let differ = f
                    .left
                    .iter()
                    .zip(f.right.iter())
                    .filter(|(a, b)| a != b)
                    .count();
                // Where the (truly calibrated) head puts the camera at this pan/tilt.
                let want = truth().camera_pose(f.pan, f.tilt);
                let at = nalgebra::Vector3::from(f.camera_position);
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(
                    nalgebra::Vector4::from(f.camera_orientation),
                ));
                let pose_error = (at - want.translation.vector).norm() + q.angle_to(&want.rotation);
                assert!(pose_error < 1e-9, "camera pose off by {pose_error}");
                assert!(f.exposure_ns > 0 && f.exposure_ns <= f.stamp_ns);
                got = Some((mean(&f.left), var(&f.left), var(&f.right), differ));
            }
        });
        if let Some((mean, var_l, var_r, differ)) = got {
            // A lit, textured scene, seen from two lenses 12 cm apart.
            assert!(mean > 20.0 && mean < 235.0, "mean grey {mean}");
            assert!(var_l > 50.0 && var_r > 50.0, "variance {var_l} / {var_r}");
            assert!(differ > 10_000, "left and right differ in {differ} pixels");
            seen += 1;
            if seen == 2 {
                break;
            }
        }
        assert!(
            Instant::now() < deadline,
            "no stereo frame at pan -30, tilt -15 within 30 s\n{}",
            lab.service_log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The last subscriber gone, the camera rests again.
    drop(frames);
    std::thread::sleep(Duration::from_millis(1000));
    let rested = camera_frames(&lab);
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(
        camera_frames(&lab),
        rested,
        "pairs rendered after the subscriber left"
    );
}

fn model_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Mark both ends of the mock-up's 3-inch pipe, model it, save the list, load a bad file
/// (refused, naming the line; the list stays), load the good one.
#[test]
fn model_a_pipe_save_and_load_the_part_list() {
    let mut lab = HeadLab::start("headmodel", Some(true_calibration()));
    // config/scene/mockup.toml: pipe-3in from (1450, -700, 1180) to (1450, 700, 1180),
    // OD 88.9 mm. Aim at its top-front line 60 mm inside each end.
    let head = truth().lrf_beam(0.0, 0.0).origin;
    for y in [-0.64, 0.64] {
        let axis = Point3::new(1.45, y, 1.18);
        let v = head - axis;
        let n = nalgebra::Vector3::new(v.x, 0.0, v.z).normalize();
        let p = axis + n * 0.04445;
        let r = lab.ask(
            SensorHeadRequest {
                kind: HeadControlKind::Aim as u8,
                values: [p.x, p.y, p.z],
                ..Default::default()
            },
            REQUEST,
        );
        assert_eq!(r.accepted, 1, "{}", text(&r));
        let r = lab.ask_kind(HeadControlKind::Mark);
        assert_eq!(r.accepted, 1, "{}", text(&r));
    }
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Model as u8,
            part_kind: ModelPartKind::Pipe as u8,
            nominal_size_in: 3.0,
            schedule: 40,
            ..Default::default()
        },
        REQUEST,
    );
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert_eq!(r.marks, 0, "marks are used up");
    let r = lab.ask_kind(HeadControlKind::Parts);
    let list = r.body.as_str().to_string();
    let parts = hmctr_parts::PartList::parse(&list, "reply").unwrap();
    assert_eq!(parts.len(), 1);
    let pipe = parts.parts()[0];
    // 1.28 m between the two spots; the axis at the pipe's.
    assert!((pipe.length.unwrap() - 1.28).abs() < 0.01, "{list}");
    let axis_mid =
        pipe.position + pipe.orientation * nalgebra::Vector3::z() * pipe.length.unwrap() / 2.0;
    assert!(
        (axis_mid - Point3::new(1.45, 0.0, 1.18)).norm() < 0.01,
        "{list}"
    );

    // Save (relative: in the state directory), then a bad file.
    let save = |lab: &mut HeadLab, kind: HeadControlKind, path: &str| {
        lab.ask(
            SensorHeadRequest {
                kind: kind as u8,
                path: Text::new(path),
                ..Default::default()
            },
            REQUEST,
        )
    };
    let r = save(&mut lab, HeadControlKind::Save, "mockup.model");
    assert_eq!(r.accepted, 1, "{}", text(&r));
    let saved = lab.path("state/mockup.model");
    assert_eq!(hmctr_parts::PartList::read(&saved).unwrap(), parts);
    let good = std::fs::read_to_string(&saved).unwrap();
    // Two parts: the pipe twice.
    let two = format!("{good}{}", good.lines().last().unwrap());
    let two_path = model_file(&lab.dir, "two.model", &format!("{two}\n"));
    let bad = model_file(
        &lab.dir,
        "bad.model",
        &format!("{two}\npipe size 7 schedule 40 position 0 0 0 orientation 0 0 0 1 length 100\n"),
    );
    let r = save(&mut lab, HeadControlKind::Load, bad.to_str().unwrap());
    assert_eq!(r.accepted, 0);
    let bad_line = two.lines().count() + 1;
    assert!(
        r.message
            .as_str()
            .contains(&format!("bad.model:{bad_line}"))
            && r.message.as_str().contains("size"),
        "{}",
        text(&r)
    );
    assert!(
        r.message.as_str().contains("unchanged (1 parts)"),
        "{}",
        text(&r)
    );
    assert_eq!(lab.ask_kind(HeadControlKind::Parts).body.as_str(), list);
    let r = save(&mut lab, HeadControlKind::Load, "/nonexistent/x.model");
    assert!(r.accepted == 0 && r.message.as_str().contains("/nonexistent/x.model"));
    // A good file replaces the list.
    let r = save(&mut lab, HeadControlKind::Load, two_path.to_str().unwrap());
    assert_eq!(r.accepted, 1, "{}", text(&r));
    let after =
        hmctr_parts::PartList::parse(lab.ask_kind(HeadControlKind::Parts).body.as_str(), "r")
            .unwrap();
    assert_eq!(after.len(), 2);
}

/// The calibration procedure against the simulator, through the service, and then Table 4.3's
/// goal with what it stored — one calibration, the slow part, for both claims:
/// - the stored file recovers the simulator's truth within the tolerance stated in
///   BENCHMARKS.md, aiming with it puts the true spot on the target, and the state kept
///   flowing meanwhile;
/// - with the service stopped and the real drivers opened here, the workspace pipes (2.3 m)
///   are modelled within 0.3 in (7.6 mm) with that file.
#[test]
fn calibration_recovers_the_offsets_and_the_pipes_are_modelled_within_the_goal() {
    use hmctr_sensor_head::{accuracy, config::ServiceConfig, Head};
    let c = config_dir();
    let nominal = HeadGeometry::load(c.join("sensor-head.toml")).unwrap();
    let pipes = accuracy::seed_layout(&nominal);
    let base = std::fs::read_to_string(c.join("scene/mockup.toml")).unwrap();
    let scene = accuracy::scene_file(&base, &pipes).unwrap();
    let mut lab = HeadLab::start_with("headcal", None, Some(scene), true);
    let before = lab
        .wait_state("a sample", Duration::from_secs(5), |_| true)
        .seq;
    let t0 = Instant::now();
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Calibrate as u8,
            ..Default::default()
        },
        CALIBRATE,
    );
    assert_eq!(r.accepted, 1, "{}", text(&r));
    println!(
        "{} ({:.0} s)\n{}",
        r.message.as_str(),
        t0.elapsed().as_secs_f64(),
        r.body.as_str()
    );
    // The state kept flowing during the procedure (50 samples/s; at least half arrive).
    let took = t0.elapsed().as_secs_f64();
    let after = lab
        .wait_state("a sample", Duration::from_secs(5), |_| true)
        .seq;
    assert!(
        (after - before) as f64 > 25.0 * took,
        "{} states in {took:.0} s",
        after - before
    );
    let stored = Calibration::load(lab.path("state/calibration.toml")).unwrap();
    let t = truth();
    let d_pan = (stored.lrf_pan_offset - t.errors.lrf_pan_offset).to_degrees();
    let d_tilt = (stored.lrf_tilt_offset - t.errors.lrf_tilt_offset).to_degrees();
    let d_pos = (stored.mount.translation.vector - t.mount.translation.vector).norm();
    let d_rot = stored
        .mount
        .rotation
        .angle_to(&t.mount.rotation)
        .to_degrees();
    println!(
        "recovered: pan offset {d_pan:+.4} deg, tilt offset {d_tilt:+.4} deg off; mount {:.2} mm, \
         {d_rot:.4} deg off",
        d_pos * 1e3
    );
    assert!(d_tilt.abs() < 0.03, "tilt offset off by {d_tilt} deg");
    assert!(d_pan.abs() < 0.1, "pan offset off by {d_pan} deg");
    assert!(d_pos < 3e-3, "mount off by {} mm", d_pos * 1e3);
    assert!(d_rot < 0.1, "mount turned {d_rot} deg off");
    // In use at once: aim at a panel point it never aimed at.
    let target = Point3::new(2.4, 0.137, 1.462);
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Aim as u8,
            values: [target.x, target.y, target.z],
            ..Default::default()
        },
        REQUEST,
    );
    assert_eq!(r.accepted, 1, "{}", text(&r));
    let miss = (lab.true_spot() - target).norm();
    assert!(miss < 3e-3, "calibrated aim misses by {:.1} mm", miss * 1e3);
    let r = lab.ask_kind(HeadControlKind::Status);
    assert!(
        r.body.as_str().contains("geometry: calibrated"),
        "{}",
        text(&r)
    );

    // The devices are this test's now.
    lab.service = None;
    let mut svc = ServiceConfig::load(&c.join("sensor-head-service.toml")).unwrap();
    svc.ptu.device = lab.path("ptu.tty");
    svc.ptu.speed = FAST_PTU_DEG_S.to_radians();
    svc.lrf.device = lab.path("lrf.tty");
    let mut head = Head::new(svc.ptu, svc.lrf, nominal.clone()).unwrap();
    let t0 = Instant::now();
    while !(head.ptu_healthy() && head.lrf_healthy()) {
        head.tick();
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the devices did not come up"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let g = nominal.calibrated(&stored);
    let rows: Vec<accuracy::Row> = pipes
        .iter()
        .filter(|p| p.wallpaper == accuracy::Wallpaper::Workspace)
        .map(|p| accuracy::measure(&mut head, &g, p))
        .collect();
    println!("{}", accuracy::table(&rows));
    assert!(!rows.is_empty());
    for r in &rows {
        assert!((1.0..=3.0).contains(&r.range), "{:?}", r);
        let e = r.error().unwrap_or_else(|| panic!("{:?}", r.modelled));
        assert!(e < 0.3 * 0.0254, "{:.1} mm at {:.2} m", e * 1e3, r.range);
    }
}

/// Issue #11: a master part list far over one reply (150 parts, about 16 KB) reaches a client
/// and `hmctl head parts` whole, part by part, and reads back as the same list.
#[test]
fn a_part_list_over_one_reply_reaches_hmctl_whole() {
    let mut lab = HeadLab::start("headlong", None);
    let mut text = String::from("hmctr-model 1\n");
    for i in 0..150 {
        text += &format!(
            "pipe size 3 schedule 40 position {} -400 800 orientation 0 0.7071067811865476 0 \
             0.7071067811865476 length 500\n",
            900 + 3 * i
        );
    }
    let file = model_file(&lab.dir, "long.model", &text);
    let want = hmctr_parts::PartList::read(&file).unwrap();
    let hmctl = |args: &[&str]| {
        let out = Command::new(bin_path("hmctl"))
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .output()
            .unwrap();
        assert!(out.status.success(), "{args:?}: {out:?}");
        String::from_utf8(out.stdout).unwrap()
    };
    let out = hmctl(&["head", "load", file.to_str().unwrap()]);
    assert!(out.contains("150 parts loaded"), "{out}");
    let out = hmctl(&["head", "parts"]);
    let (list, last) = out.trim_end().rsplit_once('\n').unwrap();
    assert_eq!(last, "150 parts in the master part list");
    assert!(list.len() > 8192, "{} bytes", list.len());
    assert_eq!(hmctr_parts::PartList::parse(list, "hmctl").unwrap(), want);
    // The raw reply says how many parts it has, and the client put them together.
    let r = lab.ask_kind(HeadControlKind::Parts);
    assert!(r.reply.body.count() > 1);
    assert_eq!(r.parts, 150);
    assert_eq!(hmctr_parts::PartList::parse(&r.body, "r").unwrap(), want);
}

/// Issue #12: the operator's accept of autoscan results. The test publishes a temporary part
/// list as the autoscan does; Accept inserts the named parts into the master part list — all
/// of them or, when one collides with a part already there or is not in the list, none —
/// and refuses a list of another scan.
#[test]
fn accepted_autoscan_parts_join_the_master_list_all_or_none() {
    use hmctr_parts::{NominalSize, Part, PartKind, Schedule};
    use nalgebra::{UnitQuaternion, Vector3};
    let mut lab = HeadLab::start("headaccept", Some(true_calibration()));
    let mut autoscan = lab.ipc.publisher::<shared_types::PartList>().unwrap();
    let across_y = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::y()).unwrap();
    let pipe = |x: f64| {
        Part::pipe(
            NominalSize::Nps3,
            Schedule::Sch40,
            Point3::new(x, -0.7, 1.18),
            across_y,
            1.4,
        )
        .unwrap()
    };
    let tee = Part::fitting(
        PartKind::Tee,
        NominalSize::Nps2,
        Schedule::Sch40,
        Point3::new(1.65, 0.45, 0.8),
        UnitQuaternion::identity(),
    )
    .unwrap();
    // Part 2 is part 0 found again 5 mm away: the same pipe.
    let found = [pipe(1.45), tee, pipe(1.455)];
    let mut list = shared_types::PartList {
        scan_id: 7,
        count: found.len() as u32,
        ..Default::default()
    };
    for (slot, p) in list.parts.iter_mut().zip(&found) {
        *slot = p.to_sample(0.9);
    }
    autoscan.publish(list).unwrap();
    let accept = |lab: &mut HeadLab, scan_id: u64, part_mask: u32| {
        lab.ask(
            SensorHeadRequest {
                kind: HeadControlKind::Accept as u8,
                scan_id,
                part_mask,
                ..Default::default()
            },
            REQUEST,
        )
    };
    // The service sees the list within a loop or two.
    let r = eventually(
        Duration::from_secs(10),
        "the list reaches the service",
        || {
            let r = accept(&mut lab, 6, 0b1);
            (!text(&r).contains("no autoscan part list")).then_some(r)
        },
    );
    assert_eq!(r.accepted, 0);
    assert!(
        text(&r).contains("scan 6 is not the latest"),
        "{}",
        text(&r)
    );
    // Parts 0 and 2 are the same pipe: nothing is inserted.
    let r = accept(&mut lab, 7, 0b101);
    assert_eq!(r.accepted, 0, "{}", text(&r));
    assert!(
        text(&r).contains("part 2") && text(&r).contains("nothing inserted"),
        "{}",
        text(&r)
    );
    assert_eq!(r.parts, 0);
    let r = accept(&mut lab, 7, 0b1000);
    assert!(text(&r).contains("there is no part 3"), "{}", text(&r));
    // 0 and 1 are inserted, and read back as the parts found.
    let r = accept(&mut lab, 7, 0b011);
    assert_eq!(r.accepted, 1, "{}", text(&r));
    assert_eq!(r.parts, 2);
    let listed =
        hmctr_parts::PartList::parse(&lab.ask_kind(HeadControlKind::Parts).body, "r").unwrap();
    for (got, want) in listed.parts().iter().zip(&found[..2]) {
        assert_eq!((got.kind, got.size), (want.kind, want.size));
        assert!((got.position - want.position).norm() < 1e-6);
    }
    // Accepting the pipe again (as part 2) collides with it now.
    let r = accept(&mut lab, 7, 0b100);
    assert_eq!(r.accepted, 0);
    assert!(text(&r).contains("space of part 0"), "{}", text(&r));
    assert_eq!(r.parts, 2);

    // The operator's side: the next scan's list, read and accepted with hmctl.
    let far = pipe(2.2);
    let mut next = shared_types::PartList {
        scan_id: 8,
        count: 1,
        ..Default::default()
    };
    next.parts[0] = far.to_sample(0.75);
    autoscan.publish(next).unwrap();
    // hmctl subscribes late: the publisher hands it the latched list while it waits, as
    // the autoscan's loop does.
    let hmctl = |args: &[&str]| {
        let child = Command::new(bin_path("hmctl"))
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let out = std::thread::scope(|s| {
            let waiting = s.spawn(|| child.wait_with_output().unwrap());
            while !waiting.is_finished() {
                autoscan.deliver_history();
                std::thread::sleep(Duration::from_millis(5));
            }
            waiting.join().unwrap()
        });
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (ok, out) = hmctl(&["scan", "parts"]);
    assert!(ok, "{out}");
    assert!(out.contains("scan 8: 1 parts found"), "{out}");
    assert!(out.contains(&format!("0  {far}  score 0.75")), "{out}");
    let (ok, out) = eventually(
        Duration::from_secs(10),
        "scan 8 reaches the service",
        || {
            let (ok, out) = hmctl(&["model", "accept", "0"]);
            (!out.contains("is not the latest")).then_some((ok, out))
        },
    );
    assert!(ok && out.contains("1 parts of scan 8 inserted"), "{out}");
    let (ok, out) = hmctl(&["model", "accept", "0"]);
    assert!(
        !ok && out.contains("refused") && out.contains("space of part 2"),
        "{out}"
    );
    let (ok, out) = hmctl(&["model", "accept", "40"]);
    assert!(!ok, "{out}");
}

/// Vertices of a PLY mesh file (its header's count; the file is hmctr-surface's binary PLY).
fn ply_vertices(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = String::from_utf8_lossy(&bytes[..bytes.len().min(512)]).into_owned();
    assert!(
        header.starts_with("ply\nformat binary_little_endian 1.0"),
        "{header}"
    );
    header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or(0)
}

/// Issue #12, the whole loop in processes: the simulated head renders a site with a 3 in tee
/// on the table, `hmctr-autoscan` points the head at two views, takes their pairs from the
/// sensor head, finds the tee at its pose and publishes it; the operator accepts it into the
/// master part list. A second scan cancelled mid-way leaves the temporary list as it was.
#[test]
fn autoscan_finds_the_tee_on_the_table_and_the_operator_accepts_it() {
    use hmctr_parts::{NominalSize, PartKind, Schedule};
    use shared_types::{
        AutoscanControl, AutoscanControlKind, AutoscanRequest, AutoscanState, ScanStage,
    };
    let c = config_dir();
    // The tee stands on a stand over the table, in front of the 3 in pipe (which would hide
    // it from the head): its run up, its branch along −y (scene rpy: R = Rz·Ry·Rx, listed z
    // first). Known limit: lying flat on the table, seen from above only, it is not found yet.
    let tee_at = Point3::new(1.35, 0.45, 0.855);
    let mut scene = std::fs::read_to_string(c.join("scene/mockup.toml")).unwrap();
    scene += &format!(
        "\n[[surface]]\nname = \"tee-3in\"\nshape = \"part\"\npart = \"tee\"\nsize = 3\n\
         schedule = 40\nposition = [{}, {}, {}]\nrpy = [-90, 0, 0]\n\
         texture = {{ kind = \"noise\", scale = 6, mean = 0.5, amplitude = 0.35, seed = 9 }}\n",
        tee_at.x * 1e3,
        tee_at.y * 1e3,
        tee_at.z * 1e3
    );
    let mut lab = HeadLab::start_with("autoscan", Some(true_calibration()), Some(scene), true);
    let mut cfg = shipped_config("autoscan.toml");
    let recognition = cfg["recognition"].as_table_mut().unwrap();
    recognition.insert("kinds".into(), toml::Value::Array(vec!["tee".into()]));
    recognition.insert("sizes".into(), toml::Value::Array(vec![3.into()]));
    cfg.insert("threads".into(), 2.into());
    std::fs::write(lab.path("autoscan.toml"), toml::to_string(&cfg).unwrap()).unwrap();
    let mut cmd = LabMember::new("hmctr-autoscan", &lab.dir, 1.0)
        .set("--config", lab.path("autoscan.toml"))
        .command(&lab.instance, &lab.path("autoscan.log"));
    cmd.env("HMCTR_LOG", "info");
    let _autoscan = Proc::spawn("hmctr-autoscan", cmd);
    let log = |lab: &HeadLab| std::fs::read_to_string(lab.path("autoscan.log")).unwrap_or_default();
    let mut control = lab.ipc.client::<AutoscanControl>().unwrap();
    let mut state = lab.ipc.subscriber::<AutoscanState>().unwrap();
    let mut parts = lab.ipc.subscriber::<shared_types::PartList>().unwrap();

    // Two views either side of the tee, as the LRF would aim at it.
    let aim = |x: f64, y: f64| {
        let a = truth().aim_at(&Point3::new(x, y, tee_at.z)).unwrap();
        [a.pan, a.tilt]
    };
    // One view at the tee, and the operator's region around it on the left image (seed
    // 4.2.2: "an image fragment"): where the tee's middle lands, ±120 × ±100 px.
    let view = aim(tee_at.x, tee_at.y - 0.04);
    let rig = hmctr_stereo::StereoRig::bumblebee();
    let left_lens = truth().camera_pose(view[0], view[1]) * rig.left_lens();
    let middle = Point3::new(tee_at.x, tee_at.y - 0.04, tee_at.z + 0.078);
    let (u, v) = rig
        .intrinsics
        .project(&left_lens.inverse_transform_point(&middle))
        .expect("the tee is in view");
    let mut start = AutoscanRequest {
        kind: AutoscanControlKind::Start as u8,
        view_count: 1,
        part_kind: u32::MAX,
        roi: [
            (u as u32).saturating_sub(120),
            (v as u32).saturating_sub(100),
            240,
            200,
        ],
        ..Default::default()
    };
    start.views[0] = view;
    let deadline = Instant::now() + Duration::from_secs(30);
    let reply = loop {
        match control.request(start, Duration::from_secs(1)) {
            Ok(r) => break r,
            Err(e) => assert!(
                Instant::now() < deadline,
                "the autoscan: {e}\n{}",
                log(&lab)
            ),
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(reply.accepted, 1, "{}", reply.message.as_str());
    let scan_id = reply.scan_id;
    let t0 = Instant::now();
    let done = eventually(Duration::from_secs(300), "the scan to end", || {
        state
            .latest(monotonic_ns())
            .map(|l| l.sample)
            .filter(|s| s.scan_id == scan_id && s.stage >= ScanStage::Done as u8)
    });
    println!(
        "scan {scan_id}: {} in {:.1} s ({:.0} s here): {}",
        ScanStage::from_u8(done.stage).map_or("?", |s| s.name()),
        done.elapsed_s,
        t0.elapsed().as_secs_f64(),
        done.message.as_str()
    );
    assert_eq!(
        done.stage,
        ScanStage::Done as u8,
        "{}\n{}",
        done.message.as_str(),
        log(&lab)
    );
    // The merged surface is there as a standard file.
    let ply = lab.path(&format!("autoscan/scan-{scan_id}.ply"));
    let surface = ply_vertices(&ply);
    assert!(surface > 10_000, "{} has {surface} vertices", ply.display());
    let list = eventually(Duration::from_secs(10), "the part list", || {
        parts
            .latest(monotonic_ns())
            .map(|l| l.sample)
            .filter(|l| l.scan_id == scan_id)
    });
    assert_eq!(list.count, 1, "{list:?}");
    let found = hmctr_parts::Part::from_sample(&list.parts[0]).unwrap();
    println!("found {found}, score {:.2}", list.parts[0].score);
    assert_eq!((found.kind, found.size), (PartKind::Tee, NominalSize::Nps3));
    let truth_part = hmctr_parts::Part::fitting(
        PartKind::Tee,
        NominalSize::Nps3,
        Schedule::Sch40,
        tee_at,
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    )
    .unwrap();
    // The same tee (the parts library's own test: same space), its branch end within 1 cm
    // (a tee turned end for end about its branch is the same tee: its origin, a run end,
    // may be either).
    assert!(found.collides_with(&truth_part));
    let off = (found.ends()[2].0 - truth_part.ends()[2].0).norm();
    assert!(off < 0.01, "branch end {:.1} mm off", off * 1e3);

    // The operator accepts it.
    let r = lab.ask(
        SensorHeadRequest {
            kind: HeadControlKind::Accept as u8,
            scan_id,
            part_mask: 1,
            ..Default::default()
        },
        REQUEST,
    );
    assert_eq!((r.accepted, r.parts), (1, 1), "{}", text(&r));

    // The operator's side: a scan started with hmctl and cancelled while it points leaves
    // scan 1's list.
    let hmctl = |args: &[String]| {
        let mut c = Command::new(bin_path("hmctl"));
        c.args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .stdout(std::process::Stdio::piped());
        c
    };
    let mut args: Vec<String> = vec!["scan".into(), "start".into()];
    for (x, y) in [(0.0, -0.3), (-0.3, 0.0), (0.3, 0.0), (0.0, 0.3)] {
        let [pan, tilt] = aim(tee_at.x + x, tee_at.y + y);
        args.extend([
            "--view".into(),
            pan.to_degrees().to_string(),
            tilt.to_degrees().to_string(),
        ]);
    }
    let follower = hmctl(&args).spawn().unwrap();
    let second = eventually(Duration::from_secs(30), "the second scan to start", || {
        state
            .latest(monotonic_ns())
            .map(|l| l.sample)
            .filter(|s| s.scan_id != scan_id && s.stage < ScanStage::Done as u8)
    });
    let out = hmctl(&["scan".into(), "cancel".into()]).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let followed = follower.wait_with_output().unwrap();
    let text_out = String::from_utf8_lossy(&followed.stdout);
    assert!(!followed.status.success(), "{text_out}");
    assert!(text_out.contains("Cancelled"), "{text_out}");
    let out = hmctl(&["scan".into(), "status".into()]).output().unwrap();
    let status = String::from_utf8_lossy(&out.stdout);
    assert!(
        status.contains(&format!("scan {}: Cancelled", second.scan_id)),
        "{status}"
    );
    let still = parts.latest(monotonic_ns()).map(|l| l.sample.scan_id);
    assert_eq!(still, Some(scan_id));
}

/// Issue #17: the README's example model (`config/models/mockup.model`) described a line of
/// fittings that is nowhere in the simulated site. Its parts are the scene's pipes: each pipe's
/// two ends on a cylinder's two ends, its outside diameter the cylinder's.
#[test]
fn the_example_model_is_the_simulated_sites_pipes() {
    let dir = hmctr_system_tests::config_dir();
    let model = hmctr_parts::PartList::read(dir.join("models/mockup.model")).unwrap();
    let scene = hmctr_scene::Scene::load(dir.join("scene/mockup.toml")).unwrap();
    let cylinders: Vec<_> = scene
        .surfaces()
        .iter()
        .filter_map(|s| match s.shape {
            hmctr_scene::Shape::Cylinder { a, b, radius } => Some((s.name.clone(), a, b, radius)),
            _ => None,
        })
        .collect();
    assert_eq!(
        model.len(),
        cylinders.len(),
        "one part for each pipe of the scene"
    );
    for part in model.parts() {
        let ends: Vec<_> = part.ends().into_iter().map(|(p, _)| p).collect();
        let r = part.dimensions().outer_diameter / 2.0;
        let matched = cylinders.iter().find(|(_, a, b, radius)| {
            let close =
                |p: &nalgebra::Point3<f64>, q: &nalgebra::Point3<f64>| (p - q).norm() < 1e-3;
            ((close(&ends[0], a) && close(&ends[1], b))
                || (close(&ends[0], b) && close(&ends[1], a)))
                && (r - radius).abs() < 1e-4
        });
        assert!(
            matched.is_some(),
            "{part} is no pipe of the scene: {cylinders:?}"
        );
    }
}
