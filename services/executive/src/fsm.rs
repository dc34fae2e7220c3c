//! The executive's state machines, exactly as seed B.2.3 and B.2.3.1 draw them, without I/O.
//!
//! Main FSM: IDLE, AUTOEXEC, MANUAL_TELEOP, ESTOP. AUTOEXEC is the subchain START → PAUSE →
//! EXEC / UNPLAN TELEOP → END PLAN → END, with ERROR. The transition components (StartAuto,
//! StartTeleop, BackToIdle) check the hardware they need and return OK or ERROR; on ERROR the
//! state does not change and the refusal says what was missing. FetchandParse returns CONT,
//! DONE or ERROR.
//!
//! Pause and Continue during a move: PAUSE brings the arm to rest (the servo decelerates and
//! holds) and keeps the action in progress. CONTINUE — or EXECUTE — resumes that same action
//! toward the same goal: nothing is skipped and nothing is issued twice. CONTINUE with no
//! action in progress is refused ("use Execute"); EXECUTE with none fetches the next one.

use shared_types::{FsmState, Stimulus, SubchainState};

/// Where the executive is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct State {
    pub fsm: FsmState,
    /// `SubchainState::None` outside AUTOEXEC.
    pub sub: SubchainState,
}

impl State {
    pub const IDLE: State = State {
        fsm: FsmState::Idle,
        sub: SubchainState::None,
    };
    pub const fn auto(sub: SubchainState) -> State {
        State {
            fsm: FsmState::Autoexec,
            sub,
        }
    }
}

/// What the transition components see of the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Health {
    /// Servo state fresh and its controller link healthy.
    pub servo: bool,
    /// The servo's e-stop is latched.
    pub servo_estop: bool,
    /// Mini-master state fresh and its link healthy.
    pub master: bool,
    /// A checked plan is loaded.
    pub plan_loaded: bool,
    /// The plan action in progress, if any, and whether it is an operator teleop episode.
    pub action_in_progress: Option<ActionKind>,
}

/// The kind of the action in progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionKind {
    Move,
    Teleop,
}

/// The result of FetchandParse (seed B.2.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fetched {
    /// An action was issued and more follow.
    Cont,
    /// The last action was issued.
    Done,
    /// The plan could not be read on.
    Error,
}

/// What the executive must do after a transition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    None,
    /// Run FetchandParse and feed its result to [`after_fetch`].
    Fetch,
    /// Resume the action in progress (same segment, same goal).
    Resume,
    /// Hold the arm (servo PAUSE) but keep the action in progress.
    Hold,
    /// Operator teleoperation (servo TELEOP with the master).
    Teleop,
    /// Latch the servo's e-stop.
    Estop,
    /// Leave AUTOEXEC: the plan ran to its end, or was abandoned.
    Finish,
}

/// The outcome of a stimulus: the next state and what to do, or a refusal saying why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Go(State, Effect),
    Refused(String),
}

fn go(s: State, e: Effect) -> Outcome {
    Outcome::Go(s, e)
}
fn no(why: &str) -> Outcome {
    Outcome::Refused(why.to_string())
}

/// A transition component that checks the hardware it needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    StartAuto,
    StartTeleop,
}

impl std::fmt::Display for Component {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Component::StartAuto => "StartAuto",
            Component::StartTeleop => "StartTeleop",
        })
    }
}

/// Why a transition component returned ERROR: what was missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ComponentError {
    #[error("{0}: ERROR, the servo is not running or has no arm link")]
    NoServo(Component),
    #[error("{0}: ERROR, the servo's e-stop is latched (reset it first)")]
    EstopLatched(Component),
    #[error("StartAuto: ERROR, no task plan is loaded")]
    NoPlan,
    #[error("StartTeleop: ERROR, the mini-master is not connected")]
    NoMaster,
    #[error("BackToIdle: ERROR, the servo's e-stop is still latched (hmctl reset)")]
    EstopStillLatched,
}

/// The servo checks StartAuto and StartTeleop share.
fn servo_ready(c: Component, h: &Health) -> Result<(), ComponentError> {
    if !h.servo {
        return Err(ComponentError::NoServo(c));
    }
    if h.servo_estop {
        return Err(ComponentError::EstopLatched(c));
    }
    Ok(())
}

/// StartAuto(): the servo must be there; a plan must be loaded.
fn start_auto(h: &Health) -> Result<(), ComponentError> {
    servo_ready(Component::StartAuto, h)?;
    if !h.plan_loaded {
        return Err(ComponentError::NoPlan);
    }
    Ok(())
}

/// StartTeleop(): the servo and the mini-master must be there.
fn start_teleop(h: &Health) -> Result<(), ComponentError> {
    servo_ready(Component::StartTeleop, h)?;
    if !h.master {
        return Err(ComponentError::NoMaster);
    }
    Ok(())
}

/// BackToIdle(): from ESTOP only once the servo's e-stop is reset.
fn back_to_idle(from: FsmState, h: &Health) -> Result<(), ComponentError> {
    if from == FsmState::Estop && h.servo_estop {
        return Err(ComponentError::EstopStillLatched);
    }
    Ok(())
}

/// Who sent a stimulus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A key on the mini-master, hmctl.
    Operator,
    /// The executive itself: the servo reported the move done.
    Servo,
}

/// The whole transition table.
pub fn transition(s: State, stim: Stimulus, h: &Health, src: Source) -> Outcome {
    use FsmState as F;
    use Stimulus as S;
    use SubchainState as C;
    if stim == S::Estop {
        return if s.fsm == F::Estop {
            no("already in ESTOP")
        } else {
            go(
                State {
                    fsm: F::Estop,
                    sub: C::None,
                },
                Effect::Estop,
            )
        };
    }
    match (s.fsm, stim) {
        (F::Idle, S::Autoexec) => match start_auto(h) {
            // START goes on to PAUSE by itself: the operator then says Execute.
            Ok(()) => go(State::auto(C::Pause), Effect::Hold),
            Err(e) => Outcome::Refused(e.to_string()),
        },
        (F::Idle, S::ManualTeleop) => match start_teleop(h) {
            Ok(()) => go(
                State {
                    fsm: F::ManualTeleop,
                    sub: C::None,
                },
                Effect::Teleop,
            ),
            Err(e) => Outcome::Refused(e.to_string()),
        },
        (F::Idle, S::Idle) => no("already IDLE"),
        (F::Idle, _) => no("not in AUTOEXEC: choose Autoexec or Teleop first"),

        (F::ManualTeleop, S::Idle) => match back_to_idle(s.fsm, h) {
            Ok(()) => go(State::IDLE, Effect::Hold),
            Err(e) => Outcome::Refused(e.to_string()),
        },
        (F::ManualTeleop, _) => no("in MANUAL_TELEOP: only Idle or Estop"),

        (F::Estop, S::Idle) => match back_to_idle(s.fsm, h) {
            Ok(()) => go(State::IDLE, Effect::Hold),
            Err(e) => Outcome::Refused(e.to_string()),
        },
        (F::Estop, _) => no("in ESTOP: only Idle leads out (after the e-stop reset)"),

        (F::Autoexec, S::Idle) | (F::Autoexec, S::Autoexec) | (F::Autoexec, S::ManualTeleop) => {
            no("in AUTOEXEC: Quit to leave, Teleop for an unplanned episode")
        }
        (F::Autoexec, _) => subchain(s.sub, stim, h, src),
    }
}

fn subchain(sub: SubchainState, stim: Stimulus, h: &Health, src: Source) -> Outcome {
    use Stimulus as S;
    use SubchainState as C;
    // NEXT finishes the action in progress: a move only when the servo says it is done, a
    // teleop episode only when the operator says so.
    let next_ok = match (h.action_in_progress, src) {
        (Some(ActionKind::Move), Source::Servo) => Ok(()),
        (Some(ActionKind::Move), Source::Operator) => {
            Err("the arm is moving: NEXT comes from the servo when the move is done")
        }
        (Some(ActionKind::Teleop), Source::Operator) => Ok(()),
        (Some(ActionKind::Teleop), Source::Servo) => Err("a teleop episode ends by the operator"),
        (None, _) => Err("no action in progress"),
    };
    match (sub, stim) {
        (C::Pause, S::Execute) | (C::Pause, S::Continue) if h.action_in_progress.is_some() => {
            if !h.servo {
                return no("the servo is not running or has no arm link");
            }
            go(State::auto(C::Exec), Effect::Resume)
        }
        (C::Pause, S::Execute) => {
            if !h.servo {
                return no("the servo is not running or has no arm link");
            }
            go(State::auto(C::Exec), Effect::Fetch)
        }
        (C::Pause, S::Continue) => no("nothing to continue: use Execute"),
        (C::Pause, S::Quit) => go(State::IDLE, Effect::Finish),
        (C::Pause, S::Teleop) => match start_teleop(h) {
            Ok(()) => go(State::auto(C::UnplanTeleop), Effect::Teleop),
            Err(e) => Outcome::Refused(e.to_string()),
        },
        (C::Pause, S::Pause) => no("already paused"),
        (C::Pause, S::Next) => no("paused: nothing is running to finish"),
        // Handled by the main FSM before the subchain sees them.
        (C::Pause, S::Autoexec | S::ManualTeleop | S::Idle | S::Estop) => {
            no("in AUTOEXEC: Quit to leave, Teleop for an unplanned episode")
        }

        (C::Exec, S::Pause) => go(State::auto(C::Pause), Effect::Hold),
        (C::Exec, S::Next) => match next_ok {
            Ok(()) => go(State::auto(C::Exec), Effect::Fetch),
            Err(e) => no(e),
        },
        (C::Exec, S::Quit) => no("executing: Pause first, then Quit"),
        (C::Exec, _) => no("executing: Pause, Next or Estop"),

        (C::UnplanTeleop, S::Pause) => go(State::auto(C::Pause), Effect::Hold),
        (C::UnplanTeleop, _) => no("unplanned teleop: Pause to go back, or Estop"),

        (C::EndPlan, S::Next) => match next_ok {
            Ok(()) => go(State::IDLE, Effect::Finish),
            Err(e) => no(e),
        },
        (C::EndPlan, S::Pause) => go(State::auto(C::Pause), Effect::Hold),
        (C::EndPlan, _) => no("the last action is running: Pause, Next or Estop"),

        // START, END and ERROR pass on by themselves; nothing waits in them.
        (C::Start, _) | (C::End, _) | (C::Error, _) | (C::None, _) => {
            no("the subchain is changing state: try again")
        }
    }
}

/// Where FetchandParse's result leads (from EXEC).
pub fn after_fetch(f: Fetched) -> (State, Effect) {
    match f {
        Fetched::Cont => (State::auto(SubchainState::Exec), Effect::None),
        Fetched::Done => (State::auto(SubchainState::EndPlan), Effect::None),
        // ERROR → END → IDLE, with the message.
        Fetched::Error => (State::IDLE, Effect::Finish),
    }
}
