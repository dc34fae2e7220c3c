//! The executive in the simulated lab (Titan II sim + servo + executive, real processes): a
//! seed plan runs end to end, and SIGKILLs at random moments lose and repeat nothing.

use std::time::{Duration, Instant};

use hmctr_executive::journal::Journal;
use hmctr_ipc::{Ipc, ServiceClient};
use hmctr_system_tests::ArmLab;
use nix::sys::signal::Signal;
use shared_types::{
    request_flag, ControlKind, ExecutiveControl, ExecutiveMode, ExecutiveReply, ExecutiveRequest,
    FsmState, RequestSource, Stimulus, Text,
};

fn fixture(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../config/plans/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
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

    fn load(&mut self, name: &str, text: &str, legacy: bool) -> ExecutiveReply {
        self.ask(ExecutiveRequest {
            kind: ControlKind::LoadPlan as u8,
            text: Text::new(text),
            name: Text::new(name),
            flags: if legacy {
                request_flag::LEGACY_TYPOS
            } else {
                0
            },
            ..Default::default()
        })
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

/// Waits for the plan to finish. A paused plan (the executive pauses when the servo loses
/// its arm link, as this shared VM makes happen now and then) is continued, as an operator
/// would; returns how often.
fn wait_idle(ipc: &Ipc, op: &mut Operator, lab: &ArmLab, timeout: Duration) -> u32 {
    let mut mode = ipc.subscriber::<ExecutiveMode>().unwrap();
    let end = Instant::now() + timeout;
    let mut continued = 0;
    let mut paused_since: Option<Instant> = None;
    while Instant::now() < end {
        if let Some(l) = mode.latest(shared_types::monotonic_ns()) {
            if l.fresh && l.sample.fsm_state == FsmState::Idle as u8 {
                return continued;
            }
            let paused = l.sample.subchain_state == shared_types::SubchainState::Pause as u8;
            match (paused, paused_since) {
                (true, None) => paused_since = Some(Instant::now()),
                (true, Some(t)) if t.elapsed() > Duration::from_millis(300) => {
                    if op.stimulus(Stimulus::Continue).accepted == 1 {
                        continued += 1;
                    }
                    paused_since = None;
                }
                (false, _) => paused_since = None,
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!(
        "the plan did not finish in {timeout:?}\n{}",
        lab.executive_log()
    );
}

#[test]
fn figure_3_runs_end_to_end_in_the_lab() {
    let mut lab = ArmLab::start("exfig3");
    lab.start_executive(0.03);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    let a = op.load("fig3.plan", &fixture("fig3.plan"), false);
    assert_eq!(a.accepted, 1, "{}\n{}", a.message.as_str(), a.body.as_str());
    op.insist(Stimulus::Autoexec);
    op.insist(Stimulus::Execute);
    // Give the mode a moment to leave IDLE before waiting for it to come back.
    std::thread::sleep(Duration::from_millis(300));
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

#[test]
fn figure_b14_runs_end_to_end_with_the_scripted_operator_ending_both_teleop_steps() {
    let mut lab = ArmLab::start("exb14");
    // Key 6 is Next on the teleop episode screen (README, "Mini-master keys").
    lab.start_master(
        "0.0 joints 0 45 -90 45 0 0\n\
         0.5 wait-screen \"TELEOP EPISODE\" 600\n\
         1.0 key 6\n\
         1.5 wait-screen \"CURRENT STATE: AUTO\" 60\n\
         2.0 wait-screen \"TELEOP EPISODE\" 600\n\
         2.5 key 6\n\
         3.0 end\n",
    );
    // 0.05 × the plan's durations, floored at what the joints allow.
    lab.start_executive(0.05);
    let ipc = lab.ipc("operator");
    let mut op = Operator::new(&ipc);
    let a = op.load("fig_b14.plan", &fixture("fig_b14.plan"), true);
    assert_eq!(a.accepted, 1, "{}\n{}", a.message.as_str(), a.body.as_str());
    op.insist(Stimulus::Autoexec);
    op.insist(Stimulus::Execute);
    std::thread::sleep(Duration::from_millis(300));
    wait_idle(&ipc, &mut op, &lab, Duration::from_secs(240));
    let j = Journal::load(&lab.dir.join("state"))
        .unwrap()
        .expect("journal");
    let steps: Vec<u32> = (1..=24).filter(|n| *n != 8).collect();
    assert_eq!(j.issued, steps, "{}", lab.executive_log());
    assert_eq!(j.completed, steps);
}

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
        // It comes back in PAUSE (the arm holds); the operator continues.
        std::thread::sleep(Duration::from_millis(300));
        let s = op.ask(ExecutiveRequest {
            kind: ControlKind::Status as u8,
            ..Default::default()
        });
        let state = s.message.as_str().to_string();
        if state == "IDLE" {
            break; // the plan finished before this kill
        }
        assert_eq!(
            state,
            "AUTOEXEC/PAUSE",
            "kill {k}: came back in {state}\n{}",
            lab.executive_log()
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
        let all = format!("{} {}", a.message.as_str(), a.body.as_str());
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
