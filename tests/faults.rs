//! Fault injection on the real lab (issue #13): the servo's timing is measured while every
//! other process is killed, stopped and starved, and the plan still runs to its end, each
//! step exactly once. `scripts/soak.sh` runs the storm long, with more faults and a seed.
//!
//! Knobs (the soak sets them): `HMCTR_FAULTS` faults of each kind per process (default 1),
//! `HMCTR_FAULT_SEED` the seed of their moments (default: from the clock; always printed).

use std::process::Command;
use std::time::{Duration, Instant};

use hmctr_system_tests::servo_watch::{ServoWatch, Window, HOST_PERIOD_NS};
use hmctr_system_tests::{bin_path, config_dir, member_pid, unique_instance, Proc};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use shared_types::monotonic_ns;

use crate::estop_latency;

/// The processes that may die beside the servo: everything but the servo and the simulated
/// hardware.
const VICTIMS: [&str; 5] = [
    "hmctr-minimaster",
    "hmctr-assist",
    "hmctr-executive",
    "hmctr-sensor-head",
    "hmctr-autoscan",
];

/// A running `hmctl record`, killed and stopped as the lab's processes are (the test starts it
/// again a second after a kill, as its operator would).
const RECORDER: &str = "hmctl record";

/// The serial lines' simulators and what they are sent: a burst of random bytes, or replies
/// cut short.
const LINES: [&str; 2] = ["titan.ctl", "minimaster.ctl"];

/// B-14's steps (step 8 of the seed's plan is commented out).
fn b14_steps() -> Vec<u32> {
    (1..=24).filter(|n| *n != 8).collect()
}

/// `hmctl` with `args` in lab `instance`, as a [`Proc`].
fn hmctl(instance: &str, name: &str, args: &[&str]) -> Proc {
    let mut cmd = Command::new(bin_path("hmctl"));
    cmd.args(args)
        .env(hmctr_ipc::INSTANCE_ENV, instance)
        .env("HMCTR_CONFIG_DIR", config_dir());
    Proc::spawn(name, cmd)
}

/// A number that follows `label` in `line` ("link losses 0" → 0).
fn count_after(line: &str, label: &str) -> u64 {
    let at = line
        .find(label)
        .unwrap_or_else(|| panic!("no {label:?} in {line}"));
    line[at + label.len()..]
        .split(|c: char| !c.is_ascii_digit())
        .find(|w| !w.is_empty())
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no number after {label:?} in {line}"))
}

/// Every B-14 step issued and completed exactly once, in order, by the journal in `run`.
fn assert_each_step_once(run: &std::path::Path, output: &str) {
    let journal = hmctr_executive::journal::Journal::load(&run.join("state"))
        .unwrap()
        .expect("the demo's journal");
    assert_eq!(journal.issued, b14_steps(), "issued\n{output}");
    assert_eq!(journal.completed, b14_steps(), "completed\n{output}");
}

/// A run directory removed at the end (`hmctl up` and `demo` keep theirs for the logs), or
/// kept, and named, when the test fails: the lab's logs are what a failure is read from.
struct RunDir(std::path::PathBuf);
impl RunDir {
    fn of(instance: &str) -> RunDir {
        RunDir(std::env::temp_dir().join(format!("hmctr-{instance}")))
    }
}
impl Drop for RunDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("the lab's logs are kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// One fault: at `at` after the storm starts, `kind` to `target`.
#[derive(Clone, Debug)]
struct Fault {
    at: Duration,
    target: &'static str,
    kind: FaultKind,
    /// Whether it found its target (a process still restarting from the last is waited for).
    done: bool,
    /// For a kill: whether `hmctl status` (and the mini-master's LCD, unless the reader was
    /// the one killed) named the process as down before it was back.
    told: Option<Told>,
}

#[derive(Clone, Copy, Debug)]
enum FaultKind {
    Kill,
    /// SIGSTOP, then SIGCONT this much later.
    Stop(Duration),
    /// Random bytes on the arm's / the master's serial line (the simulator sends them).
    Garbage,
    /// Replies cut short on that line (the simulator sends the first half of each).
    Truncate,
}

/// `per` kills and `per` stops of each victim and of a running recorder, and `per` bursts of
/// garbage and of truncated replies on each serial line, at seeded random moments within
/// `span`.
fn plan_storm(seed: u64, per: usize, span: Duration) -> Vec<Fault> {
    let mut rng = hmctr_sim::rng::Rng::from_seed(seed);
    let mut faults = Vec::new();
    let mut add = |rng: &mut hmctr_sim::rng::Rng, target: &'static str, kind: FaultKind| {
        faults.push(Fault {
            at: Duration::from_millis(rng.next_u64() % span.as_millis() as u64),
            target,
            kind,
            done: false,
            told: None,
        })
    };
    for target in VICTIMS.iter().chain(&[RECORDER]) {
        for _ in 0..per {
            add(&mut rng, target, FaultKind::Kill);
            let stopped = Duration::from_millis(300 + rng.next_u64() % 1700);
            add(&mut rng, target, FaultKind::Stop(stopped));
        }
    }
    for target in LINES {
        for _ in 0..per {
            add(&mut rng, target, FaultKind::Garbage);
            add(&mut rng, target, FaultKind::Truncate);
        }
    }
    faults.sort_by_key(|f| f.at);
    faults
}

/// `hmctl record` in the storm: its files, and the windows (CLOCK_MONOTONIC ns) in which it
/// was stopped, or dead until started again.
struct Recorder {
    instance: String,
    dir: std::path::PathBuf,
    proc: Option<Proc>,
    files: Vec<std::path::PathBuf>,
    blind: Vec<(u64, u64)>,
    /// When the running recorder was started.
    spawned_ns: u64,
    /// Recorders killed before they had created their files (`hmctl record` records from
    /// then on, and says so): they recorded nothing.
    killed_starting: Vec<std::path::PathBuf>,
}

impl Recorder {
    fn start(instance: &str, dir: &std::path::Path) -> Recorder {
        let mut r = Recorder {
            instance: instance.into(),
            dir: dir.into(),
            proc: None,
            files: Vec::new(),
            blind: Vec::new(),
            spawned_ns: 0,
            killed_starting: Vec::new(),
        };
        r.spawn();
        r
    }

    fn spawn(&mut self) {
        let file = self.dir.join(format!("storm-{}.rec", self.files.len() + 1));
        let path = file.to_string_lossy().into_owned();
        self.spawned_ns = monotonic_ns();
        self.proc = Some(hmctl(&self.instance, "hmctl-record", &["record", &path]));
        self.files.push(file);
    }

    fn kill(&mut self) -> bool {
        let t0 = monotonic_ns();
        let Some(mut p) = self.proc.take() else {
            return false;
        };
        let recording = p.lines_so_far().iter().any(|l| l.starts_with("recording "));
        p.signal(Signal::SIGKILL);
        let _ = p.wait_exit(Duration::from_secs(10));
        // Killed while it was starting: it recorded nothing, from its start.
        let from = if recording {
            t0
        } else {
            self.killed_starting.extend(self.files.last().cloned());
            self.spawned_ns
        };
        std::thread::sleep(Duration::from_secs(1));
        self.spawn();
        self.blind.push((from, monotonic_ns()));
        true
    }

    fn stop(&mut self, d: Duration) -> bool {
        let Some(p) = &self.proc else { return false };
        let t0 = monotonic_ns();
        p.signal(Signal::SIGSTOP);
        std::thread::sleep(d);
        p.signal(Signal::SIGCONT);
        self.blind.push((t0, monotonic_ns()));
        true
    }

    /// Stops the recorder as Ctrl-C does; it must end cleanly. As a person would, only once
    /// it is recording (its file there): a Ctrl-C while it starts, before its handler is
    /// installed, ends it by the signal — the CI's storm, whose last fault may be a recorder
    /// kill, hit that.
    fn finish(&mut self) -> Option<i32> {
        let mut p = self.proc.take()?;
        let file = self.files.last().cloned()?;
        hmctr_system_tests::eventually(Duration::from_secs(20), "the last recorder's file", || {
            file.exists().then_some(())
        });
        p.signal(Signal::SIGINT);
        p.wait_exit(Duration::from_secs(10))
    }
}

/// How the operator heard of a kill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Told {
    /// `hmctl status` named the process as down, and so did the LCD (but for the reader,
    /// whose screen it is).
    Yes,
    /// The LCD named it; by the time `hmctl status` took its census (hmctl itself starting on
    /// the loaded host) the lab had started the process again, and status found it alive.
    BackBeforeStatus,
    No,
}

/// Whether `hmctl status` names `binary` as down now, and (for any process but the reader,
/// whose screen it is) the mini-master's LCD too, within its census period and a render.
fn told_down(instance: &str, run: &std::path::Path, binary: &str) -> Told {
    let mut status = hmctl(instance, "hmctl-status", &["status", "--json"]);
    let short = hmctr_ipc::liveness::ALL
        .iter()
        .find(|p| p.binary == binary)
        .map(|p| p.short)
        .expect("a lab process");
    let lcd = binary == "hmctr-minimaster"
        || (0..20).any(|_| {
            std::thread::sleep(Duration::from_millis(50));
            hmctr_system_tests::sim_ask(&run.join("minimaster.ctl"), "screen")
                .lines()
                .any(|l| l.trim_start().starts_with("DOWN:") && l.contains(short))
        });
    let _ = status.wait_exit(Duration::from_secs(10));
    let json = status.lines_so_far().join("\n");
    let named = json.contains(&format!("\"process\":\"{binary}\""));
    let key = binary.trim_start_matches("hmctr-");
    let alive_again = serde_json::from_str::<serde_json::Value>(&json)
        .is_ok_and(|v| v["services"][key]["alive"] == true);
    match (lcd, named, alive_again) {
        (true, true, _) => Told::Yes,
        (true, false, true) => Told::BackBeforeStatus,
        _ => Told::No,
    }
}

/// Plays `faults` on lab `instance` (run directory `run`) and its `recorder`, if it has one
/// (else the recorder's faults are not played), from now; stops
/// early when `until` says so. Returns them with `done` and `told` set.
fn play_storm(
    instance: &str,
    run: &std::path::Path,
    mut recorder: Option<&mut Recorder>,
    mut faults: Vec<Fault>,
    until: &dyn Fn() -> bool,
) -> Vec<Fault> {
    let t0 = Instant::now();
    for f in &mut faults {
        while t0.elapsed() < f.at {
            if until() {
                return faults;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let line = |command: &str| {
            let sock = std::os::unix::net::UnixDatagram::unbound().unwrap();
            sock.send_to(command.as_bytes(), run.join(f.target)).is_ok()
        };
        match f.kind {
            FaultKind::Garbage => {
                f.done = line("garbage 4096");
                continue;
            }
            FaultKind::Truncate => {
                f.done = line("truncate 10");
                continue;
            }
            _ if f.target == RECORDER => {
                f.done = match (f.kind, recorder.as_deref_mut()) {
                    (FaultKind::Kill, Some(r)) => r.kill(),
                    (FaultKind::Stop(d), Some(r)) => r.stop(d),
                    _ => false,
                };
                continue;
            }
            _ => {}
        }
        // A process killed a moment ago is restarting: wait for it (the lab's restart delay
        // is 1 s).
        let deadline = Instant::now() + Duration::from_secs(10);
        let pid = loop {
            match member_pid(instance, f.target) {
                Some(p) => break Some(p),
                None if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
                None => break None,
            }
        };
        let Some(pid) = pid else { continue };
        match f.kind {
            FaultKind::Kill => {
                f.done = kill(pid, Signal::SIGKILL).is_ok();
                f.told = Some(told_down(instance, run, f.target));
            }
            FaultKind::Stop(d) => {
                f.done = kill(pid, Signal::SIGSTOP).is_ok();
                std::thread::sleep(d);
                let _ = kill(pid, Signal::SIGCONT);
            }
            _ => unreachable!(),
        }
    }
    faults
}

/// The servo's state as `recorder` recorded it across its files: each file reads (a killed
/// recorder's may end in a cut record, nothing else), and every gap in the servo's `seq`
/// lies in a window where the recorder was stopped or dead (from a second before, the
/// samples it had buffered, to two seconds after). Returns the samples and the gaps.
fn assert_recorded_without_gaps(recorder: &Recorder, report: &str) -> (u64, u64) {
    let mut stamps: Vec<(u64, u64)> = Vec::new();
    for (k, file) in recorder.files.iter().enumerate() {
        if recorder.killed_starting.contains(file) && !file.exists() {
            continue;
        }
        let rec = hmctr_record::Recording::load(file)
            .unwrap_or_else(|e| panic!("recording {} unreadable: {e}\n{report}", file.display()));
        let last = k + 1 == recorder.files.len();
        assert!(
            !(last && rec.truncated),
            "{}: the recording Ctrl-C ended is cut short\n{report}",
            file.display()
        );
        let servo = rec.samples::<shared_types::ServoState>().unwrap();
        stamps.extend(servo.iter().map(|(_, s)| (s.seq, s.stamp_ns)));
    }
    stamps.sort_unstable();
    stamps.dedup_by_key(|s| s.0);
    assert!(
        stamps.len() > 10_000,
        "{} servo samples recorded\n{report}",
        stamps.len()
    );
    let mut gaps = 0;
    for w in stamps.windows(2) {
        let ((sa, ta), (sb, tb)) = (w[0], w[1]);
        if sb == sa + 1 {
            continue;
        }
        gaps += 1;
        let explained = recorder
            .blind
            .iter()
            .any(|(s, e)| ta + 1_100_000_000 >= *s && tb <= e + 2_000_000_000);
        assert!(
            explained,
            "the recording lost servo samples {}..{} ({:.1} ms) with the recorder running \
             (its faults: {:?})\n{report}",
            sa + 1,
            sb - 1,
            (tb - ta) as f64 / 1e6,
            recorder.blind
        );
    }
    (stamps.len() as u64, gaps)
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The design's promise, measured: B-14 runs through the lab while every process but the
/// servo (and the simulated hardware) is SIGKILLed and SIGSTOPped at seeded random moments,
/// and both serial lines get bursts of garbage. The plan finishes, each step exactly once; the
/// arm link never drops; the servo's timing under the storm stays within its own no-fault
/// baseline of the same run plus the host's stalls that a cyclictest thread beside it saw.
#[test]
fn the_demo_finishes_through_kills_and_stops_of_every_process_but_the_servo() {
    let per: usize = env_or("HMCTR_FAULTS", 1);
    let seed: u64 = env_or("HMCTR_FAULT_SEED", monotonic_ns() % 1_000_000);
    println!(
        "storm: {per} of each fault per process, seed {seed} (HMCTR_FAULT_SEED={seed} replays it)"
    );
    let instance = unique_instance("storm");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let run = RunDir::of(&instance);
    let script = config_dir().join("operator/b14.txt");
    let script = script.to_string_lossy();
    let mut up = hmctl(
        &instance,
        "hmctl-up",
        &["up", "--operator", &script, "--time-scale", "0.05"],
    );
    up.wait_line("[lab] up", Duration::from_secs(90));
    let watch = ServoWatch::start(&instance);
    // The baseline: the same lab, the same minute, no fault.
    let b0 = monotonic_ns();
    std::thread::sleep(Duration::from_secs(10));
    let b1 = monotonic_ns();

    let demo_done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let storm = {
        let (instance, run, done) = (instance.clone(), run.0.clone(), demo_done.clone());
        let faults = plan_storm(seed, per, Duration::from_secs(45 * per as u64));
        std::thread::spawn(move || {
            let mut recorder = Recorder::start(&instance, &run);
            let faults = play_storm(&instance, &run, Some(&mut recorder), faults, &|| {
                done.load(std::sync::atomic::Ordering::Relaxed)
            });
            let clean = recorder.finish();
            (faults, recorder, clean)
        })
    };
    // Demos back to back until the storm has played out (one with the CI's few faults).
    let s0 = monotonic_ns();
    let (mut demos, mut pauses, mut outputs) = (0u32, 0u64, String::new());
    loop {
        let mut demo = hmctl(&instance, "hmctl-demo", &["demo"]);
        let summary = demo.wait_line("[demo] summary:", Duration::from_secs(600));
        let exit = demo.wait_exit(Duration::from_secs(30));
        let output = demo.lines_so_far().join("\n");
        demos += 1;
        let context = format!("demo {demos}, seed {seed}:\n{output}");
        assert_eq!(exit, Some(0), "{context}");
        assert_eq!(count_after(&summary, "link losses "), 0, "{context}");
        assert!(summary.contains("23 plan steps"), "{context}");
        // The operator's assist definition outlived any executive restart.
        assert!(output.contains("step 18  teleop with assist"), "{context}");
        assert_each_step_once(&run.0, &context);
        pauses += count_after(&summary, "pauses ");
        outputs += &format!("--- demo {demos} ---\n{output}\n");
        if storm.is_finished() {
            break;
        }
    }
    demo_done.store(true, std::sync::atomic::Ordering::Relaxed);
    let s1 = monotonic_ns();
    let (faults, recorder, recorder_exit) = storm.join().unwrap();
    // A second baseline after the storm, the lab idle again as before it: the servo is held
    // to the quieter of the two (the stricter bound), so a host disturbance in one window
    // neither hides nor invents a change.
    std::thread::sleep(Duration::from_secs(2));
    let a0 = monotonic_ns();
    std::thread::sleep(Duration::from_secs(10));
    let a1 = monotonic_ns();
    std::thread::sleep(Duration::from_millis(1100));
    let (before, after) = (watch.window(b0, b1), watch.window(a0, a1));
    println!(
        "baselines: before the storm p99.9 {:.1} µs (host {:.1} µs), after it {:.1} µs (host {:.1} µs)",
        before.p999_ns as f64 / 1e3,
        before.host_p999_ns as f64 / 1e3,
        after.p999_ns as f64 / 1e3,
        after.host_p999_ns as f64 / 1e3
    );
    let baseline = if after.p999_ns < before.p999_ns {
        after
    } else {
        before
    };
    let stormy = watch.window(s0, s1);
    drop(watch);

    let injected: Vec<&Fault> = faults.iter().filter(|f| f.done).collect();
    let mut table = String::from("process              kills  stops  garbage  truncated\n");
    for target in VICTIMS.iter().chain(&[RECORDER]).chain(&LINES) {
        let n = |k: fn(&FaultKind) -> bool| {
            injected
                .iter()
                .filter(|f| f.target == *target && k(&f.kind))
                .count()
        };
        table += &format!(
            "{target:<20} {:>5}  {:>5}  {:>7}  {:>9}\n",
            n(|k| matches!(k, FaultKind::Kill)),
            n(|k| matches!(k, FaultKind::Stop(_))),
            n(|k| matches!(k, FaultKind::Garbage)),
            n(|k| matches!(k, FaultKind::Truncate)),
        );
    }
    let report = format!(
        "seed {seed}: {} faults in {demos} B-14 runs, each step of each run exactly once, {pauses} pauses, 0 link losses\n{table}\
         servo    window   late cycles  p99.9 µs  max µs  host stalls  host p99.9 µs\n\
         baseline {:6.1} s {:>11}  {:>8.1}  {:>6.1}  {:>11}  {:>13.1}\n\
         storm    {:6.1} s {:>11}  {:>8.1}  {:>6.1}  {:>11}  {:>13.1}\n",
        injected.len(),
        baseline.seconds,
        baseline.late_cycles,
        baseline.p999_ns as f64 / 1e3,
        baseline.max_ns as f64 / 1e3,
        baseline.host_stalls,
        baseline.host_p999_ns as f64 / 1e3,
        stormy.seconds,
        stormy.late_cycles,
        stormy.p999_ns as f64 / 1e3,
        stormy.max_ns as f64 / 1e3,
        stormy.host_stalls,
        stormy.host_p999_ns as f64 / 1e3,
    );
    let kills = injected.iter().filter(|f| f.told.is_some()).count();
    let untold: Vec<&&Fault> = injected
        .iter()
        .filter(|f| f.told == Some(Told::No))
        .collect();
    let back = injected
        .iter()
        .filter(|f| f.told == Some(Told::BackBeforeStatus))
        .count();
    let report = format!(
        "{report}the operator was told of {} of {kills} kills while the process was down \
         ({back} of them on the LCD alone: the process was back before `hmctl status` looked)\n",
        kills - untold.len()
    );
    println!("{report}");
    let report = format!("{report}{outputs}");
    assert!(untold.is_empty(), "not told of {untold:?}\n{report}");
    assert_eq!(
        recorder_exit,
        Some(0),
        "the last recorder's Ctrl-C\n{report}"
    );
    let (recorded, gaps) = assert_recorded_without_gaps(&recorder, &report);
    println!(
        "recorded {recorded} servo samples in {} files, {gaps} gaps, each in a recorder fault; \
         {} recorders killed while starting (before they had created their files)",
        recorder.files.len(),
        recorder.killed_starting.len()
    );
    assert!(
        injected.len() >= faults.len() / 2,
        "the storm ended before most of its faults: {report}"
    );
    // Every pause has a cause among the faults (an executive that restarts comes back paused).
    assert!(pauses <= injected.len() as u64, "{report}");
    // The scripted operator pressed Next again only for presses a fault lost: a few per
    // reader or executive fault at most (one every 3 s while it is down or stopped).
    let status = hmctr_system_tests::sim_ask(&run.0.join("minimaster.ctl"), "status");
    let repeats = count_after(&status, "key_repeats=");
    let lossy = injected
        .iter()
        .filter(|f| matches!(f.target, "hmctr-minimaster" | "hmctr-executive"))
        .count() as u64;
    println!("the scripted operator pressed a key again {repeats} times ({lossy} reader and executive faults)");
    assert!(
        repeats <= 3 * lossy,
        "{repeats} repeats for {lossy} faults\n{report}"
    );
    assert_servo_unmoved(&baseline, &stormy, &report);
    drop(up);
}

/// A p99.9 wake-up lateness below a tenth of the servo's period cannot delay a cycle: under
/// it the suite does not compare (this VM's quiet baselines range 31–163 µs from run to run,
/// and a loaded sibling vCPU doubles the lower ones; the soak's table reports every ratio).
const P999_FLOOR_NS: f64 = 100_000.0;

/// The servo under faults against its own baseline of the same run: late cycles at most the
/// baseline's rate plus the host's own stalls in the window. p99.9 lateness at most the
/// largest of: 1.2× the baseline's, scaled by how much the host itself (the cyclictest thread
/// beside the servo) got worse in the window, if it did; what the host thread itself saw in the
/// window plus its own wake-up spacing (a stall that delays the servo, above it on the CPU, by
/// L delays one of its wake-ups by at least L − a quarter period); and [`P999_FLOOR_NS`]. What
/// the host does to every thread on the CPU is the host's; what it does to the servo alone
/// (a lock, a page fault, a blocking call on the servo's thread) is a failure.
fn assert_servo_unmoved(baseline: &Window, stormy: &Window, report: &str) {
    let expected_late =
        (baseline.late_cycles as f64 / baseline.seconds * stormy.seconds).ceil() as u64;
    assert!(
        stormy.late_cycles <= expected_late + stormy.host_stalls,
        "late cycles: {} under faults against {} expected from the baseline + {} host stalls\n{report}",
        stormy.late_cycles,
        expected_late,
        stormy.host_stalls
    );
    let host_worse = (stormy.host_p999_ns as f64 / baseline.host_p999_ns.max(1) as f64).max(1.0);
    let scaled = baseline.p999_ns as f64 * 1.2 * host_worse;
    let beside = (stormy.host_p999_ns as u64 + HOST_PERIOD_NS) as f64;
    let bound = scaled.max(beside).max(P999_FLOOR_NS);
    assert!(
        (stormy.p999_ns as f64) <= bound,
        "p99.9 lateness {:.1} µs under faults against {:.1} µs allowed (1.2 × the baseline's × \
         {host_worse:.2}, the host's own change, {:.1} µs; the host thread's own {:.1} µs + a \
         quarter period)\n{report}",
        stormy.p999_ns as f64 / 1e3,
        bound / 1e3,
        scaled / 1e3,
        stormy.host_p999_ns as f64 / 1e3,
    );
}

/// The e-stop at the wire (issue #13) while every process but the servo is killed and stopped
/// and the serial lines are garbled: no e-stop is lost or stuck (each reaches the arm's pty
/// within 50 ms, as alone: `servo::the_estop_reaches_the_wire_within_a_bound`), measured
/// against trials in the same lab before the storm. The goal, p99 under 2 ms, is the figure
/// the soak prints (`scripts/soak.sh`, BENCHMARKS.md), not a timed bound on this shared host.
#[test]
fn the_estop_reaches_the_wire_through_the_storm() {
    let per: usize = env_or("HMCTR_FAULTS", 1);
    let seed: u64 = env_or("HMCTR_FAULT_SEED", monotonic_ns() % 1_000_000);
    println!("e-stop storm: {per} of each fault per process, seed {seed}");
    let instance = unique_instance("estopstorm");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let run = RunDir::of(&instance);
    let mut up = hmctl(&instance, "hmctl-up", &["up"]);
    up.wait_line("[lab] up", Duration::from_secs(90));
    let ipc = hmctr_ipc::Ipc::open_instance("estop_storm_test", &instance).unwrap();
    let mut bench =
        estop_latency::EstopBench::new(&ipc, &run.0.join("titan.ctl"), Duration::from_secs(2))
            .unwrap();
    let quiet = bench.run(200).unwrap();
    let storm = {
        let (instance, dir) = (instance.clone(), run.0.clone());
        let faults = plan_storm(seed, per, Duration::from_secs(15 * per as u64));
        std::thread::spawn(move || play_storm(&instance, &dir, None, faults, &|| false))
    };
    let stormy = bench.run_while(|| !storm.is_finished()).unwrap();
    let faults = storm.join().unwrap();
    let injected = faults.iter().filter(|f| f.done).count();
    let report = format!(
        "seed {seed}, {injected} faults\nquiet: {quiet}\nstorm: {stormy}\n{}",
        up.lines_so_far().join("\n")
    );
    println!("{report}");
    assert!(injected >= faults.len() / 2, "{report}");
    for run in [&quiet, &stormy] {
        assert_eq!(run.timeouts, 0, "{report}");
        // Nor an e-stop the servo latched on its own (truncated replies around a reset).
        assert_eq!(run.braked_before, 0, "{report}");
        assert!(
            run.latencies_ns
                .iter()
                .all(|ns| (1..50_000_000).contains(ns)),
            "{report}"
        );
    }
    assert!(stormy.latencies_ns.len() >= 100, "{report}");
    drop(up);
}

/// What a SIGKILLed process held in iceoryx2 (its node, its publisher's shared memory) stays
/// behind until the next process of its lab opens a node: then it is removed, so a lab whose
/// processes are killed again and again does not fill `/dev/shm` (issue #13), and nothing is
/// left when the last one is gone and the instance's files are removed.
#[test]
fn a_sigkilled_process_leaves_iceoryx2_files_that_its_restart_removes() {
    let instance = unique_instance("reap");
    let files = hmctr_ipc::InstanceFiles::new(&instance);
    let peer = || {
        let mut cmd = Command::new(bin_path("hmctr-test-peer"));
        cmd.args(["twist", "0", "0", "0", "0", "0", "0"])
            .env(hmctr_ipc::INSTANCE_ENV, &instance);
        let mut p = Proc::spawn("hmctr-test-peer", cmd);
        p.wait_line("READY", Duration::from_secs(10));
        p
    };
    let dead = |nodes: &[hmctr_ipc::NodeInfo]| {
        nodes
            .iter()
            .filter(|n| n.state == hmctr_ipc::NodeLiveness::Dead)
            .count()
    };
    let mut first = peer();
    let running: Vec<_> = hmctr_ipc::instance_files(&instance);
    assert!(!running.is_empty());
    first.signal(Signal::SIGKILL);
    first.wait_exit(Duration::from_secs(5));
    // Left behind: the killed process cannot clean, and nothing else has looked.
    let left = hmctr_ipc::instance_files(&instance);
    assert_eq!(left.len(), running.len(), "{left:?}");
    assert_eq!(dead(&hmctr_ipc::nodes(&instance).unwrap()), 1);

    // Its restart removes them: the same number of files as one running process holds, none
    // of the dead one's own (its node and its publisher's segment have ids of their own).
    let mut second = peer();
    let after = hmctr_ipc::instance_files(&instance);
    assert_eq!(dead(&hmctr_ipc::nodes(&instance).unwrap()), 0);
    assert_eq!(after.len(), running.len(), "{running:?}\n{after:?}");
    let shared: Vec<_> = running.iter().filter(|f| after.contains(f)).collect();
    assert!(
        shared.len() < running.len(),
        "nothing of the dead process was removed: {shared:?}"
    );
    second.signal(Signal::SIGKILL);
    second.wait_exit(Duration::from_secs(5));
    drop(files);
    assert_eq!(
        hmctr_ipc::instance_files(&instance),
        Vec::<std::path::PathBuf>::new()
    );
}

/// Perception beside the servo (issues #12, #13): a multi-view scan running flat out on the
/// autoscan's threads, then a scan SIGKILLed midway, change nothing the servo measures beyond
/// its own no-scan baseline of the same run (and the host's stalls); the killed autoscan comes
/// back, says no scan runs, and scans again to the end.
#[test]
fn a_scan_flat_out_and_one_killed_midway_leave_the_servo_as_it_was() {
    use shared_types::{AutoscanState, ScanStage};
    let instance = unique_instance("scanfault");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let run = RunDir::of(&instance);
    let mut up = hmctl(&instance, "hmctl-up", &["up"]);
    up.wait_line("[lab] up", Duration::from_secs(90));
    let ipc = hmctr_ipc::Ipc::open_instance("scan_fault_test", &instance).unwrap();
    let mut state = ipc.subscriber::<AutoscanState>().unwrap();
    let watch = ServoWatch::start(&instance);
    let b0 = monotonic_ns();
    std::thread::sleep(Duration::from_secs(10));
    let b1 = monotonic_ns();

    // Four views over the table and its pipes, aimed as the head's true geometry says.
    let head = hmctr_sim::head::HeadConfig::load(&config_dir().join("sim-head.toml"))
        .unwrap()
        .true_geometry();
    let mut args: Vec<String> = vec!["scan".into(), "start".into()];
    for (x, y) in [(1.45, -0.3), (1.45, 0.3), (1.65, -0.45), (1.55, 0.0)] {
        let a = head
            .aim_at(&nalgebra::Point3::new(x, y, 0.9))
            .expect("the table is in reach");
        args.extend([
            "--view".into(),
            format!("{:.2}", a.pan.to_degrees()),
            format!("{:.2}", a.tilt.to_degrees()),
        ]);
    }
    args.extend(["--part", "tee", "3", "--no-wait"].map(String::from));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let scan = |state: &mut hmctr_ipc::TopicSubscriber<AutoscanState>| {
        let mut start = hmctl(&instance, "hmctl-scan", &args);
        let line = start.wait_line("scan ", Duration::from_secs(30));
        assert_eq!(start.wait_exit(Duration::from_secs(10)), Some(0), "{line}");
        let id = count_after(&line, "scan ");
        hmctr_system_tests::eventually(Duration::from_secs(30), "the scan to start", || {
            state
                .latest(monotonic_ns())
                .filter(|l| l.sample.scan_id == id)
                .map(|_| id)
        })
    };
    let stage = |state: &mut hmctr_ipc::TopicSubscriber<AutoscanState>, id: u64| {
        state
            .latest(monotonic_ns())
            .filter(|l| l.sample.scan_id == id)
            .and_then(|l| ScanStage::from_u8(l.sample.stage))
    };

    // Flat out: four full views ranged, fused and searched on every thread it has.
    let f0 = monotonic_ns();
    let first = scan(&mut state);
    let end = hmctr_system_tests::eventually(Duration::from_secs(400), "the scan to end", || {
        stage(&mut state, first).filter(|s| *s as u8 >= ScanStage::Done as u8)
    });
    let f1 = monotonic_ns();
    assert_eq!(end, ScanStage::Done, "scan {first} ended {end:?}");

    // Killed midway, while it ranges or merges.
    let k0 = monotonic_ns();
    let id = scan(&mut state);
    hmctr_system_tests::eventually(Duration::from_secs(120), "the scan to range", || {
        stage(&mut state, id).filter(|s| matches!(s, ScanStage::Ranging | ScanStage::Merging))
    });
    let pid = member_pid(&instance, "hmctr-autoscan").expect("the autoscan runs");
    kill(pid, Signal::SIGKILL).unwrap();
    let back = hmctr_system_tests::eventually(Duration::from_secs(30), "a new autoscan", || {
        member_pid(&instance, "hmctr-autoscan").filter(|p| *p != pid)
    });
    // The new one knows of no scan in progress, and scans again to the end.
    hmctr_system_tests::eventually(Duration::from_secs(30), "the new autoscan's state", || {
        state
            .latest(monotonic_ns())
            .filter(|l| l.fresh && l.sample.stage != ScanStage::Ranging as u8)
            .filter(|l| l.sample.stage != ScanStage::Merging as u8)
    });
    let again = scan(&mut state);
    let end = hmctr_system_tests::eventually(Duration::from_secs(400), "the scan to end", || {
        stage(&mut state, again).filter(|s| *s as u8 >= ScanStage::Done as u8)
    });
    assert_eq!(
        end,
        ScanStage::Done,
        "scan {again} after the restart ({back}) ended {end:?}"
    );
    let k1 = monotonic_ns();
    // Nothing the killed process wrote is corrupt: the new one took the library from its
    // cache as it was (none rebuilt), and each finished scan's merged surface reads.
    let log = std::fs::read_to_string(run.0.join("hmctr-autoscan.log")).unwrap_or_default();
    assert!(
        log.contains(": cached"),
        "the library was not taken from its cache\n{log}"
    );
    assert!(!log.contains("unusable"), "{log}");
    for scan in [first, again] {
        let ply = run.0.join("autoscan").join(format!("scan-{scan}.ply"));
        let bytes = std::fs::read(&ply).unwrap_or_else(|e| panic!("{}: {e}", ply.display()));
        let mesh = hmctr_surface::ply::read_mesh(&mut bytes.as_slice())
            .unwrap_or_else(|e| panic!("{}: {e}", ply.display()));
        assert!(!mesh.vertices.is_empty(), "{}", ply.display());
    }
    std::thread::sleep(Duration::from_millis(1100));
    let baseline = watch.window(b0, b1);
    let flat_out = watch.window(f0, f1);
    let killed = watch.window(k0, k1);
    let report = format!("baseline {baseline}\nflat out {flat_out}\nkilled   {killed}");
    println!("{report}");
    assert_servo_unmoved(&baseline, &flat_out, &report);
    assert_servo_unmoved(&baseline, &killed, &report);
    drop(up);
}

/// A thread of `pid`: its name, the CPUs it may run on, the CPU it ran on last, and its CPU
/// time so far (clock ticks).
struct Task {
    comm: String,
    allowed: String,
    cpu: usize,
    ticks: u64,
}

fn tasks(pid: Pid) -> Vec<Task> {
    let dir = format!("/proc/{pid}/task");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let status = std::fs::read_to_string(e.path().join("status")).ok()?;
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            // After the name in parentheses: state is field 3, utime 14, stime 15, processor 39.
            let fields: Vec<&str> = stat[stat.rfind(')')? + 2..].split(' ').collect();
            let field = |n: usize| fields.get(n - 3).and_then(|f| f.parse::<u64>().ok());
            Some(Task {
                comm: std::fs::read_to_string(e.path().join("comm"))
                    .ok()?
                    .trim()
                    .into(),
                allowed: status_value(&status, "Cpus_allowed_list")?.to_string(),
                cpu: field(39)? as usize,
                ticks: field(14)? + field(15)?,
            })
        })
        .collect()
}

/// A line's value in a /proc status file.
fn status_value<'a>(status: &'a str, key: &str) -> Option<&'a str> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .map(str::trim)
}

/// The anonymous memory `pid` holds resident, MiB.
fn rss_anon_mib(pid: Pid) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: u64 = status_value(&status, "RssAnon")?
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb >> 10)
}

/// A CPU hog and a memory hog inside the perception process (issue #13), injected into the
/// real autoscan (`HMCTR_INJECT_FAULT`, `hmctr_runtime::fault`), stay inside the limits its
/// unit and the lab file give it: the spinning threads run only on its CPUs, never the
/// servo's, and together never take more than those CPUs; the memory stops at its cap, where
/// the process ends and is started again. The servo measures nothing beyond its baseline.
#[test]
fn a_cpu_hog_and_a_memory_hog_inside_the_autoscan_stay_inside_its_limits() {
    let lab = hmctr_system_tests::lab_file();
    let limits = lab.member("hmctr-autoscan").unwrap().limits.clone();
    let cap_mib = limits.memory_mb.expect("the autoscan has a memory cap");
    let cpus: Vec<String> = limits.cpus.iter().map(|c| c.to_string()).collect();
    assert!(
        !limits.cpus.is_empty() && !limits.cpus.contains(&1),
        "{limits:?}"
    );
    let instance = unique_instance("perchog");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let run = RunDir::of(&instance);
    let mut cmd = Command::new(bin_path("hmctl"));
    cmd.arg("up")
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .env("HMCTR_CONFIG_DIR", config_dir())
        .env(
            hmctr_runtime::fault::ENV,
            "hmctr-autoscan:hog-cpu@20+8,hmctr-autoscan:hog-memory@32",
        );
    let mut up = Proc::spawn("hmctl-up", cmd);
    up.wait_line("[lab] up", Duration::from_secs(90));
    let watch = ServoWatch::start(&instance);
    let b0 = monotonic_ns();
    let pid = member_pid(&instance, "hmctr-autoscan").expect("the autoscan runs");
    let hogs = |pid| -> Vec<Task> {
        tasks(pid)
            .into_iter()
            .filter(|t| t.comm == "hog-cpu")
            .collect()
    };

    // The CPU hog: its threads, where they may run and where they ran, as long as they spin.
    let started = hmctr_system_tests::eventually(Duration::from_secs(40), "the CPU hog", || {
        let h = hogs(pid);
        (h.len() == hmctr_runtime::fault::HOG_THREADS).then_some(h)
    });
    let h0 = monotonic_ns();
    let b1 = h0 - 500_000_000;
    assert!(
        b1 - b0 >= 5_000_000_000,
        "the lab took too long to come up: {:.1} s of baseline before the hog",
        (b1 - b0) as f64 * 1e-9
    );
    let (mut samples, mut last) = (0u32, Vec::new());
    loop {
        let h = hogs(pid);
        if h.is_empty() {
            break;
        }
        for t in &h {
            assert_eq!(
                t.allowed,
                cpus.join(","),
                "a hog thread may run on {}",
                t.allowed
            );
            assert!(
                limits.cpus.contains(&t.cpu),
                "a hog thread ran on CPU {}",
                t.cpu
            );
        }
        samples += 1;
        last = h;
        std::thread::sleep(Duration::from_millis(200));
    }
    let h1 = monotonic_ns();
    let ticks_per_s = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK)
        .unwrap()
        .unwrap() as f64;
    let hog_cpu_s = (last.iter().map(|t| t.ticks).sum::<u64>()
        - started.iter().map(|t| t.ticks).sum::<u64>()) as f64
        / ticks_per_s;
    let span_s = (h1 - h0) as f64 * 1e-9;

    // The memory hog: its resident memory until the process ends at its cap.
    let mut peak_mib = 0;
    let m0 = monotonic_ns();
    let ended = Instant::now() + Duration::from_secs(30);
    while let Some(rss) = rss_anon_mib(pid) {
        peak_mib = peak_mib.max(rss);
        assert!(
            Instant::now() < ended,
            "the memory hog never ended the autoscan ({rss} MiB)"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let back = hmctr_system_tests::eventually(Duration::from_secs(30), "a new autoscan", || {
        member_pid(&instance, "hmctr-autoscan").filter(|p| *p != pid)
    });
    let m1 = monotonic_ns();
    let log = std::fs::read_to_string(run.0.join("hmctr-autoscan.log")).unwrap_or_default();
    let refused = log
        .lines()
        .find_map(|l| l.strip_prefix("HOG_MEMORY_REFUSED "))
        .map(|l| count_after(l, ""));
    std::thread::sleep(Duration::from_millis(1100));
    let baseline = watch.window(b0, b1);
    let cpu_hog = watch.window(h0, h1);
    let memory_hog = watch.window(m0, m1);
    let report = format!(
        "CPU hog: {} threads for {span_s:.1} s took {hog_cpu_s:.1} s of CPU on CPUs {}          ({samples} samples)
memory hog: refused at {refused:?} MiB, {peak_mib} MiB resident at          most, cap {cap_mib} MiB; autoscan {pid} ended, {back} started
         baseline   {baseline}
CPU hog    {cpu_hog}
memory hog {memory_hog}",
        started.len(),
        cpus.join(","),
    );
    println!("{report}");
    assert!(samples >= 3, "{report}");
    // It spun for real, and never on more than its CPUs.
    assert!(hog_cpu_s >= 0.25 * span_s, "{report}");
    assert!(
        hog_cpu_s <= 1.1 * span_s * limits.cpus.len() as f64,
        "{report}"
    );
    assert!(peak_mib <= cap_mib, "{report}");
    // It took memory for real, up to its cap (or another thread met the cap first).
    assert!(
        peak_mib >= cap_mib / 2 || refused.is_some_and(|r| r >= cap_mib / 2),
        "{report}"
    );
    assert_servo_unmoved(&baseline, &cpu_hog, &report);
    assert_servo_unmoved(&baseline, &memory_hog, &report);
    drop(up);
}

/// When the active command source dies — the assist service in assisted teleop, the
/// mini-master reader in plain teleop — the servo sees its input go stale within the
/// configured timeout plus one cycle (and that cycle's own wake-up lateness), then brings the
/// arm to rest: the commanded joint speed never grows again on stale data, and it holds within
/// the stop time.
#[test]
fn the_servo_holds_within_the_staleness_timeout_when_the_command_source_dies() {
    use shared_types::{
        AssistConfig, ControllerMode, ExecutiveMode, FsmState, MotionState, ServoFaults, ServoState,
    };
    let servo_toml: toml::Table =
        toml::from_str(&std::fs::read_to_string(config_dir().join("servo.toml")).unwrap()).unwrap();
    let number = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap();
    let ms = |key: &str| Duration::from_secs_f64(number(&servo_toml["timeouts"][key]) / 1e3);
    let stop_time = Duration::from_secs_f64(number(&servo_toml["motion"]["stop_time_s"]));
    let period = Duration::from_millis(1);

    let mut lab = hmctr_system_tests::ArmLab::start("hold");
    // The operator sweeps the shoulder to and fro for a minute.
    let mut script = String::from("0.0 joints 0 45 -90 45 0 0\n");
    for k in 0..30 {
        let to = if k % 2 == 0 { 52 } else { 38 };
        script += &format!("{}.5 move 2.0 0 {to} -90 45 0 0\n", 2 * k);
    }
    lab.start_master(&script);
    lab.start_assist();
    let ipc = lab.ipc("hold_test");
    let mut config = ipc.publisher::<AssistConfig>().unwrap();
    let mut state = ipc.subscriber::<ServoState>().unwrap();
    // The executive's part: its mode every 20 ms, and PAUSE once to re-arm the servo when it
    // reports not armed (as the executive would pause and the operator continue), counted.
    let (mode_tx, mode_rx) = std::sync::mpsc::channel::<ControllerMode>();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let heartbeat = {
        let ipc = lab.ipc("hold_exec");
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
            let mut servo = ipc.subscriber::<ServoState>().unwrap();
            let (mut want, mut rearms, mut was) = (ControllerMode::Pause, 0u32, false);
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                want = mode_rx.try_iter().last().unwrap_or(want);
                let not_armed = servo.latest(monotonic_ns()).is_some_and(|l| {
                    ServoFaults::from_bits_retain(l.sample.faults).contains(ServoFaults::NOT_ARMED)
                });
                let m = if not_armed && want != ControllerMode::Pause {
                    rearms += u32::from(!was);
                    was = true;
                    ControllerMode::Pause
                } else {
                    was = false;
                    want
                };
                let fsm = FsmState::ManualTeleop as u8;
                let _ = mode.publish(ExecutiveMode {
                    controller_mode: m as u8,
                    fsm_state: fsm,
                    ..Default::default()
                });
                std::thread::sleep(Duration::from_millis(20));
            }
            rearms
        })
    };
    let plane = hmctr_system_tests::cutting_plane_near_home();

    // Kills `victim` once the servo follows in `mode`; returns (kill → stale, the noticing
    // cycle's lateness, stale → holding) and checks the deceleration on the way.
    let mut episode = |mode: ControllerMode, victim: Pid, timeout: Duration| {
        mode_tx.send(mode).unwrap();
        // Following for a while, not for a cycle: a re-arm after the last episode (PAUSE, then
        // the mode again) may still be under way.
        let mut since: Option<Instant> = None;
        hmctr_system_tests::eventually(Duration::from_secs(15), "the servo to follow", || {
            let _ = config.publish(plane);
            let following = state.latest(monotonic_ns()).is_some_and(|l| {
                l.sample.motion == MotionState::Following as u8 && l.sample.mode == mode as u8
            });
            since = if following {
                since.or(Some(Instant::now()))
            } else {
                None
            };
            since
                .filter(|t| t.elapsed() >= Duration::from_millis(300))
                .map(|_| ())
        });
        // Every cycle from here on.
        state.drain(|_| {});
        let killed = monotonic_ns();
        kill(victim, Signal::SIGKILL).unwrap();
        let mut seen: Vec<ServoState> = Vec::new();
        let end = Instant::now() + timeout + stop_time + Duration::from_secs(2);
        // Until at rest after the input went stale: a still master can bring the arm to rest
        // (holding the master's pose) before its input is stale.
        let stale_fault = |s: &ServoState| {
            ServoFaults::from_bits_retain(s.faults).contains(ServoFaults::SOURCE_STALE)
        };
        while Instant::now() < end {
            state.drain(|s| seen.push(*s));
            if seen.iter().any(stale_fault)
                && seen
                    .last()
                    .is_some_and(|s| s.motion == MotionState::Holding as u8)
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let stale = seen.iter().position(stale_fault).unwrap_or_else(|| {
            let trace: Vec<String> = seen
                .iter()
                .take(400)
                .map(|s| format!("{}:{}/{}/{:#x}", s.seq, s.mode, s.motion, s.faults))
                .collect();
            panic!(
                "{mode:?}: the input never went stale in {} cycles after the kill \
                     (seq:mode/motion/faults {})",
                seen.len(),
                trace.join(" ")
            )
        });
        let noticed = &seen[stale];
        let to_stale = Duration::from_nanos(noticed.stamp_ns.saturating_sub(killed));
        let lateness = Duration::from_nanos(noticed.timing.period_error_ns.max(0) as u64);
        assert!(
            to_stale <= timeout + period + lateness,
            "{mode:?}: stale {to_stale:?} after the kill, timeout {timeout:?} + one cycle + {lateness:?}"
        );
        // From then on the commanded speed only falls, to rest. Per cycle (the servo steps
        // its command by its nominal period; sample stamps jitter with each wake-up), over
        // the cycles between two samples this test saw.
        let speed = |a: &ServoState, b: &ServoState| {
            let cycles = (b.seq - a.seq).max(1) as f64;
            a.q_cmd
                .iter()
                .zip(&b.q_cmd)
                .map(|(x, y)| (y - x).abs() / (cycles * period.as_secs_f64()))
                .fold(0.0, f64::max)
        };
        let after = &seen[stale..];
        let speeds: Vec<f64> = after.windows(2).map(|w| speed(&w[0], &w[1])).collect();
        for (i, w) in speeds.windows(2).enumerate() {
            assert!(
                w[1] <= w[0] * (1.0 + 1e-6) + 1e-7,
                "{mode:?}: commanded speed grew on stale data, cycle {i}: {:.5} → {:.5} rad/s",
                w[0],
                w[1]
            );
        }
        let hold = after
            .iter()
            .find(|s| s.motion == MotionState::Holding as u8)
            .unwrap_or_else(|| panic!("{mode:?}: never came to rest"));
        let to_hold = Duration::from_nanos(hold.stamp_ns - noticed.stamp_ns);
        assert!(
            to_hold <= stop_time + Duration::from_millis(100),
            "{mode:?}: at rest {to_hold:?} after the input went stale (stop time {stop_time:?})"
        );
        println!("{mode:?}: stale {to_stale:?} after the kill (noticing cycle {lateness:?} late), at rest {to_hold:?} later");
    };

    let assist = lab.assist.as_ref().unwrap().pid();
    episode(ControllerMode::Teleopas, assist, ms("twist_ms"));
    lab.start_assist();
    let reader = lab.master.as_ref().unwrap().reader.pid();
    episode(ControllerMode::Teleop, reader, ms("master_ms"));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let rearms = heartbeat.join().unwrap();
    // Re-arming is the executive's job: once at the start and once after each hold; more
    // would be link glitches this test covered up.
    println!("re-armed {rearms} times");
    assert!(rearms <= 3, "re-armed {rearms} times");
}
