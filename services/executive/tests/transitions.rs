//! Every state × every stimulus gives the documented next state or a refusal (README,
//! "Executive transitions"). The table below is that documentation, as data.

use hmctr_executive::fsm::{transition, ActionKind, Effect, Health, Outcome, Source, State};
use shared_types::{FsmState, Stimulus, SubchainState};

const STIMULI: [Stimulus; 10] = [
    Stimulus::Autoexec,
    Stimulus::ManualTeleop,
    Stimulus::Idle,
    Stimulus::Estop,
    Stimulus::Execute,
    Stimulus::Pause,
    Stimulus::Continue,
    Stimulus::Teleop,
    Stimulus::Quit,
    Stimulus::Next,
];

fn healthy(action: Option<ActionKind>) -> Health {
    Health {
        servo: true,
        servo_estop: false,
        master: true,
        plan_loaded: true,
        action_in_progress: action,
    }
}

/// (state, action in progress, results in STIMULI order: a next state or "-" for refused).
/// The same table as the README's "Executive transitions".
#[rustfmt::skip]
fn documented() -> Vec<(State, Option<ActionKind>, [&'static str; 10])> {
    use SubchainState as C;
    use ActionKind::{Move, Teleop};
    let idle = State::IDLE;
    let teleop = State { fsm: FsmState::ManualTeleop, sub: C::None };
    let estop = State { fsm: FsmState::Estop, sub: C::None };
    let (pause, exec, unplan, end) =
        (State::auto(C::Pause), State::auto(C::Exec), State::auto(C::UnplanTeleop), State::auto(C::EndPlan));
    //        state   action        Autoexec      ManualTeleop     Idle    Estop    Execute      Pause         Continue     Teleop                 Quit    Next
    vec![
        (idle,   None,         ["AUTO/PAUSE", "MANUAL_TELEOP", "-",    "ESTOP", "-",         "-",          "-",         "-",                   "-",    "-"]),
        (teleop, None,         ["-",          "-",             "IDLE", "ESTOP", "-",         "-",          "-",         "-",                   "-",    "-"]),
        (estop,  None,         ["-",          "-",             "IDLE", "-",     "-",         "-",          "-",         "-",                   "-",    "-"]),
        (pause,  None,         ["-",          "-",             "-",    "ESTOP", "AUTO/EXEC", "-",          "-",         "AUTO/UNPLAN_TELEOP",  "IDLE", "-"]),
        (pause,  Some(Move),   ["-",          "-",             "-",    "ESTOP", "AUTO/EXEC", "-",          "AUTO/EXEC", "AUTO/UNPLAN_TELEOP",  "IDLE", "-"]),
        (exec,   Some(Move),   ["-",          "-",             "-",    "ESTOP", "-",         "AUTO/PAUSE", "-",         "-",                   "-",    "-"]),
        (exec,   Some(Teleop), ["-",          "-",             "-",    "ESTOP", "-",         "AUTO/PAUSE", "-",         "-",                   "-",    "AUTO/EXEC"]),
        (unplan, None,         ["-",          "-",             "-",    "ESTOP", "-",         "AUTO/PAUSE", "-",         "-",                   "-",    "-"]),
        (end,    Some(Move),   ["-",          "-",             "-",    "ESTOP", "-",         "AUTO/PAUSE", "-",         "-",                   "-",    "-"]),
        (end,    Some(Teleop), ["-",          "-",             "-",    "ESTOP", "-",         "AUTO/PAUSE", "-",         "-",                   "-",    "IDLE"]),
    ]
}

fn name(s: State) -> String {
    match s.fsm {
        FsmState::Autoexec => format!("AUTO/{}", upper(s.sub.name())),
        f => upper(f.name()),
    }
}

fn upper(camel: &str) -> String {
    let mut out = String::new();
    for (i, c) in camel.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

#[test]
fn every_state_and_stimulus_gives_the_documented_result() {
    let mut checked = 0;
    for (state, action, row) in documented() {
        for (stim, want) in STIMULI.iter().zip(row) {
            let got = transition(state, *stim, &healthy(action), Source::Operator);
            let label = format!("{} ({action:?}) + {}", name(state), upper(stim.name()));
            match (got, want) {
                (Outcome::Refused(why), "-") => {
                    assert!(!why.is_empty(), "{label}: a refusal says why")
                }
                (Outcome::Go(next, _), w) => assert_eq!(name(next), w, "{label}"),
                (Outcome::Refused(why), w) => panic!("{label}: refused ({why}), documented → {w}"),
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 100);
}

#[test]
fn the_servo_finishes_moves_and_the_operator_finishes_teleop_episodes() {
    use SubchainState as C;
    let mv = healthy(Some(ActionKind::Move));
    let tp = healthy(Some(ActionKind::Teleop));
    let exec = State::auto(C::Exec);
    assert_eq!(
        transition(exec, Stimulus::Next, &mv, Source::Servo),
        Outcome::Go(exec, Effect::Fetch)
    );
    assert!(
        matches!(transition(exec, Stimulus::Next, &mv, Source::Operator), Outcome::Refused(w) if w.contains("servo"))
    );
    assert!(matches!(
        transition(exec, Stimulus::Next, &tp, Source::Servo),
        Outcome::Refused(_)
    ));
    let end = State::auto(C::EndPlan);
    assert_eq!(
        transition(end, Stimulus::Next, &mv, Source::Servo),
        Outcome::Go(State::IDLE, Effect::Finish)
    );
}

#[test]
fn continue_resumes_the_same_action_and_execute_never_skips_it() {
    let pause = State::auto(SubchainState::Pause);
    let h = healthy(Some(ActionKind::Move));
    let exec = State::auto(SubchainState::Exec);
    assert_eq!(
        transition(pause, Stimulus::Continue, &h, Source::Operator),
        Outcome::Go(exec, Effect::Resume)
    );
    assert_eq!(
        transition(pause, Stimulus::Execute, &h, Source::Operator),
        Outcome::Go(exec, Effect::Resume)
    );
    let none = healthy(None);
    assert_eq!(
        transition(pause, Stimulus::Execute, &none, Source::Operator),
        Outcome::Go(exec, Effect::Fetch)
    );
}

#[test]
fn transition_components_refuse_with_what_is_missing_and_leave_the_state() {
    let idle = State::IDLE;
    let cases = [
        (
            Health {
                servo: false,
                ..healthy(None)
            },
            Stimulus::Autoexec,
            "servo",
        ),
        (
            Health {
                servo_estop: true,
                ..healthy(None)
            },
            Stimulus::Autoexec,
            "e-stop",
        ),
        (
            Health {
                plan_loaded: false,
                ..healthy(None)
            },
            Stimulus::Autoexec,
            "plan",
        ),
        (
            Health {
                master: false,
                ..healthy(None)
            },
            Stimulus::ManualTeleop,
            "mini-master",
        ),
        (
            Health {
                servo: false,
                ..healthy(None)
            },
            Stimulus::ManualTeleop,
            "servo",
        ),
    ];
    for (h, stim, what) in cases {
        match transition(idle, stim, &h, Source::Operator) {
            Outcome::Refused(why) => assert!(why.contains("ERROR") && why.contains(what), "{why}"),
            o => panic!("{stim:?} with {h:?}: {o:?}"),
        }
    }
    let estop = State {
        fsm: FsmState::Estop,
        sub: SubchainState::None,
    };
    let latched = Health {
        servo_estop: true,
        ..healthy(None)
    };
    assert!(
        matches!(transition(estop, Stimulus::Idle, &latched, Source::Operator), Outcome::Refused(w) if w.contains("reset"))
    );
    // Teleop inside AUTOEXEC needs the master too.
    let pause = State::auto(SubchainState::Pause);
    let no_master = Health {
        master: false,
        ..healthy(None)
    };
    assert!(
        matches!(transition(pause, Stimulus::Teleop, &no_master, Source::Operator), Outcome::Refused(w) if w.contains("mini-master"))
    );
}

#[test]
fn estop_is_accepted_from_every_state_but_estop() {
    for (state, action, _) in documented() {
        let got = transition(state, Stimulus::Estop, &healthy(action), Source::Operator);
        if state.fsm == FsmState::Estop {
            assert!(matches!(got, Outcome::Refused(_)));
        } else {
            assert!(
                matches!(got, Outcome::Go(s, Effect::Estop) if s.fsm == FsmState::Estop),
                "{state:?}"
            );
        }
    }
}
