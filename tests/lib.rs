//! Helpers for cross-process tests: unique lab instances, child processes that are killed when
//! the test ends, and waiting for a line a child prints.

use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

#[path = "support/servo_watch.rs"]
pub mod servo_watch;

/// A fresh `HMCTR_INSTANCE` value so concurrent tests never share iceoryx2 services.
pub fn unique_instance(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let tag: String = tag
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .take(8)
        .collect();
    format!(
        "t{}{}{}",
        tag,
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Polls `condition` every 10 ms until it gives a value or `timeout` passes, then panics
/// naming `what`. Tests wait on conditions with a bound, never for a fixed time.
pub fn eventually<T>(timeout: Duration, what: &str, mut condition: impl FnMut() -> Option<T>) -> T {
    let end = std::time::Instant::now() + timeout;
    loop {
        if let Some(v) = condition() {
            return v;
        }
        assert!(
            std::time::Instant::now() < end,
            "{what}: not within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A child process, in a process group of its own, that is SIGKILLed with its whole group when
/// dropped: a failing or panicking test leaves nothing behind, not even what its child started
/// (the lab of an `hmctl up` or `demo`).
pub struct Proc {
    pub name: String,
    child: Child,
    lines: Option<mpsc::Receiver<String>>,
    seen: Vec<String>,
}

impl Proc {
    /// Starts `cmd` with its stdout captured line by line.
    pub fn spawn(name: &str, mut cmd: Command) -> Proc {
        use std::os::unix::process::CommandExt;
        cmd.stdout(Stdio::piped())
            .stdin(Stdio::null())
            .process_group(0);
        // Its own group takes it out of the test's: should the test process be killed (a
        // timeout), the kernel still ends the child with it.
        // SAFETY: prctl is async-signal-safe, and nothing else runs between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                nix::sys::prctl::set_pdeathsig(Signal::SIGKILL).map_err(std::io::Error::from)
            });
        }
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let stdout: ChildStdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc {
            name: name.into(),
            child,
            lines: Some(rx),
            seen: Vec::new(),
        }
    }

    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    /// Waits for a stdout line starting with `prefix`; returns it. Panics, with what the
    /// process printed, if it ends first or the timeout passes.
    pub fn wait_line(&mut self, prefix: &str, timeout: Duration) -> String {
        let rx = self.lines.as_ref().expect("stdout captured");
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(e) => {
                    let why = match e {
                        mpsc::RecvTimeoutError::Timeout => format!("within {timeout:?}"),
                        mpsc::RecvTimeoutError::Disconnected => "before its output ended".into(),
                    };
                    panic!(
                        "{}: no line starting with {prefix:?} {why}; it printed:\n{}",
                        self.name,
                        self.seen.join("\n")
                    )
                }
            }
        }
    }

    /// Every stdout line received so far.
    pub fn lines_so_far(&mut self) -> Vec<String> {
        if let Some(rx) = &self.lines {
            self.seen.extend(rx.try_iter());
        }
        self.seen.clone()
    }

    pub fn signal(&self, sig: Signal) {
        let _ = kill(self.pid(), sig);
    }

    /// Waits for the process to exit; returns its exit code (None if killed by a signal).
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status.code();
            }
            if std::time::Instant::now() > deadline {
                panic!("{} did not exit within {timeout:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // The group's id is the child's pid (process_group(0)); a SIGSTOPped member dies too.
        let _ = nix::sys::signal::killpg(self.pid(), Signal::SIGKILL);
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The pid of the process running `binary` in lab `instance` (its `HMCTR_INSTANCE`), if one
/// is running: how a test finds a lab member that `hmctl up` or `demo` started.
pub fn member_pid(instance: &str, binary: &str) -> Option<Pid> {
    let want = format!("{}={instance}", hmctr_ipc::INSTANCE_ENV);
    // The kernel keeps the first 15 bytes of a command's name.
    let comm: String = binary.chars().take(15).collect();
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let name = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        if name.trim() != comm {
            continue;
        }
        let env = std::fs::read(e.path().join("environ")).unwrap_or_default();
        if env.split(|b| *b == 0).any(|kv| kv == want.as_bytes()) {
            return Some(Pid::from_raw(pid));
        }
    }
    None
}

/// Processes that spin at normal priority, one per CPU: the load of a build, or of
/// `stress-ng --cpu 2`, on the host. They stop when this is dropped.
pub struct CpuHog {
    _hogs: Vec<Proc>,
}

impl CpuHog {
    pub fn on_every_cpu() -> CpuHog {
        let n = std::thread::available_parallelism().map_or(2, |n| n.get());
        CpuHog {
            _hogs: (0..n)
                .map(|i| {
                    let mut cmd = Command::new("sh");
                    cmd.args(["-c", "while :; do :; done"]);
                    Proc::spawn(&format!("cpu-hog-{i}"), cmd)
                })
                .collect(),
        }
    }
}

/// A cutting plane through the tool's neighbourhood at the Titan II's home (seed 2.4.1.1), in
/// the world frame: the planar assist the assisted-teleop lab tests apply.
pub fn cutting_plane_near_home() -> shared_types::AssistConfig {
    shared_types::AssistConfig {
        functions: shared_types::assist_fn::PLANAR,
        goal: [1.3, 0.2, 1.2],
        p1: [1.0, 0.2, 1.2],
        p2: [1.0, 0.2, 1.5],
        linear_scale: 0.1,
        angular_scale: 0.1,
        rotation_accuracy: 0.06,
        position_accuracy: 0.005,
        ..Default::default()
    }
}

/// Sends `command` to a simulator's control socket `socket` and returns its answer.
pub fn sim_ask(socket: &std::path::Path, command: &str) -> String {
    use std::os::unix::net::UnixDatagram;
    let dir = socket.parent().expect("the socket's directory");
    let me = dir.join(format!("ctl-client-{}", unique_instance("c")));
    let sock = UnixDatagram::bind(&me).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    sock.send_to(command.as_bytes(), socket)
        .unwrap_or_else(|e| panic!("sim control {command:?}: {e}"));
    let mut buf = vec![0u8; 8192];
    let n = sock.recv(&mut buf).unwrap_or(0);
    let _ = std::fs::remove_file(&me);
    String::from_utf8_lossy(&buf[..n]).to_string()
}

/// A deterministic byte pattern for contract tests: byte `i` of the sample of topic `topic`.
pub fn pattern_byte(topic: usize, i: usize) -> u8 {
    let mut x = (topic as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i as u64);
    x ^= x >> 29;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    (x >> 32) as u8
}

/// Overwrites every byte of `v` after the 16-byte header (`seq`, `stamp_ns`) with the pattern.
/// Every sample of `shared_types` is `FromBytes + IntoBytes` (zerocopy): any byte pattern is a
/// valid value (enums travel as u8), and no byte is hidden padding.
pub fn fill_pattern<T: zerocopy::FromBytes + zerocopy::IntoBytes>(v: &mut T, topic: usize) {
    for (i, b) in v.as_mut_bytes().iter_mut().enumerate().skip(16) {
        *b = pattern_byte(topic, i);
    }
}

/// Whether `v` carries exactly the pattern of [`fill_pattern`].
pub fn has_pattern<T: zerocopy::IntoBytes + zerocopy::Immutable>(v: &T, topic: usize) -> bool {
    v.as_bytes()
        .iter()
        .enumerate()
        .skip(16)
        .all(|(i, b)| *b == pattern_byte(topic, i))
}

/// Calls `$m!(index, Type)` for every topic type, in `shared_types::topic_table` order: the
/// contract table's own `shared_types::for_each_topic!`, so no list lives here.
#[macro_export]
macro_rules! for_each_topic {
    ($m:ident) => {
        shared_types::for_each_topic!($m)
    };
}

/// A workspace binary (sim, servo, …), built next to the test binaries by `cargo test
/// --workspace` (the README's test command).
/// `hmctl ARGS` against `lab` (its instance and the repository's config): exit code, stdout,
/// stderr.
pub fn hmctl(lab: &ArmLab, args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(bin_path("hmctl"))
        .args(args)
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
        .env("HMCTR_CONFIG_DIR", config_dir())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

pub fn bin_path(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} is not built: run the tests with `cargo test --workspace` (it builds every binary)",
        p.display()
    );
    p
}

/// The repository's config directory.
pub fn config_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
}

/// The repository's lab file (`config/lab.toml`): the processes a test starts are the lab's.
pub fn lab_file() -> hmctr_lab::Lab {
    hmctr_lab::Lab::load(&config_dir().join(hmctr_lab::LAB_FILE)).unwrap()
}

/// A member of the lab file as this test's lab runs it: its binary and arguments with `dir` as
/// the run directory. A test that needs another value for a flag says so with [`Self::set`].
pub struct LabMember {
    pub name: String,
    binary: String,
    args: Vec<String>,
    limits: hmctr_lab::Limits,
}

impl LabMember {
    /// The lab file's member `name`, its run directory `dir`, moves at `time_scale`.
    pub fn new(name: &str, dir: &std::path::Path, time_scale: f64) -> LabMember {
        let lab = lab_file();
        let m = lab
            .member(name)
            .unwrap_or_else(|| panic!("config/lab.toml has no member {name:?}"));
        let places = hmctr_lab::Places {
            config_dir: config_dir(),
            run_dir: dir.to_path_buf(),
            time_scale,
        };
        LabMember {
            name: name.into(),
            binary: m.binary.clone(),
            args: m.lab_argv(&places),
            limits: m.limits.clone(),
        }
    }

    /// Gives `flag` the value `value`: replaces the one the lab file gives, or adds it.
    pub fn set(mut self, flag: &str, value: impl AsRef<std::path::Path>) -> LabMember {
        let value = value.as_ref().display().to_string();
        match self.args.iter().position(|a| a == flag) {
            Some(i) if i + 1 < self.args.len() => self.args[i + 1] = value,
            _ => self.args.extend([flag.to_string(), value]),
        }
        self
    }

    /// The command, in lab `instance`, its stderr appended to `log`.
    pub fn command(&self, instance: &str, log: &std::path::Path) -> Command {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        let mut cmd = Command::new(bin_path(&self.binary));
        cmd.args(&self.args)
            .env(hmctr_ipc::INSTANCE_ENV, instance)
            .stderr(log);
        // As in the lab: the member's CPUs and nice value.
        let limits = self.limits.clone();
        // SAFETY: sched_setaffinity and setpriority only, between fork and exec.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || limits.apply());
        }
        cmd
    }

    /// Starts it: a [`Proc`] named after the member.
    pub fn spawn(&self, instance: &str, log: &std::path::Path) -> Proc {
        Proc::spawn(&self.name, self.command(instance, log))
    }
}

/// A Titan II simulator and a servo, in their own instance and run directory.
pub struct ArmLab {
    pub instance: String,
    pub dir: std::path::PathBuf,
    pub sim: Proc,
    pub servo: Option<Proc>,
    pub executive: Option<Proc>,
    pub master: Option<MasterLab>,
    pub assist: Option<Proc>,
    /// Last: the instance's files go after its processes.
    _files: hmctr_ipc::InstanceFiles,
}

impl ArmLab {
    pub fn start(tag: &str) -> ArmLab {
        let instance = unique_instance(tag);
        let dir = std::env::temp_dir().join(format!("hmctr-test-{instance}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut sim =
            LabMember::new("hmctr-sim titan", &dir, 1.0).spawn(&instance, &dir.join("sim.log"));
        sim.wait_line("TITAN_SIM_READY", Duration::from_secs(10));
        let mut lab = ArmLab {
            _files: hmctr_ipc::InstanceFiles::new(&instance),
            instance,
            dir,
            sim,
            servo: None,
            executive: None,
            master: None,
            assist: None,
        };
        lab.start_servo();
        lab
    }

    /// Starts (or restarts) the servo.
    pub fn start_servo(&mut self) {
        self.servo = Some(
            self.member("hmctr-servo", 1.0)
                .spawn(&self.instance, &self.dir.join("servo.log")),
        );
    }

    /// The lab file's member `name` in this lab's run directory.
    pub fn member(&self, name: &str, time_scale: f64) -> LabMember {
        LabMember::new(name, &self.dir, time_scale)
    }

    /// Starts (or restarts) the assist service.
    pub fn start_assist(&mut self) {
        self.assist = Some(
            self.member("hmctr-assist", 1.0)
                .spawn(&self.instance, &self.dir.join("assist.log")),
        );
    }

    /// Adds the mini-master simulator (playing `script`) and the reader to this lab.
    pub fn start_master(&mut self, script: &str) {
        self.master = Some(MasterLab::start_in(
            self.instance.clone(),
            self.dir.clone(),
            Some(script),
        ));
    }

    /// Starts (or restarts) the executive with its journal in this lab's directory.
    pub fn start_executive(&mut self, time_scale: f64) {
        self.executive = Some(
            self.member("hmctr-executive", time_scale)
                .spawn(&self.instance, &self.dir.join("executive.log")),
        );
    }

    pub fn executive_log(&self) -> String {
        std::fs::read_to_string(self.dir.join("executive.log")).unwrap_or_default()
    }

    pub fn servo(&mut self) -> &mut Proc {
        self.servo.as_mut().expect("servo running")
    }

    pub fn ipc(&self, name: &str) -> hmctr_ipc::Ipc {
        hmctr_ipc::Ipc::open_instance(name, &self.instance).unwrap()
    }

    /// Sends a fault-injection command to the simulator.
    pub fn sim_control(&self, command: &str) {
        let sock = std::os::unix::net::UnixDatagram::unbound().unwrap();
        sock.send_to(command.as_bytes(), self.dir.join("titan.ctl"))
            .unwrap_or_else(|e| panic!("sim control {command:?}: {e}"));
    }

    /// The servo's log so far (for assertion messages).
    pub fn servo_log(&self) -> String {
        std::fs::read_to_string(self.dir.join("servo.log")).unwrap_or_default()
    }
}

impl Drop for ArmLab {
    fn drop(&mut self) {
        self.assist = None;
        self.master = None;
        self.executive = None;
        self.servo = None;
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A mini-master simulator and the reader, in their own instance and run directory.
pub struct MasterLab {
    pub instance: String,
    pub dir: std::path::PathBuf,
    pub sim: Option<Proc>,
    pub reader: Proc,
    script: Option<std::path::PathBuf>,
    /// Last: the files of an instance of its own (not of a lab it joined).
    _files: Option<hmctr_ipc::InstanceFiles>,
}

impl MasterLab {
    /// Starts the simulator (playing `script` if given) and the reader.
    pub fn start(tag: &str, script: Option<&str>) -> MasterLab {
        let instance = unique_instance(tag);
        let dir = std::env::temp_dir().join(format!("hmctr-test-{instance}"));
        let files = hmctr_ipc::InstanceFiles::new(&instance);
        let mut lab = Self::start_in(instance, dir, script);
        lab._files = Some(files);
        lab
    }

    /// The same, inside an existing lab's instance and directory.
    pub fn start_in(instance: String, dir: std::path::PathBuf, script: Option<&str>) -> MasterLab {
        std::fs::create_dir_all(&dir).unwrap();
        let script = script.map(|text| {
            let p = dir.join("operator.txt");
            std::fs::write(&p, text).unwrap();
            p
        });
        let mut lab = MasterLab {
            reader: Proc::spawn("placeholder", Command::new("true")),
            instance,
            dir,
            sim: None,
            script,
            _files: None,
        };
        lab.start_sim();
        lab.reader = LabMember::new("hmctr-minimaster", &lab.dir, 1.0)
            .spawn(&lab.instance, &lab.dir.join("reader.log"));
        lab
    }

    /// Starts (or restarts) the simulator.
    pub fn start_sim(&mut self) {
        let mut member = LabMember::new("hmctr-sim minimaster", &self.dir, 1.0);
        if let Some(s) = &self.script {
            member = member.set("--script", s);
        }
        let mut sim = member.spawn(&self.instance, &self.dir.join("sim.log"));
        sim.wait_line("MINIMASTER_SIM_READY", Duration::from_secs(10));
        self.sim = Some(sim);
    }

    pub fn ipc(&self, name: &str) -> hmctr_ipc::Ipc {
        hmctr_ipc::Ipc::open_instance(name, &self.instance).unwrap()
    }

    /// Sends a command to the simulator's control socket and returns its answer.
    pub fn sim_control(&self, command: &str) -> String {
        sim_ask(&self.dir.join("minimaster.ctl"), command)
    }

    /// The LCD as the simulator shows it.
    pub fn lcd(&self) -> String {
        self.sim_control("screen")
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("reader.log")).unwrap_or_default()
    }
}

impl Drop for MasterLab {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The two figures of `hmctl demo`'s "[demo] assist deviation" line, in mm: how far the tool
/// left the cutting plane, and how far the operator's own motion would have taken it. Asserts
/// that the operator swept across the plane (over 10 mm) and that the assist held the tool
/// to under a third of that.
pub fn assert_assist_held(deviation_line: &str) -> (f64, f64) {
    let mm: Vec<f64> = deviation_line
        .split_whitespace()
        .filter_map(|w| w.parse::<f64>().ok())
        .collect();
    let [tool, operator] = mm[..] else {
        panic!("not a deviation line: {deviation_line}")
    };
    assert!(
        operator > 10.0,
        "the operator barely moved across the plane: {deviation_line}"
    );
    assert!(tool * 3.0 < operator, "{deviation_line}");
    (tool, operator)
}
