//! The executive in the simulated lab (Titan II sim + servo + executive, real processes): a
//! seed plan runs end to end, and SIGKILLs at random moments lose and repeat nothing.

use std::time::{Duration, Instant};

use hmctr_executive::journal::Journal;
use hmctr_ipc::{Ipc, ServiceClient, TopicSubscriber};
use hmctr_system_tests::{eventually, ArmLab};
use nix::sys::signal::Signal;
use shared_types::{
    ControlKind, ExecutiveControl, ExecutiveMode, ExecutiveReply, ExecutiveRequest, FsmState,
    RequestFlags, RequestSource, StepState, StepStatus, Stimulus, SubchainState, Text,
    TextAssembly, TextPart, TEXT_PART_MAX,
};

fn fixture(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../config/plans/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// Figure B-14's moves over and over, numbered 1…`steps`: every pose reachable, every move
/// one the seed's plan makes (the last one leads back to its first).
pub(crate) fn long_plan(steps: usize) -> String {
    let b14 = fixture("fig_b14.plan");
    let moves: Vec<&str> = b14
        .lines()
        .filter_map(|l| l.split_once(' ').map(|(_, rest)| rest))
        .filter(|rest| rest.starts_with("move "))
        .collect();
    (0..steps)
        .map(|i| format!("{} {}\n", i + 1, moves[i % moves.len()]))
        .collect()
}

struct Operator {
    client: ServiceClient<ExecutiveControl>,
}

impl Operator {
    fn new(ipc: &Ipc) -> Self {
        Self {
            client: ipc.client().unwrap(),
        }
    }

    /// Sends a request, retrying while the executive is (re)starting.
    fn ask(&mut self, mut r: ExecutiveRequest) -> ExecutiveReply {
        r.source = RequestSource::Test as u8;
        let end = Instant::now() + Duration::from_secs(15);
        loop {
            match self.client.request(r, Duration::from_millis(500)) {
                Ok(a) => return a,
                Err(e) if Instant::now() < end => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => panic!("executive did not answer: {e}"),
            }
        }
    }

    fn stimulus(&mut self, s: Stimulus) -> ExecutiveReply {
        self.ask(ExecutiveRequest {
            kind: ControlKind::Stimulus as u8,
            stimulus: s as u8,
            ..Default::default()
        })
    }

    /// One part of a plan to load.
    fn load_part(&mut self, name: &str, part: TextPart, legacy: bool) -> ExecutiveReply {
        self.ask(ExecutiveRequest {
            kind: ControlKind::LoadPlan as u8,
            text: part,
            name: Text::new(name),
            flags: if legacy {
                RequestFlags::LEGACY_TYPOS
            } else {
                RequestFlags::empty()
            }
            .bits(),
            ..Default::default()
        })
    }

    /// Loads a plan of any length, in as many parts as it needs: the answer to the last part
    /// (or the refusal of an earlier one).
    fn load(&mut self, name: &str, text: &str, legacy: bool) -> ExecutiveReply {
        let parts = TextPart::split(text, shared_types::monotonic_ns() | 1);
        let n = parts.len();
        for (k, p) in parts.into_iter().enumerate() {
            let a = self.load_part(name, p, legacy);
            if k + 1 == n || a.accepted != 1 {
                return a;
            }
        }
        unreachable!()
    }

    /// The whole body and steps of a reply, fetching its parts after the first.
    fn whole(&mut self, first: &ExecutiveReply) -> (String, Vec<StepStatus>) {
        let mut body = TextAssembly::start(&first.body).unwrap();
        let mut steps = first.step_page().to_vec();
        for k in 1..first.body.count() {
            let r = self.ask(ExecutiveRequest {
                kind: ControlKind::ReplyPart as u8,
                reply_id: first.body.transfer_id,
                reply_part: k,
                ..Default::default()
            });
            assert_eq!(r.accepted, 1, "part {k}: {}", r.message.as_str());
            body.push(&r.body).unwrap();
            steps.extend_from_slice(r.step_page());
        }
        (body.into_text(), steps)
    }

    fn status(&mut self) -> (ExecutiveReply, Vec<StepStatus>) {
        let s = self.ask(ExecutiveRequest {
            kind: ControlKind::Status as u8,
            ..Default::default()
        });
        let (_, steps) = self.whole(&s);
        (s, steps)
    }

    /// Sends `s` until it is accepted (the servo may still be coming up).
    fn insist(&mut self, s: Stimulus) {
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            let a = self.stimulus(s);
            if a.accepted == 1 {
                return;
            }
            assert!(
                Instant::now() < end,
                "{s:?} refused: {}",
                a.message.as_str()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// The executive's FSM state as it publishes it now.
fn fsm(mode: &mut TopicSubscriber<ExecutiveMode>) -> Option<(u8, u8)> {
    mode.latest(shared_types::monotonic_ns())
        .filter(|l| l.fresh)
        .map(|l| (l.sample.fsm_state, l.sample.subchain_state))
}

/// Waits for the executive to leave IDLE after Execute.
fn wait_running(ipc: &Ipc) {
    let mut mode = ipc.subscriber::<ExecutiveMode>().unwrap();
    eventually(Duration::from_secs(10), "the plan starts", || {
        fsm(&mut mode).filter(|(f, _)| *f != FsmState::Idle as u8)
    });
}

/// At most this many pauses the lab itself causes are continued in one run; more fail.
const PAUSES_ALLOWED: u32 = 2;

/// Waits for the plan to finish. A plan that pauses on its own (the executive pauses when the
/// servo stops following, e.g. a lost arm link: a heavily loaded host can still delay the
/// pty now and then) is continued as an operator would, and counted with the executive's
/// reason printed; more than [`PAUSES_ALLOWED`] fail the test, so a lab losing its link every
/// few seconds cannot pass.
fn wait_idle(ipc: &Ipc, op: &mut Operator, lab: &ArmLab, timeout: Duration) {
    let mut mode = ipc.subscriber::<ExecutiveMode>().unwrap();
    let mut pauses = 0;
    eventually(timeout, "the plan finishes", || {
        let (f, sub) = fsm(&mut mode)?;
        if sub == SubchainState::Pause as u8 && f == FsmState::Autoexec as u8 {
            pauses += 1;
            let log = lab.executive_log();
            let why = log
                .lines()
                .rev()
                .find(|l| l.contains("paused"))
                .unwrap_or("");
            println!("pause {pauses} by the lab itself: {why}");
            assert!(
                pauses <= PAUSES_ALLOWED,
                "the plan paused by itself {pauses} times:\n{log}\nservo:\n{}",
                lab.servo_log()
            );
            op.insist(Stimulus::Continue);
            eventually(Duration::from_secs(5), "the plan goes on", || {
                fsm(&mut mode).filter(|(_, s)| *s != SubchainState::Pause as u8)
            });
            return None;
        }
        (f == FsmState::Idle as u8).then_some(())
    });
}

#[test]
fn figure_3_runs_end_to_end_in_the_lab() {
    let mut lab = ArmLab::start("exfig3");
    lab.start_executive(0.03);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    let a = op.load("fig3.plan", &fixture("fig3.plan"), false);
    assert_eq!(a.accepted, 1, "{}\n{}", a.message.as_str(), op.whole(&a).0);
    op.insist(Stimulus::Autoexec);
    op.insist(Stimulus::Execute);
    wait_running(&ipc);
    wait_idle(&ipc, &mut op, &lab, Duration::from_secs(60));
    let j = Journal::load(&lab.dir.join("state"))
        .unwrap()
        .expect("journal");
    assert_eq!(j.issued, (1..=10).collect::<Vec<_>>());
    assert_eq!(j.completed, (1..=10).collect::<Vec<_>>());
    assert!(
        lab.executive_log().contains("plan complete"),
        "{}",
        lab.executive_log()
    );
}

// Figure B-14 runs end to end once, in `hmctl::the_demo_runs_figure_b14…`, which checks the
// journal as well: every step issued and completed exactly once.

/// A small seeded generator: the kill moments are random but repeatable.
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn sigkills_at_random_moments_neither_skip_nor_repeat_an_action() {
    let kills: usize = std::env::var("HMCTR_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let mut seed: u64 = std::env::var("HMCTR_KILL_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2026);
    let mut lab = ArmLab::start("exkill");
    lab.start_executive(0.03);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    assert_eq!(
        op.load("fig3.plan", &fixture("fig3.plan"), false).accepted,
        1
    );
    op.insist(Stimulus::Autoexec);
    op.insist(Stimulus::Execute);
    for k in 0..kills {
        // Somewhere within the ~18 s plan.
        std::thread::sleep(Duration::from_millis(
            300 + (lcg(&mut seed) * 3000.0) as u64,
        ));
        lab.executive.as_ref().unwrap().signal(Signal::SIGKILL);
        lab.executive
            .as_mut()
            .unwrap()
            .wait_exit(Duration::from_secs(5));
        lab.start_executive(0.03);
        // It comes back in PAUSE (the arm holds; it restores its journal before it answers);
        // the operator continues.
        let (s, steps) = op.status();
        let state = (
            FsmState::from_u8(s.fsm_state),
            SubchainState::from_u8(s.subchain_state),
        );
        if state.0 == Some(FsmState::Idle) {
            break; // the plan finished before this kill
        }
        assert_eq!(
            state,
            (Some(FsmState::Autoexec), Some(SubchainState::Pause)),
            "kill {k}: came back in {}\n{}",
            s.message.as_str(),
            lab.executive_log()
        );
        // At the action that did not finish, with the plan it was running: paused, not
        // running, while it waits for Continue.
        assert_eq!(s.plan_name.as_str(), "fig3.plan");
        assert_ne!(s.step_in_progress, 0, "kill {k}: no action in progress");
        let in_progress: Vec<(u32, u8)> = steps
            .iter()
            .filter(|p| p.state != StepState::Pending as u8 && p.state != StepState::Done as u8)
            .map(|p| (p.number, p.state))
            .collect();
        assert_eq!(
            in_progress,
            [(s.step_in_progress, StepState::Paused as u8)],
            "kill {k}"
        );
        op.insist(Stimulus::Continue);
    }
    wait_idle(&ipc, &mut op, &lab, Duration::from_secs(90));
    let j = Journal::load(&lab.dir.join("state"))
        .unwrap()
        .expect("journal");
    assert_eq!(
        j.issued,
        (1..=10).collect::<Vec<_>>(),
        "every action issued exactly once, in order"
    );
    assert_eq!(
        j.completed,
        (1..=10).collect::<Vec<_>>(),
        "every action finished exactly once, in order"
    );
}

#[test]
fn a_bad_plan_is_refused_with_its_line_and_the_loaded_plan_stays_loaded() {
    let mut lab = ArmLab::start("exbad");
    lab.start_executive(1.0);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    assert_eq!(
        op.load("fig3.plan", &fixture("fig3.plan"), false).accepted,
        1
    );
    let cases = [
        (
            "1 move x 1 y 2 z 3 roll 0 pitch 0 yaw 0 Gripper 70 TimeDuraton 60\n",
            "TimeDuration",
        ),
        (
            "1 mvoe x 1 y 2 z 3 roll 0 pitch 0 yaw 0 Gripper 70 TimeDur 60\n",
            "move",
        ),
        (
            "1 move x 9000 y 0 z 1500 roll 0 pitch 0 yaw 0 Gripper 70 TimeDur 60\n",
            "reach",
        ),
        (&fixture("fig_b14.plan"), "teleop_assist"),
    ];
    for (text, hint) in cases {
        let a = op.load("bad.plan", text, false);
        assert_eq!(a.accepted, 0, "{text}");
        let all = format!("{} {}", a.message.as_str(), op.whole(&a).0);
        assert!(all.contains(hint), "expected {hint:?} in: {all}");
    }
    let show = op.ask(ExecutiveRequest {
        kind: ControlKind::ShowPlan as u8,
        ..Default::default()
    });
    assert!(
        show.message.as_str().contains("fig3.plan"),
        "{}",
        show.message.as_str()
    );
}

/// Issue #11: a plan far over one request (400 steps, about 35 KB) loads in parts through the
/// real executive; its check report (over 8 KB) and its steps come back whole, page by page;
/// a part that skips one is refused by name, and the loaded plan stays.
#[test]
fn a_400_step_plan_loads_in_parts_and_a_gap_is_refused() {
    let mut lab = ArmLab::start("exlong");
    lab.start_executive(1.0);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    let text = long_plan(400);
    assert!(text.len() > 4 * TEXT_PART_MAX, "{} bytes", text.len());
    let a = op.load("long.plan", &text, false);
    let (report, _) = op.whole(&a);
    assert_eq!(a.accepted, 1, "{}\n{report}", a.message.as_str());
    assert_eq!(a.message.as_str(), "long.plan loaded");
    assert!(
        a.body.count() > 1 && report.len() > 8192,
        "{} bytes",
        report.len()
    );
    assert_eq!(report.lines().count(), 402, "header, 400 rows, summary");
    assert!(report.ends_with("plan OK: 400 steps, 0 with errors, 0 with warnings"));

    let (s, steps) = op.status();
    assert_eq!(s.plan_name.as_str(), "long.plan");
    assert_eq!(s.plan_steps, 400);
    assert_eq!(steps.len(), 400);
    assert_eq!(steps[399].number, 400);

    // Part 3 right after part 1: refused, and nothing half-loaded.
    let parts = TextPart::split(&long_plan(300), 99);
    let n = parts.len();
    assert_eq!(op.load_part("gap.plan", parts[0], false).accepted, 1);
    let r = op.load_part("gap.plan", parts[2], false);
    assert_eq!(r.accepted, 0);
    let (why, _) = op.whole(&r);
    let all = format!("{} {why}", r.message.as_str());
    assert!(
        all.contains(&format!("part 3 of {n} arrived where part 2 was expected")),
        "{all}"
    );
    let (s, _) = op.status();
    assert_eq!((s.plan_name.as_str(), s.plan_steps), ("long.plan", 400));
}

/// A small tmpfs mounted over a directory for a test, filled to the last byte on demand, and
/// unmounted when dropped.
struct SmallDisk {
    dir: std::path::PathBuf,
    filler: std::path::PathBuf,
}

impl SmallDisk {
    fn mount(dir: &std::path::Path, size: &str) -> SmallDisk {
        std::fs::create_dir_all(dir).unwrap();
        let out = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .expect("mount");
        assert!(
            out.status.success(),
            "this test mounts a {size} tmpfs as the executive's state directory (it needs root): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        SmallDisk {
            dir: dir.to_path_buf(),
            filler: dir.join("filler"),
        }
    }

    /// Writes until the disk is full.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(&self.filler).unwrap();
        let block = [0u8; 512];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
    }

    fn make_room(&self) {
        std::fs::remove_file(&self.filler).unwrap();
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.dir)
            .status();
    }
}

/// Issue #13: the state directory's disk full while the executive journals. The plan pauses
/// in front of the next move, which never reaches the servo unjournaled, and says why; with
/// room again, Continue goes on, and the journal on the disk holds every step exactly once.
#[test]
fn a_full_state_disk_pauses_the_plan_before_the_next_move_and_room_lets_it_go_on() {
    let mut lab = ArmLab::start("diskfull");
    let disk = SmallDisk::mount(&lab.dir.join("state"), "64k");
    lab.start_executive(0.03);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    let mut mode = ipc.subscriber::<ExecutiveMode>().unwrap();
    let mut segments = ipc.subscriber::<shared_types::Segment>().unwrap();
    assert_eq!(
        op.load("fig3.plan", &fixture("fig3.plan"), false).accepted,
        1
    );
    op.insist(Stimulus::Autoexec);
    disk.fill();
    let a = op.stimulus(Stimulus::Execute);
    assert!(
        a.message
            .as_str()
            .contains("not started: its journal entry cannot be written"),
        "{}",
        a.message.as_str()
    );
    // Paused, and no move went to the servo.
    let m = eventually(Duration::from_secs(5), "the executive's mode", || {
        mode.latest(shared_types::monotonic_ns())
            .filter(|l| l.fresh)
            .map(|l| l.sample)
    });
    assert_eq!(
        (m.subchain_state, m.controller_mode),
        (
            SubchainState::Pause as u8,
            shared_types::ControllerMode::Pause as u8
        ),
        "{m:?}"
    );
    assert_eq!(segments.drain(|_| {}), 0, "a move was sent unjournaled");
    assert!(
        lab.executive_log().contains("No space left on device"),
        "{}",
        lab.executive_log()
    );
    disk.make_room();
    op.insist(Stimulus::Continue);
    wait_idle(&ipc, &mut op, &lab, Duration::from_secs(60));
    let j = Journal::load(&lab.dir.join("state"))
        .unwrap()
        .expect("journal");
    assert_eq!(j.issued, (1..=10).collect::<Vec<_>>());
    assert_eq!(j.completed, (1..=10).collect::<Vec<_>>());
    // The disk goes first (declared after the lab), then the lab and its directory.
}

/// The pose a plan is checked from without a servo (the executive, an offline `plan check`)
/// is the simulated arm's home: one pose, not two that drift apart.
#[test]
fn the_assumed_start_is_the_simulated_arms_home() {
    let sim: toml::Value = toml::from_str(
        &std::fs::read_to_string(hmctr_system_tests::config_dir().join("sim-titan.toml")).unwrap(),
    )
    .unwrap();
    let home: Vec<f64> = sim["home_deg"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap())
        .collect();
    let start = hmctr_plan::assumed_start();
    for (i, h) in home.iter().enumerate() {
        assert!(
            (start[i].to_degrees() - h).abs() < 1e-9,
            "joint {i}: {start:?} vs {home:?}"
        );
    }
}
