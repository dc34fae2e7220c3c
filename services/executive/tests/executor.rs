//! The executor against a perfect servo (no processes): plans run in order, a restart from the
//! journal resumes the unfinished action without repeating or skipping any.

use std::path::PathBuf;

use hmctr_executive::executor::{Executor, Outputs};
use hmctr_executive::fsm::Source;
use hmctr_kinematics::Titan2;
use shared_types::{
    AssistConfig, ControllerMode, FsmState, Segment, ServoState, Stimulus, SubchainState,
};

#[derive(Default)]
struct Record {
    segments: Vec<Segment>,
    assists: Vec<AssistConfig>,
    estops: usize,
}

impl Outputs for Record {
    fn segment(&mut self, s: Segment) {
        self.segments.push(s);
    }
    fn assist(&mut self, c: AssistConfig) {
        self.assists.push(c);
    }
    fn estop(&mut self, _: &str) {
        self.estops += 1;
    }
}

fn fixture(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../config/plans/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn state_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hmctr-exec-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A servo that finishes every segment it is given at once.
fn servo(done: Option<&Segment>) -> ServoState {
    let mut s = ServoState {
        link_healthy: 1,
        ..Default::default()
    };
    s.q = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians);
    if let Some(seg) = done {
        s.segment_id = seg.segment_id;
        s.segment_done = 1;
        s.q = seg.q_goal;
    }
    s
}

fn start(ex: &mut Executor, out: &mut Record) {
    ex.observe(Some(&servo(None)), true, out);
    assert!(
        ex.stimulus(Stimulus::Autoexec, Source::Operator, out)
            .accepted
    );
    let a = ex.stimulus(Stimulus::Execute, Source::Operator, out);
    assert!(a.accepted, "{}", a.message);
}

#[test]
fn figure_3_runs_every_move_once_in_order() {
    let dir = state_dir("fig3");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let mut out = Record::default();
    let a = ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true);
    assert!(a.accepted, "{}\n{}", a.message, a.body);
    start(&mut ex, &mut out);
    for _ in 0..100 {
        if ex.state.fsm == FsmState::Idle {
            break;
        }
        assert_eq!(ex.mode().controller_mode, ControllerMode::Traj as u8);
        let last = *out.segments.last().unwrap();
        ex.observe(Some(&servo(Some(&last))), true, &mut out);
    }
    assert_eq!(ex.state.fsm, FsmState::Idle, "{}", ex.status().body);
    let steps: Vec<u32> = out.segments.iter().map(|s| s.plan_step).collect();
    assert_eq!(steps, (1..=10).collect::<Vec<_>>());
    assert_eq!(ex.journal().issued, (1..=10).collect::<Vec<_>>());
    assert_eq!(ex.journal().completed, (1..=10).collect::<Vec<_>>());
    let ids: std::collections::HashSet<u64> = out.segments.iter().map(|s| s.segment_id).collect();
    assert_eq!(ids.len(), 10, "every move has its own segment id");
}

#[test]
fn a_restart_resumes_the_unfinished_action_in_pause_and_repeats_nothing() {
    let dir = state_dir("restart");
    let mut out = Record::default();
    {
        let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
        ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true);
        start(&mut ex, &mut out);
        // Steps 1–3 finish; step 4 is issued and then the executive dies.
        for _ in 0..3 {
            let last = *out.segments.last().unwrap();
            ex.observe(Some(&servo(Some(&last))), true, &mut out);
        }
        assert_eq!(out.segments.len(), 4);
    }
    let (mut ex, notes) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    assert!(notes.iter().any(|n| n.contains("PAUSE")), "{notes:?}");
    assert_eq!(ex.state.fsm, FsmState::Autoexec);
    assert_eq!(ex.state.sub, SubchainState::Pause);
    assert_eq!(
        ex.mode().controller_mode,
        ControllerMode::Pause as u8,
        "never moves by itself"
    );
    ex.observe(Some(&servo(None)), true, &mut out);
    let a = ex.stimulus(Stimulus::Continue, Source::Operator, &mut out);
    assert!(a.accepted, "{}", a.message);
    let resumed = *out.segments.last().unwrap();
    assert_eq!(resumed.plan_step, 4);
    assert_eq!(
        resumed.segment_id, out.segments[3].segment_id,
        "the same action, not a second one"
    );
    for _ in 0..20 {
        if ex.state.fsm == FsmState::Idle {
            break;
        }
        let last = *out.segments.last().unwrap();
        ex.observe(Some(&servo(Some(&last))), true, &mut out);
    }
    assert_eq!(ex.journal().issued, (1..=10).collect::<Vec<_>>());
    assert_eq!(ex.journal().completed, (1..=10).collect::<Vec<_>>());
}

#[test]
fn a_bad_plan_is_refused_with_its_line_and_the_loaded_plan_stays() {
    let dir = state_dir("bad");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
    assert!(
        ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true)
            .accepted
    );
    let bad =
        "1 move x 1420.8 y 395.5 z 1577.1 roll 9.0 pitch 3.7 yaw -1.0 Griper 70 TimeDuration 60\n";
    let a = ex.load_plan("bad.plan", bad, false, true);
    assert!(!a.accepted);
    assert!(a.message.contains("bad.plan:1:"), "{}", a.message);
    assert!(a.message.contains("Gripper"), "did-you-mean: {}", a.message);
    assert!(
        ex.show_plan().message.contains("fig3.plan"),
        "the loaded plan stays"
    );
}

#[test]
fn figure_b14s_teleop_steps_wait_for_the_operator() {
    let dir = state_dir("b14");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
    let mut out = Record::default();
    let refused = ex.load_plan("b14.plan", &fixture("fig_b14.plan"), false, true);
    assert!(
        !refused.accepted && refused.message.contains("teleop_assist"),
        "{}",
        refused.message
    );
    let a = ex.load_plan("b14.plan", &fixture("fig_b14.plan"), true, true);
    assert!(a.accepted, "{}\n{}", a.message, a.body);
    start(&mut ex, &mut out);
    let mut teleops = 0;
    for _ in 0..200 {
        if ex.state.fsm == FsmState::Idle {
            break;
        }
        match ControllerMode::from_u8(ex.mode().controller_mode) {
            Some(ControllerMode::Traj) => {
                let last = *out.segments.last().unwrap();
                // The servo must not be able to end a teleop step, nor the operator a move.
                assert!(
                    !ex.stimulus(Stimulus::Next, Source::Operator, &mut out)
                        .accepted
                );
                ex.observe(Some(&servo(Some(&last))), true, &mut out);
            }
            Some(ControllerMode::Teleop | ControllerMode::Teleopas) => {
                teleops += 1;
                assert!(
                    ex.stimulus(Stimulus::Next, Source::Operator, &mut out)
                        .accepted
                );
            }
            m => panic!("unexpected mode {m:?} in {}", ex.status().body),
        }
    }
    assert_eq!(ex.state.fsm, FsmState::Idle);
    assert_eq!(teleops, 2, "teleop_manual and teleop_assist");
    let moves = ex.journal().issued.len();
    assert_eq!(moves, 23, "B-14 has 23 steps (no step 8)");
}

#[test]
fn a_teleop_assist_step_publishes_its_definition_and_switches_to_teleopas() {
    let dir = state_dir("assist");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
    let mut out = Record::default();
    let plan = "1 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15\n\
                2 teleop_assist function planar+velocity gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1180.7 safe 50\n\
                3 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15\n";
    let a = ex.load_plan("assist.plan", plan, false, true);
    assert!(a.accepted, "{}\n{}", a.message, a.body);
    start(&mut ex, &mut out);
    let first = *out.segments.last().unwrap();
    ex.observe(Some(&servo(Some(&first))), true, &mut out);
    assert_eq!(ex.mode().controller_mode, ControllerMode::Teleopas as u8);
    let cfg = *out.assists.last().expect("assist definition published");
    assert_eq!(
        cfg.functions,
        shared_types::assist_fn::PLANAR | shared_types::assist_fn::VELOCITY
    );
    assert!(
        (cfg.goal[0] - 1.2883).abs() < 1e-9 && (cfg.p2[2] - 1.1807).abs() < 1e-9,
        "mm → m: {cfg:?}"
    );
    assert!((cfg.safe_distance - 0.05).abs() < 1e-12);
    assert_eq!(cfg.linear_scale, 0.1, "the seed's default scale");
    // The operator ends the episode; the last move follows.
    assert!(
        ex.stimulus(Stimulus::Next, Source::Operator, &mut out)
            .accepted
    );
    assert_eq!(ex.mode().controller_mode, ControllerMode::Traj as u8);
    assert_eq!(out.segments.last().unwrap().plan_step, 3);
}

#[test]
fn an_operator_assist_choice_without_a_definition_is_refused_and_teleop_stays() {
    let dir = state_dir("opassist");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
    let mut out = Record::default();
    ex.observe(Some(&servo(None)), true, &mut out);
    assert!(
        ex.stimulus(Stimulus::ManualTeleop, Source::Operator, &mut out)
            .accepted
    );
    let a = ex.select_assist(shared_types::assist_fn::PLANAR, &mut out);
    assert!(
        !a.accepted && a.message.contains("definition"),
        "{}",
        a.message
    );
    assert_eq!(
        ex.mode().controller_mode,
        ControllerMode::Teleop as u8,
        "the operator keeps the arm"
    );
    assert!(
        ex.select_assist(0, &mut out).accepted,
        "switching assist off is always fine"
    );
}

/// B-14's step 18 is a `teleop_assist` with no definition of its own: with the operator's
/// (`hmctl assist set`) it runs in TELEOPAS with that geometry; without, plain TELEOP.
#[test]
fn a_bare_teleop_assist_step_uses_the_operators_definition() {
    let plan =
        "1 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15\n\
                2 teleop_assist\n";
    for defined in [false, true] {
        let dir = state_dir(if defined { "bare-def" } else { "bare" });
        let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
        let mut out = Record::default();
        if defined {
            let a = ex.define_assist(
                "function planar gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1180.7",
                &mut out,
            );
            assert!(a.accepted, "{}", a.message);
        }
        let a = ex.load_plan("bare.plan", plan, false, true);
        assert!(a.accepted, "{}\n{}", a.message, a.body);
        start(&mut ex, &mut out);
        let first = *out.segments.last().unwrap();
        ex.observe(Some(&servo(Some(&first))), true, &mut out);
        let want = if defined {
            ControllerMode::Teleopas
        } else {
            ControllerMode::Teleop
        };
        assert_eq!(ex.mode().controller_mode, want as u8);
        let cfg = *out.assists.last().unwrap();
        assert_eq!(cfg.functions != 0, defined, "{cfg:?}");
        if defined {
            assert!((cfg.goal[0] - 1.2883).abs() < 1e-9);
        }
    }
}

#[test]
fn a_degenerate_operator_definition_is_refused_and_the_old_one_stays() {
    let dir = state_dir("degenerate");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir, 1.0);
    let mut out = Record::default();
    let good = "function planar gp 1300 200 1200 p1 1000 200 1200 p2 1000 200 1500";
    assert!(ex.define_assist(good, &mut out).accepted);
    let a = ex.define_assist("function linear p1 100 100 100 p2 100 100 100", &mut out);
    assert!(!a.accepted, "{}", a.message);
    let a = ex.define_assist(
        "function planar gp 0 0 0 p1 1000 1000 1000 p2 2000 2000 2000",
        &mut out,
    );
    assert!(
        !a.accepted && a.message.contains("collinear"),
        "{}",
        a.message
    );
    assert!(ex.show_assist().body.contains(good));
}

/// The operator's assist outlives the executive, as the plan's journal does: a restarted one
/// applies the same definition and choice, and a cleared one stays cleared.
#[test]
fn the_operators_assist_definition_survives_a_restart() {
    let dir = state_dir("assist-kept");
    let mut out = Record::default();
    let good = "function planar gp 1300 200 1200 p1 1000 200 1200 p2 1000 200 1500";
    {
        let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
        assert!(ex.define_assist(good, &mut out).accepted);
    }
    let (mut ex, notes) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    assert!(
        notes
            .iter()
            .any(|n| n.contains("assist restored: planar defined, planar chosen")),
        "{notes:?}"
    );
    let shown = ex.show_assist().body;
    assert!(
        shown.contains(good) && shown.contains("operator choice: planar"),
        "{shown}"
    );
    // The operator turns the function off on the master: that is kept too.
    assert!(ex.select_assist(0, &mut out).accepted);
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let shown = ex.show_assist().body;
    assert!(
        shown.contains(good) && shown.contains("operator choice: none"),
        "{shown}"
    );
    assert!(ex.define_assist("", &mut out).accepted);
    let (ex, notes) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    assert!(
        ex.show_assist().body.contains("operator definition: none"),
        "{notes:?}"
    );
    // A file edited into nonsense is reported, not applied.
    std::fs::write(
        dir.join(hmctr_executive::executor::OPERATOR_ASSIST_FILE),
        "choice 2\ndefinition function planar gp 0 0 0 p1 1 1 1 p2 2 2 2\n",
    )
    .unwrap();
    let (ex, notes) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    assert!(
        notes.iter().any(|n| n.contains("not restored")),
        "{notes:?}"
    );
    assert!(ex.show_assist().body.contains("operator definition: none"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A journal that cannot be written (the state directory's disk full, here a file in its
/// place) stops the plan in front of the next action: it never reaches the servo unjournaled.
/// Continue while it still fails pauses again; once there is room, the same action goes on and
/// the plan finishes with every step exactly once, on disk too.
#[test]
fn an_unwritable_journal_pauses_the_plan_before_the_next_action() {
    let dir = state_dir("full");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let mut out = Record::default();
    assert!(
        ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true)
            .accepted
    );
    start(&mut ex, &mut out);
    for _ in 0..2 {
        let last = *out.segments.last().unwrap();
        ex.observe(Some(&servo(Some(&last))), true, &mut out);
    }
    assert_eq!(out.segments.len(), 3, "steps 1-2 done, 3 running");
    // The disk fills: the directory cannot be written any more.
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::write(&dir, b"in the way").unwrap();
    let last = *out.segments.last().unwrap();
    ex.observe(Some(&servo(Some(&last))), true, &mut out);
    assert_eq!(out.segments.len(), 3, "step 4 must not start unjournaled");
    assert_eq!(ex.state.sub, SubchainState::Pause);
    assert_eq!(ex.mode().controller_mode, ControllerMode::Pause as u8);
    let said = ex.status().body;
    assert!(
        said.contains("step 4 not started: its journal entry cannot be written"),
        "{said}"
    );
    let a = ex.stimulus(Stimulus::Continue, Source::Operator, &mut out);
    assert_eq!(out.segments.len(), 3, "still no room: {}", a.message);
    assert_eq!(ex.state.sub, SubchainState::Pause);
    // Room again.
    std::fs::remove_file(&dir).unwrap();
    let a = ex.stimulus(Stimulus::Continue, Source::Operator, &mut out);
    assert!(a.accepted, "{}", a.message);
    assert_eq!(out.segments.last().unwrap().plan_step, 4);
    for _ in 0..20 {
        if ex.state.fsm == FsmState::Idle {
            break;
        }
        let last = *out.segments.last().unwrap();
        ex.observe(Some(&servo(Some(&last))), true, &mut out);
    }
    let steps: Vec<u32> = out.segments.iter().map(|s| s.plan_step).collect();
    assert_eq!(steps, (1..=10).collect::<Vec<_>>());
    assert_eq!(ex.journal().completed, (1..=10).collect::<Vec<_>>());
    let disk = hmctr_executive::journal::Journal::load(&dir)
        .unwrap()
        .unwrap();
    assert_eq!(disk.completed, (1..=10).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A move the servo refuses (its goal inside the servo's margin of a joint limit, say) is not
/// sent again for ever: the servo flags SEGMENT_REJECTED while it holds, and the executive
/// pauses the plan with the reason after one resend period.
#[test]
fn a_move_the_servo_refuses_pauses_the_plan_saying_so() {
    use hmctr_executive::executor::SEGMENT_RESEND_NS;
    let dir = state_dir("refused");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let mut out = Record::default();
    assert!(
        ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true)
            .accepted
    );
    start(&mut ex, &mut out);
    let refusing = |ns: u64| ServoState {
        stamp_ns: ns,
        faults: shared_types::ServoFaults::SEGMENT_REJECTED.bits(),
        ..servo(None)
    };
    let t0 = 1_000_000_000;
    ex.observe(Some(&refusing(t0)), true, &mut out);
    assert_eq!(ex.state.sub, SubchainState::Exec);
    ex.observe(Some(&refusing(t0 + SEGMENT_RESEND_NS)), true, &mut out);
    assert_eq!(ex.state.sub, SubchainState::Pause);
    assert_eq!(out.segments.len(), 1, "not sent again");
    assert!(
        ex.messages
            .iter()
            .any(|m| m.contains("step 1: the servo refused its move")),
        "{:?}",
        ex.messages
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A move's segment that never reached the servo (its sample lost: a publish refused while a
/// killed process's ports were being cleaned) is sent again, the same segment, once the servo
/// has gone `SEGMENT_RESEND_NS` without taking it, and again each such time; once the servo
/// shows it, no more. The step is still issued once.
#[test]
fn a_segment_the_servo_never_took_is_sent_again() {
    use hmctr_executive::executor::SEGMENT_RESEND_NS;
    let dir = state_dir("resend");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let mut out = Record::default();
    assert!(
        ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true)
            .accepted
    );
    start(&mut ex, &mut out);
    assert_eq!(out.segments.len(), 1);
    let first = out.segments[0];
    // The servo still shows no segment, its clock running: nothing is sent before the bound.
    let at = |ns: u64| ServoState {
        stamp_ns: ns,
        ..servo(None)
    };
    let t0 = 1_000_000_000;
    ex.observe(Some(&at(t0)), true, &mut out);
    ex.observe(Some(&at(t0 + SEGMENT_RESEND_NS - 1)), true, &mut out);
    assert_eq!(out.segments.len(), 1);
    ex.observe(Some(&at(t0 + SEGMENT_RESEND_NS)), true, &mut out);
    assert_eq!(out.segments.len(), 2);
    assert_eq!(out.segments[1], first, "the same segment, the same id");
    ex.observe(Some(&at(t0 + 2 * SEGMENT_RESEND_NS)), true, &mut out);
    assert_eq!(out.segments.len(), 3);
    assert_eq!(ex.segment_resends, 2);
    // Taken, and under way: no more.
    let mut moving = at(t0 + 3 * SEGMENT_RESEND_NS);
    moving.segment_id = first.segment_id;
    ex.observe(Some(&moving), true, &mut out);
    moving.stamp_ns += 10 * SEGMENT_RESEND_NS;
    ex.observe(Some(&moving), true, &mut out);
    assert_eq!(out.segments.len(), 3);
    assert!(
        ex.messages.iter().any(|m| m.contains("sent again")),
        "{:?}",
        ex.messages
    );
    assert_eq!(ex.journal().issued.len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A teleop action's assist definition goes out again every `ASSIST_REPUBLISH_NS` while the
/// action lasts (one a lost sample never brought arrives after all; the assist service keeps
/// an unchanged one as it is), the same definition each time; not before, not after the step.
#[test]
fn a_teleop_steps_assist_definition_is_published_again_while_it_lasts() {
    use hmctr_executive::executor::ASSIST_REPUBLISH_NS;
    let dir = state_dir("assist-again");
    let (mut ex, _) = Executor::new(Titan2::nominal(), dir.clone(), 1.0);
    let mut out = Record::default();
    let plan = "1 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15\n\
                2 teleop_assist function planar gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1180.7\n\
                3 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15\n";
    assert!(ex.load_plan("assist.plan", plan, false, true).accepted);
    start(&mut ex, &mut out);
    let first = *out.segments.last().unwrap();
    let at = |ns: u64| ServoState {
        stamp_ns: ns,
        ..servo(Some(&first))
    };
    // The move is done: the teleop step is issued, its definition published once.
    let t0 = 5_000_000_000;
    ex.observe(Some(&at(t0)), true, &mut out);
    let published = out.assists.len();
    let cfg = *out.assists.last().unwrap();
    // Counted from the first look at the servo during the step.
    ex.observe(Some(&at(t0 + 1)), true, &mut out);
    ex.observe(Some(&at(t0 + ASSIST_REPUBLISH_NS)), true, &mut out);
    assert_eq!(out.assists.len(), published);
    ex.observe(Some(&at(t0 + 1 + ASSIST_REPUBLISH_NS)), true, &mut out);
    assert_eq!(out.assists.len(), published + 1);
    assert_eq!(*out.assists.last().unwrap(), cfg);
    assert_eq!(ex.mode().controller_mode, ControllerMode::Teleopas as u8);
    assert!(
        ex.stimulus(Stimulus::Next, Source::Operator, &mut out)
            .accepted
    );
    let after = out.assists.len();
    ex.observe(Some(&at(t0 + 5 * ASSIST_REPUBLISH_NS)), true, &mut out);
    assert_eq!(
        out.assists.len(),
        after,
        "the move after it publishes no definition"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue #17: `hmctl assist off` in IDLE left planar "in force" until the next teleop. What is
/// in force is what the assist service is sent: leaving teleop withdraws the definition, a
/// choice made outside teleop is only a choice, and entering teleop publishes it again.
#[test]
fn no_assist_is_in_force_outside_teleop_and_assist_show_says_so_at_once() {
    use shared_types::assist_fn::PLANAR;
    let (mut ex, _) = Executor::new(Titan2::nominal(), state_dir("inforce"), 1.0);
    let mut out = Record::default();
    ex.observe(Some(&servo(None)), true, &mut out);
    let def =
        "function planar gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1180.7";
    assert!(ex.define_assist(def, &mut out).accepted);
    assert!(
        ex.stimulus(Stimulus::ManualTeleop, Source::Operator, &mut out)
            .accepted
    );
    assert!(ex.select_assist(PLANAR, &mut out).accepted);
    ex.observe(Some(&servo(None)), true, &mut out);
    assert_eq!(out.assists.last().unwrap().functions, PLANAR);
    assert!(ex.show_assist().message.ends_with("planar"));

    // Back to IDLE: withdrawn at once, not at the next teleop.
    assert!(
        ex.stimulus(Stimulus::Idle, Source::Operator, &mut out)
            .accepted
    );
    assert_eq!(out.assists.last().unwrap().functions, 0);
    assert!(
        ex.show_assist().message.ends_with("none"),
        "{}",
        ex.show_assist().message
    );
    let sent = out.assists.len();
    ex.observe(Some(&servo(None)), true, &mut out);
    assert_eq!(out.assists.len(), sent, "withdrawn once, not every cycle");

    // Off in IDLE is a choice for the next teleop; nothing is in force either way.
    let a = ex.select_assist(0, &mut out);
    assert!(a.accepted && a.message.contains("none"), "{}", a.message);
    assert!(ex.select_assist(PLANAR, &mut out).accepted);
    assert!(ex.show_assist().message.ends_with("none"));
    assert!(
        ex.stimulus(Stimulus::ManualTeleop, Source::Operator, &mut out)
            .accepted
    );
    assert_eq!(
        out.assists.last().unwrap().functions,
        PLANAR,
        "teleop publishes it again"
    );
}

/// Issue #17: `plan show` said "running" for a step of a paused plan. The step in progress is
/// running while the plan runs and paused while it waits for Continue.
#[test]
fn the_step_in_progress_is_paused_not_running_while_the_plan_waits() {
    use shared_types::StepState;
    let (mut ex, _) = Executor::new(Titan2::nominal(), state_dir("pausedstep"), 1.0);
    let mut out = Record::default();
    ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true);
    start(&mut ex, &mut out);
    let state_of = |ex: &Executor, i: usize| StepState::from_u8(ex.step_statuses()[i].state);
    assert_eq!(state_of(&ex, 0), Some(StepState::Running));
    assert!(
        ex.stimulus(Stimulus::Pause, Source::Operator, &mut out)
            .accepted
    );
    assert_eq!(state_of(&ex, 0), Some(StepState::Paused));
    assert_eq!(state_of(&ex, 1), Some(StepState::Pending));
    assert!(
        ex.stimulus(Stimulus::Continue, Source::Operator, &mut out)
            .accepted
    );
    assert_eq!(state_of(&ex, 0), Some(StepState::Running));
}

/// Issue #16: a move finished only when the gripper came within 0.02 of its command, with no
/// timeout: a grasp stopped by the saw's handle left the plan waiting for ever. A move whose
/// time is over and that does not settle within the timeout pauses the plan, which says what
/// did not arrive; Continue tries again.
#[test]
fn a_move_that_does_not_settle_pauses_the_plan_and_names_what_did_not_arrive() {
    use hmctr_executive::executor::SETTLE_TIMEOUT_NS;
    let (mut ex, _) = Executor::new(Titan2::nominal(), state_dir("settle"), 1.0);
    let mut out = Record::default();
    ex.load_plan("fig3.plan", &fixture("fig3.plan"), false, true);
    start(&mut ex, &mut out);
    let seg = *out.segments.last().unwrap();
    // At the goal, the trajectory over, but the gripper held short of its command.
    let stuck = |t: u64| {
        let mut s = servo(None);
        s.q = seg.q_goal;
        s.segment_id = seg.segment_id;
        s.segment_progress = 1.0;
        s.gripper = seg.gripper - 0.3;
        s.stamp_ns = t;
        s
    };
    let t0 = 10_000_000_000;
    ex.observe(Some(&stuck(t0)), true, &mut out);
    ex.observe(Some(&stuck(t0 + SETTLE_TIMEOUT_NS / 2)), true, &mut out);
    assert_eq!(
        ex.state.sub,
        SubchainState::Exec,
        "still within the timeout"
    );
    ex.observe(Some(&stuck(t0 + SETTLE_TIMEOUT_NS)), true, &mut out);
    assert_eq!(ex.state.sub, SubchainState::Pause);
    let said = ex.messages.last().unwrap();
    assert!(
        said.contains("did not settle") && said.contains("the gripper stopped at"),
        "{said}"
    );
    assert_eq!(
        ex.journal().completed,
        Vec::<u32>::new(),
        "nothing done by timing out"
    );
    // Continue: the same move again, with a fresh timeout.
    assert!(
        ex.stimulus(Stimulus::Continue, Source::Operator, &mut out)
            .accepted
    );
    ex.observe(Some(&stuck(t0 + 2 * SETTLE_TIMEOUT_NS)), true, &mut out);
    assert_eq!(ex.state.sub, SubchainState::Exec);
}
