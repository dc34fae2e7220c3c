//! The task planner on files and in the lab (issue #14): `hmctl plan make` writes a plan that
//! `plan check` passes, refuses a bad spec without writing, and the plan it made for the
//! mock-up runs end to end in the simulated lab — the saw crossing each pipe at the chosen
//! offset, the assisted cut held on the plane the planner chose.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use hmctr_kinematics::Titan2;
use hmctr_parts::PartList;
use hmctr_plan::Action;
use hmctr_planner::{make, parse_spec, Inputs, PlannerConfig};
use hmctr_system_tests::{bin_path, config_dir};
use nalgebra::{Point3, Vector3};

/// A directory of the test's own, removed when the test ends (also on a panic).
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(hmctr_system_tests::unique_instance(tag));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `hmctl ARGS` with no lab: (exit code, stdout).
fn hmctl_offline(args: &[&str]) -> (i32, String) {
    let out = Command::new(bin_path("hmctl"))
        .args(args)
        .env(
            hmctr_ipc::INSTANCE_ENV,
            hmctr_system_tests::unique_instance("offline"),
        )
        .env("HMCTR_CONFIG_DIR", config_dir())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

/// The servo's `[motion] position_margin_deg`, rad, as `hmctl plan make` reads it.
fn servo_margin() -> f64 {
    let text = std::fs::read_to_string(config_dir().join("servo.toml")).unwrap();
    let servo: toml::Value = toml::from_str(&text).unwrap();
    servo["motion"]["position_margin_deg"]
        .as_float()
        .unwrap()
        .to_radians()
}

fn spec_path() -> PathBuf {
    config_dir().join("plans/mockup-cuts.toml")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn plan_make_writes_a_plan_plan_check_passes_and_refuses_a_bad_spec_without_writing() {
    let dir = Scratch::new("planmake");
    let out = dir.0.join("cuts.plan");
    let (code, text) = hmctl_offline(&["plan", "make", s(&spec_path()), "-o", s(&out)]);
    assert_eq!(code, 0, "{text}");
    assert!(
        text.contains("plan OK") && text.contains("3 cuts, written"),
        "{text}"
    );
    // Each step says what it is for.
    let plan = std::fs::read_to_string(&out).unwrap();
    assert!(
        plan.contains("# cut 1 (part 1 (a 3 in pipe)): cut to the final point"),
        "{plan}"
    );
    let (code, text) = hmctl_offline(&["plan", "check", s(&out)]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("check passed"), "{text}");

    // A spec mistake: named with its line and field; nothing written.
    let bad = dir.0.join("bad.toml");
    let spec = std::fs::read_to_string(spec_path())
        .unwrap()
        .replace("offset_mm = 650", "offset_mm = 1650")
        .replace(
            "../models/mockup.model",
            s(&config_dir().join("models/mockup.model")),
        );
    std::fs::write(&bad, spec).unwrap();
    let refused = dir.0.join("refused.plan");
    let (code, text) = hmctl_offline(&["plan", "make", s(&bad), "-o", s(&refused)]);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("bad.toml:22: cut[2].offset_mm: 1650.0 mm is not inside the pipe"),
        "{text}"
    );
    assert!(text.contains("not written") && !refused.exists(), "{text}");
}

/// How far, at most, the tool point `p` moves when each joint is off by `tol` rad: Σ over
/// the joints of |axis × lever| · tol. The servo calls a move settled within its
/// `settle_tolerance_deg` per joint: this is the position accuracy at `p`.
fn accuracy_at(titan: &Titan2, q: &hmctr_kinematics::Joints, p: &Point3<f64>, tol: f64) -> f64 {
    let frames = titan.frames(q);
    (0..6)
        .map(|i| {
            let z = frames[i].rotation * Vector3::z();
            let o = Point3::from(frames[i].translation.vector);
            z.cross(&(p - o)).norm() * tol
        })
        .sum()
}

#[test]
fn the_plan_made_for_the_mockup_runs_end_to_end_with_the_saw_crossing_each_pipe_at_its_offset() {
    let dir = Scratch::new("planlab");
    let out = dir.0.join("cuts.plan");
    let (code, text) = hmctl_offline(&["plan", "make", s(&spec_path()), "-o", s(&out)]);
    assert_eq!(code, 0, "{text}");

    let instance = hmctr_system_tests::unique_instance("planlab");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let mut demo = Command::new(bin_path("hmctl"));
    demo.args(["demo", "--plan", s(&out), "--operator"])
        .arg(config_dir().join("operator/episodes.txt"))
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .env("HMCTR_CONFIG_DIR", config_dir());
    let mut demo = hmctr_system_tests::Proc::spawn("hmctl-demo", demo);
    let summary = demo.wait_line("[demo] summary:", Duration::from_secs(400));
    let dev = demo.wait_line("[demo] assist deviation", Duration::from_secs(10));
    let exit = demo.wait_exit(Duration::from_secs(30));
    let lines = demo.lines_so_far();
    let all = lines.join("\n");
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("hmctr-{instance}")));
    assert_eq!(exit, Some(0), "{all}");
    assert!(summary.contains("30 plan steps"), "{all}");
    assert!(
        summary.contains("e-stop clear") && summary.contains("link losses 0,"),
        "{all}"
    );
    assert!(summary.contains("pauses 0,"), "{all}");

    // The planner's plan, as the test reads it: which steps end each cut, where the saw's
    // edge is then, and how well the arm must arrive for the edge to be within the servo's
    // settle tolerance of it.
    let config =
        PlannerConfig::from_toml_str(hmctr_planner::NOMINAL_CONFIG, "planner.toml").unwrap();
    let model = PartList::read(config_dir().join("models/mockup.model")).unwrap();
    let titan = Titan2::nominal();
    let spec = parse_spec(
        &std::fs::read_to_string(spec_path()).unwrap(),
        "mockup-cuts.toml",
    )
    .unwrap();
    let made = make(
        &spec,
        Inputs {
            config: &config,
            model: model.parts(),
            titan: &titan,
            joint_margin: servo_margin(),
        },
    )
    .unwrap();
    let saw = config.tool("bandsaw").unwrap();
    let lever = saw.point.norm();
    let tol = 0.5f64.to_radians();
    let pipe = &model.parts()[0];
    let axis = pipe.pose().rotation * Vector3::z();
    let base = Point3::from(pipe.pose().translation.vector);
    for (k, offset) in [0.85, 0.65].iter().enumerate() {
        let number = format!("cut {}", k + 1);
        let i = made
            .steps
            .iter()
            .position(|p| p.what.starts_with(&number) && p.what.ends_with("final point"))
            .unwrap();
        let step = made.plan.steps[i].number;
        let q = made.report.steps[i].q_goal.unwrap();
        let edge = titan.fk(&q) * Point3::from(saw.point);
        assert!(((edge - base).dot(&axis) - offset).abs() < 1e-4);
        // "step  9  arrived 0.4 mm, 0.02° from its goal"
        let arrived = lines
            .iter()
            .find(|l| l.contains(&format!("step {step:>2}  arrived")))
            .unwrap_or_else(|| panic!("no arrival of step {step}:\n{all}"));
        let nums: Vec<f64> = arrived
            .split_whitespace()
            .filter_map(|w| w.trim_end_matches('°').parse::<f64>().ok())
            .collect();
        let (mm, deg) = (nums[nums.len() - 2], nums[nums.len() - 1]);
        let edge_error = mm * 1e-3 + lever * deg.to_radians();
        let accuracy = accuracy_at(&titan, &q, &edge, tol);
        assert!(
            edge_error <= accuracy,
            "{number}: the edge ended up to {:.1} mm from where it crosses the pipe at {offset} m; the arm's accuracy there is {:.1} mm\n{arrived}",
            edge_error * 1e3,
            accuracy * 1e3
        );
    }

    // The assisted cut: the tool held on the planner's plane while the operator swept across.
    let assisted = made
        .plan
        .steps
        .iter()
        .find(|st| matches!(st.action, Action::TeleopAssist(Some(_))))
        .unwrap();
    assert!(
        dev.contains(&format!("step {}, planar", assisted.number)),
        "{dev}"
    );
    hmctr_system_tests::assert_assist_held(&dev);
}

/// A program on a pseudo-terminal of its own (its controlling terminal), as a person runs it.
struct OnTerminal {
    child: std::process::Child,
    master: std::os::fd::OwnedFd,
    output: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
    /// How far [`OnTerminal::expect`] has read.
    seen: usize,
}

impl OnTerminal {
    fn spawn(mut cmd: Command) -> Self {
        use std::os::fd::AsRawFd;
        use std::os::unix::process::CommandExt;
        let size = nix::pty::Winsize {
            ws_row: 50,
            ws_col: 160,
            ws_xpixel: 0,
            ws_ypixel: 0,
        };
        let pty = nix::pty::openpty(Some(&size), None).unwrap();
        let slave = pty.slave;
        for stdio in 0..3 {
            let fd = slave.try_clone().unwrap();
            match stdio {
                0 => cmd.stdin(fd),
                1 => cmd.stdout(fd),
                _ => cmd.stderr(fd),
            };
        }
        // SAFETY: setsid and ioctl are async-signal-safe; nothing is allocated.
        unsafe {
            cmd.pre_exec(|| {
                nix::unistd::setsid().map_err(std::io::Error::from)?;
                if nix::libc::ioctl(0, nix::libc::TIOCSCTTY as _, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().unwrap();
        drop(slave);
        let output = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let reader = pty.master.try_clone().unwrap();
        let sink = output.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = nix::unistd::read(reader.as_raw_fd(), &mut buf) {
                if n == 0 {
                    break;
                }
                sink.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        });
        Self {
            child,
            master: pty.master,
            output,
            seen: 0,
        }
    }

    /// The terminal's output from `from`, without escape sequences.
    fn text(&self, from: usize) -> String {
        let raw = self.output.lock().unwrap()[from..].to_vec();
        let s = String::from_utf8_lossy(&raw);
        let mut out = String::new();
        let mut chars = s.chars().peekable();
        while let Some(c) = chars.next() {
            if c != '\x1b' {
                out.push(c);
                continue;
            }
            if chars.next_if_eq(&'[').is_some() {
                // CSI: parameters, then one final byte in @..~.
                for p in chars.by_ref() {
                    if ('@'..='~').contains(&p) {
                        break;
                    }
                }
            } else {
                chars.next();
            }
        }
        out
    }

    /// Waits (bounded) for `what` in the output after the last match.
    fn expect(&mut self, what: &str) {
        let end = std::time::Instant::now() + Duration::from_secs(20);
        loop {
            let len = self.output.lock().unwrap().len();
            if self.text(self.seen).contains(what) {
                self.seen = len;
                return;
            }
            assert!(
                std::time::Instant::now() < end,
                "no {what:?} on the terminal; it shows:\n{}",
                self.text(0)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn send(&self, keys: &str) {
        nix::unistd::write(&self.master, keys.as_bytes()).unwrap();
    }
}

impl Drop for OnTerminal {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

const ENTER: &str = "\r";
const ESC: &str = "\x1b";
const DOWN: &str = "\x1b[B";

/// The wizard driven as an operator would, through a pseudo-terminal: two cuts, the second
/// assisted with a via point after it, going back a window once (Esc at the second cut's
/// Select tool returns to More cuts), a check, the save; then the spec it wrote beside the
/// plan makes the same plan again with `plan make`.
#[test]
fn the_plan_new_wizard_runs_the_seeds_windows_with_a_step_back_and_its_spec_replays() {
    let dir = Scratch::new("wizard");
    let mut cmd = Command::new(bin_path("hmctl"));
    cmd.args(["plan", "new"])
        .current_dir(&dir.0)
        .env("TERM", "xterm")
        .env(
            hmctr_ipc::INSTANCE_ENV,
            hmctr_system_tests::unique_instance("wizard"),
        )
        .env("HMCTR_CONFIG_DIR", config_dir());
    let mut t = OnTerminal::spawn(cmd);
    let mut answer = |prompt: &str, keys: &str| {
        t.expect(prompt);
        // The prompt is drawn; a key before it would be read by the previous one.
        std::thread::sleep(Duration::from_millis(150));
        t.send(keys);
    };
    answer("New/Open:", ENTER);
    answer("Model file", ENTER);
    answer("Select tool for cut 1", ENTER);
    answer("feed while cutting", ENTER);
    answer("Mode selection", ENTER);
    answer("the part to cut", ENTER);
    answer("distance from the pipe's base end", "850\r");
    answer("Approach arrow", ENTER);
    answer("Via points", ENTER);
    answer("More cuts?", "y\r");
    // Esc: back to More cuts, which asks again.
    answer("Select tool for cut 2", ESC);
    answer("More cuts?", "y\r");
    answer("Select tool for cut 2", ENTER);
    answer("feed while cutting", ENTER);
    answer("Mode selection", &format!("{DOWN}{ENTER}"));
    answer("Assist functions", ENTER);
    answer("the part to cut", ENTER);
    answer("distance from the pipe's base end", "450\r");
    answer("Approach arrow", ENTER);
    answer("Via points", "y\r");
    answer("Insert via point 1", "600 1000 1400 90 45 0\r");
    answer("Insert via point 2", ENTER);
    answer("More cuts?", "n\r");
    answer("The plan passes its check", ENTER);
    answer("Save as", "cuts.plan\r");
    t.expect("makes it again");
    let status = t.child.wait().unwrap();
    let shown = t.text(0);
    assert!(status.success(), "{shown}");
    // The summary before the save: each step with what it is for, and the check.
    assert!(
        shown.contains(
            "cut 2 (part 1 (a 3 in pipe)): the operator cuts, assisted (planar+velocity)"
        ),
        "{shown}"
    );
    assert!(shown.contains("plan OK"), "{shown}");

    let plan = dir.0.join("cuts.plan");
    let spec = dir.0.join("cuts.toml");
    let spec_text = std::fs::read_to_string(&spec).unwrap();
    // Two cuts, not three: the one started before Esc was taken back.
    assert_eq!(spec_text.matches("[[cut]]").count(), 2, "{spec_text}");
    assert!(
        spec_text.contains("assist = \"planar+velocity\""),
        "{spec_text}"
    );
    let again = dir.0.join("again.plan");
    let (code, text) = hmctl_offline(&["plan", "make", s(&spec), "-o", s(&again)]);
    assert_eq!(code, 0, "{text}");
    let steps = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(steps(&plan), steps(&again));
    let (code, text) = hmctl_offline(&["plan", "check", s(&plan)]);
    assert_eq!(code, 0, "{text}");
}
