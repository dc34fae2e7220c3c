//! The plan executor: the FSM of [`crate::fsm`] applied to a loaded plan, the servo and the
//! operator. No I/O: requests come in as calls, what must be published goes out through
//! [`Outputs`], and every change of progress is written to the journal before it is acted on.

use std::path::PathBuf;

use hmctr_kinematics::{Joints, Titan2};
use hmctr_plan::{Action, CheckOptions, ParseOptions, Plan};
use shared_types::{
    assist_fn, AssistConfig, ControllerMode, ExecutiveReply, FsmState, Segment, ServoFaults,
    ServoState, StepAction, StepState, StepStatus, Stimulus, SubchainState, Text,
};

use crate::fsm::{
    after_fetch, transition, ActionKind, Effect, Fetched, Health, Outcome, Source, State,
};
use crate::journal::{InProgress, Journal};

/// Where the executor's decisions go (iceoryx2 in the service, a recorder in tests).
pub trait Outputs {
    fn segment(&mut self, segment: Segment);
    fn assist(&mut self, config: AssistConfig);
    fn estop(&mut self, reason: &str);
}

/// An answer for the operator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Answer {
    pub accepted: bool,
    pub message: String,
    pub body: String,
}

impl Answer {
    pub fn ok(m: impl Into<String>) -> Self {
        Self {
            accepted: true,
            message: m.into(),
            body: String::new(),
        }
    }
    pub fn no(m: impl Into<String>) -> Self {
        Self {
            accepted: false,
            message: m.into(),
            body: String::new(),
        }
    }
}

pub struct Executor {
    model: Titan2,
    /// Every move's duration is multiplied by this before the check (demos, tests).
    time_scale: f64,
    state_dir: PathBuf,
    pub state: State,
    plan: Option<(Plan, Vec<Option<Joints>>)>,
    journal: Journal,
    /// The controller mode the current state and action ask the servo for.
    controller_mode: ControllerMode,
    /// Operator assist choice for MANUAL_TELEOP / unplanned teleop.
    operator_assist: u8,
    /// The operator's assist geometry (`hmctl assist set`), with its text.
    operator_definition: Option<(AssistConfig, String)>,
    /// The assist definition last published (what the assist service applies).
    published_assist: AssistConfig,
    /// Last servo and master health, refreshed by [`Executor::observe`].
    health: Health,
    servo_q: Option<Joints>,
    /// Operator messages since start, newest last (B.3.2), for status.
    pub messages: Vec<String>,
    /// The move's segment the servo has not shown yet: since when (the servo's stamp, ns).
    segment_unseen_since: Option<u64>,
    /// How often a segment was sent again because the servo had not taken it.
    pub segment_resends: u64,
    /// When a teleop action's assist definition was last published (the servo's stamp, ns).
    assist_published_at: Option<u64>,
    /// The move whose trajectory time is over but which has not settled: its segment and
    /// since when (the servo's stamp, ns).
    settling_since: Option<(u64, u64)>,
}

/// A segment the servo has not taken in this long is sent again: a sample lost between the
/// two (a publish refused while a killed process's ports were being cleaned) must not leave
/// the plan waiting for a move that never starts.
pub const SEGMENT_RESEND_NS: u64 = 250_000_000;

/// A move whose trajectory time is over (the servo's progress at 1; the servo stretches a
/// move too fast for the joints, so its time is the real one) must settle within this, or
/// the plan pauses and says what did not arrive (issue #16: a grasp stopped by the saw's
/// handle left B-14's step 3 waiting for ever).
pub const SETTLE_TIMEOUT_NS: u64 = 3_000_000_000;
/// The gripper has arrived within this of its command (the servo's settle tolerance).
pub const GRIPPER_ARRIVED: f64 = 0.02;

/// A teleop action's assist definition is published again this often: the assist service
/// keeps an unchanged definition as it is (its approach and alignment go on), and one that a
/// lost sample never brought it arrives after all.
pub const ASSIST_REPUBLISH_NS: u64 = 1_000_000_000;

impl Executor {
    /// Starts from the journal in `state_dir`, if any: a plan that was running comes back in
    /// AUTOEXEC / PAUSE at the action that did not finish. Motion never restarts by itself.
    pub fn new(model: Titan2, state_dir: PathBuf, time_scale: f64) -> (Self, Vec<String>) {
        let mut notes = Vec::new();
        let mut ex = Executor {
            model,
            time_scale,
            state_dir,
            state: State::IDLE,
            plan: None,
            journal: Journal::default(),
            controller_mode: ControllerMode::Pause,
            operator_assist: 0,
            operator_definition: None,
            published_assist: AssistConfig::default(),
            health: Health::default(),
            servo_q: None,
            messages: Vec::new(),
            segment_unseen_since: None,
            settling_since: None,
            segment_resends: 0,
            assist_published_at: None,
        };
        // The operator's assist first: the journal's note (a plan resumed in PAUSE) is the
        // last word, the one a client shows as the reason for the pause.
        ex.restore_operator_assist(&mut notes);
        // Segment ids start from the clock so they never repeat across journal losses.
        let fresh_ids = shared_types::monotonic_ns() | 1;
        match Journal::load(&ex.state_dir) {
            Ok(Some(j)) => {
                let opts = ParseOptions {
                    file_name: j.plan_name.clone(),
                    legacy_typos: j.legacy,
                };
                match hmctr_plan::parse(&j.plan_text, &opts) {
                    Ok(mut plan) => {
                        hmctr_plan::scale_durations(&mut plan, ex.time_scale, &ex.model, &home());
                        let goals = ex.goals(&plan);
                        let resumed = j.in_progress.is_some() || j.cursor > 0;
                        ex.plan = Some((plan, goals));
                        ex.journal = j;
                        if resumed && ex.journal.cursor <= ex.plan_len() {
                            ex.state = State::auto(SubchainState::Pause);
                            notes.push(format!(
                                "resumed {} from the journal in AUTOEXEC/PAUSE at action {} of {}: Execute or Continue to go on",
                                ex.journal.plan_name,
                                ex.journal.in_progress.map(|p| p.index).unwrap_or(ex.journal.cursor) + 1,
                                ex.plan_len()
                            ));
                        } else {
                            notes.push(format!(
                                "plan {} loaded from the journal",
                                ex.journal.plan_name
                            ));
                        }
                    }
                    Err(e) => notes.push(format!(
                        "the journal's plan no longer parses ({e}); no plan loaded"
                    )),
                }
            }
            Ok(None) => {}
            Err(c) => notes.push(format!(
                "journal corrupt ({}); set aside as {} — starting with no plan",
                c.reason,
                c.set_aside.display()
            )),
        }
        if ex.journal.next_segment_id == 0 {
            ex.journal.next_segment_id = fresh_ids;
        }
        ex.health.plan_loaded = ex.plan.is_some();
        ex.sync_health();
        ex.messages.extend(notes.iter().cloned());
        (ex, notes)
    }

    /// The operator's assist definition and choice outlive the process, as the journal does:
    /// a restarted executive applies what the operator set, not nothing.
    fn operator_assist_file(&self) -> PathBuf {
        self.state_dir.join(OPERATOR_ASSIST_FILE)
    }

    fn save_operator_assist(&mut self) {
        let text = match &self.operator_definition {
            None => String::new(),
            Some((_, def)) => format!(
                "# The operator's assist (hmctl assist set, the mini-master's choice), kept by the executive.\nchoice {}\ndefinition {}\n",
                self.operator_assist,
                def.replace('\n', " ")
            ),
        };
        let path = self.operator_assist_file();
        let written = if text.is_empty() {
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            }
        } else {
            std::fs::create_dir_all(&self.state_dir)
                .and_then(|()| hmctr_runtime::fs::write_atomic(&path, text.as_bytes()))
        };
        if let Err(e) = written {
            self.say(format!(
                "cannot keep the operator's assist in {}: {e}",
                path.display()
            ));
        }
    }

    fn restore_operator_assist(&mut self, notes: &mut Vec<String>) {
        let path = self.operator_assist_file();
        let Ok(text) = std::fs::read_to_string(&path) else {
            return;
        };
        let (mut choice, mut def) = (None, None);
        for line in text.lines() {
            if let Some(c) = line.strip_prefix("choice ") {
                choice = c.trim().parse::<u8>().ok();
            } else if let Some(d) = line.strip_prefix("definition ") {
                def = Some(d.trim().to_string());
            }
        }
        match def.as_deref().map(checked_definition) {
            Some(Ok(cfg)) => {
                let choice = choice.unwrap_or(cfg.functions) & cfg.functions;
                self.operator_definition = def.map(|d| (cfg, d));
                self.operator_assist = choice;
                notes.push(format!(
                    "the operator's assist restored: {} defined, {} chosen",
                    assist_fn::names(cfg.functions),
                    assist_fn::names(choice)
                ));
            }
            Some(Err(e)) => notes.push(format!(
                "{}: the operator's assist not restored: {e}",
                path.display()
            )),
            None => notes.push(format!(
                "{}: no `definition` line; the operator's assist not restored",
                path.display()
            )),
        }
    }

    fn plan_len(&self) -> usize {
        self.plan.as_ref().map(|(p, _)| p.steps.len()).unwrap_or(0)
    }

    /// Joint goals of every move, solved in order (the plan passed its check with them).
    fn goals(&self, plan: &Plan) -> Vec<Option<Joints>> {
        let start = self.servo_q.unwrap_or_else(home);
        let report = hmctr_plan::check(plan, &self.model, &start, &CheckOptions::default());
        report.steps.iter().map(|s| s.q_goal).collect()
    }

    fn sync_health(&mut self) {
        self.health.plan_loaded = self.plan.is_some();
        self.health.action_in_progress = self.journal.in_progress.map(|p| self.kind_at(p.index));
    }

    fn kind_at(&self, index: usize) -> ActionKind {
        match self
            .plan
            .as_ref()
            .and_then(|(p, _)| p.steps.get(index))
            .map(|s| &s.action)
        {
            Some(Action::Move(_)) => ActionKind::Move,
            _ => ActionKind::Teleop,
        }
    }

    /// Writes the journal; false (and said) when it could not be written.
    fn save(&mut self) -> bool {
        if self.plan.is_none() {
            return true;
        }
        match self.journal.save(&self.state_dir) {
            Ok(()) => true,
            Err(e) => {
                self.say(format!(
                    "cannot write the journal in {}: {e}",
                    self.state_dir.display()
                ));
                false
            }
        }
    }

    /// Before any action reaches the servo, the journal must hold it: exactly once across
    /// restarts depends on it. When it cannot be written (a full disk), the plan pauses in
    /// front of the action; Continue writes it again and goes on.
    fn pause_unjournaled(&mut self, index: usize) -> String {
        self.state = State::auto(SubchainState::Pause);
        self.controller_mode = ControllerMode::Pause;
        let m = format!(
            "step {} not started: its journal entry cannot be written: paused; make room in {} and Continue",
            self.step_number(index),
            self.state_dir.display()
        );
        self.say(m.clone());
        m
    }

    fn say(&mut self, m: String) {
        tracing::info!("{m}");
        self.messages.push(m);
        if self.messages.len() > 50 {
            self.messages.remove(0);
        }
    }

    /// What the servo and master look like now; returns a NEXT when the servo finished the
    /// move in progress.
    pub fn observe(
        &mut self,
        servo: Option<&ServoState>,
        master_healthy: bool,
        out: &mut dyn Outputs,
    ) {
        self.watch(servo, master_healthy, out);
        self.withdraw_assist_outside_teleop(out);
    }

    fn watch(&mut self, servo: Option<&ServoState>, master_healthy: bool, out: &mut dyn Outputs) {
        self.health.servo = servo.is_some_and(|s| s.link_healthy == 1);
        self.health.servo_estop = servo.is_some_and(|s| s.estop_latched == 1);
        self.health.master = master_healthy;
        if let Some(s) = servo {
            self.servo_q = Some(Joints::from(s.q));
        }
        // The servo's own e-stop (master key, hmctl) takes the FSM to ESTOP too.
        if self.health.servo_estop && self.state.fsm != FsmState::Estop {
            self.say("e-stop latched at the servo: ESTOP".into());
            self.enter(
                State {
                    fsm: FsmState::Estop,
                    sub: SubchainState::None,
                },
                Effect::None,
                out,
            );
            return;
        }
        // The servo stopped following (its arm link dropped, or it needs re-arming): pause
        // the plan and say so; the operator decides when to continue. Never re-armed behind
        // the operator's back.
        let running = matches!(self.state.sub, SubchainState::Exec | SubchainState::EndPlan);
        let disarmed = servo.is_none_or(|s| {
            s.link_healthy == 0
                || ServoFaults::from_bits_retain(s.faults).contains(ServoFaults::NOT_ARMED)
        });
        if running && self.state.fsm == FsmState::Autoexec && disarmed {
            let n = self
                .journal
                .in_progress
                .map(|p| self.step_number(p.index))
                .unwrap_or(0);
            self.state = State::auto(SubchainState::Pause);
            self.controller_mode = ControllerMode::Pause;
            self.say(format!("the servo stopped following (arm link lost or servo restarted) during step {n}: paused; Continue to resume"));
            return;
        }
        if let (Some(s), Some(p)) = (servo, self.journal.in_progress) {
            let running = matches!(self.state.sub, SubchainState::Exec | SubchainState::EndPlan);
            if running && p.segment_id != 0 && s.segment_id != p.segment_id {
                let since = *self.segment_unseen_since.get_or_insert(s.stamp_ns);
                if s.stamp_ns.saturating_sub(since) >= SEGMENT_RESEND_NS {
                    let n = self.step_number(p.index);
                    // The servo refuses this move: sending it again cannot help. Pause and
                    // say why, rather than resend for ever.
                    if ServoFaults::from_bits_retain(s.faults)
                        .contains(ServoFaults::SEGMENT_REJECTED)
                    {
                        self.segment_unseen_since = None;
                        self.state = State::auto(SubchainState::Pause);
                        self.controller_mode = ControllerMode::Pause;
                        self.say(format!(
                            "step {n}: the servo refused its move (the goal is outside the joint \
                             limits less the servo's margin, not finite, or too fast for its \
                             duration): paused; check the plan against the servo's margin, then \
                             Quit, or Continue to send it again"
                        ));
                        return;
                    }
                    self.segment_resends += 1;
                    self.say(format!(
                        "step {n}: the servo has not taken its move in {} ms: sent again",
                        SEGMENT_RESEND_NS / 1_000_000
                    ));
                    self.issue(p.index, p.segment_id, out);
                    self.segment_unseen_since = Some(s.stamp_ns);
                }
            } else {
                self.segment_unseen_since = None;
            }
            if running && p.segment_id == 0 {
                let at = *self.assist_published_at.get_or_insert(s.stamp_ns);
                if s.stamp_ns.saturating_sub(at) >= ASSIST_REPUBLISH_NS {
                    self.issue(p.index, 0, out);
                    self.assist_published_at = Some(s.stamp_ns);
                }
            } else {
                self.assist_published_at = None;
            }
            if running && p.segment_id != 0 && s.segment_id == p.segment_id && s.segment_done == 1 {
                self.settling_since = None;
                let _ = self.stimulus(Stimulus::Next, Source::Servo, out);
                return;
            }
            let over = running
                && p.segment_id != 0
                && s.segment_id == p.segment_id
                && s.segment_progress >= 1.0;
            if !over {
                self.settling_since = None;
            } else {
                let since = match self.settling_since {
                    Some((id, t)) if id == p.segment_id => t,
                    _ => {
                        self.settling_since = Some((p.segment_id, s.stamp_ns));
                        s.stamp_ns
                    }
                };
                if s.stamp_ns.saturating_sub(since) >= SETTLE_TIMEOUT_NS {
                    self.settling_since = None;
                    let why = self.what_did_not_arrive(p.index, s);
                    let n = self.step_number(p.index);
                    self.state = State::auto(SubchainState::Pause);
                    self.controller_mode = ControllerMode::Pause;
                    self.say(format!(
                        "step {n}: the move did not settle within {} s of its end: {why}; paused: \
                         Continue tries again, Quit abandons the plan",
                        SETTLE_TIMEOUT_NS / 1_000_000_000
                    ));
                }
            }
        }
    }

    /// What keeps the move of step `index` from settling: the gripper short of its command,
    /// or the joint farthest from its goal.
    fn what_did_not_arrive(&self, index: usize, s: &ServoState) -> String {
        let Some((plan, goals)) = &self.plan else {
            return "no plan".into();
        };
        let mut parts = Vec::new();
        if let Some(Action::Move(m)) = plan.steps.get(index).map(|st| &st.action) {
            if (s.gripper - m.gripper).abs() > GRIPPER_ARRIVED {
                parts.push(format!(
                    "the gripper stopped at {:.0} % of the {:.0} % commanded",
                    s.gripper * 100.0,
                    m.gripper * 100.0
                ));
            }
        }
        if let Some(Some(q)) = goals.get(index) {
            let (i, e) = (0..6)
                .map(|i| (i, (s.q[i] - q[i]).abs()))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            if parts.is_empty() || e > 0.5f64.to_radians() {
                parts.push(format!(
                    "{} is {:.2}° from its goal",
                    hmctr_kinematics::JOINT_NAMES[i],
                    e.to_degrees()
                ));
            }
        }
        parts.join(", ")
    }

    /// A stimulus from the operator or the servo.
    pub fn stimulus(&mut self, stim: Stimulus, src: Source, out: &mut dyn Outputs) -> Answer {
        self.sync_health();
        match transition(self.state, stim, &self.health, src) {
            Outcome::Refused(why) => Answer::no(why),
            Outcome::Go(next, effect) => {
                if stim == Stimulus::Next {
                    // NEXT means the action in progress is done (the servo or the operator said
                    // so); record that before anything else happens.
                    if let Some(p) = self.journal.in_progress.take() {
                        let n = self.step_number(p.index);
                        self.journal.completed.push(n);
                        // A completion that cannot be written is written with the next
                        // action's entry, before that action starts (or the plan pauses).
                        let _ = self.save();
                    }
                }
                let msg = self.enter(next, effect, out);
                Answer::ok(msg)
            }
        }
    }

    fn enter(&mut self, next: State, effect: Effect, out: &mut dyn Outputs) -> String {
        let m = self.enter_with(next, effect, out);
        self.withdraw_assist_outside_teleop(out);
        m
    }

    fn enter_with(&mut self, next: State, effect: Effect, out: &mut dyn Outputs) -> String {
        self.state = next;
        match effect {
            Effect::Estop => {
                out.estop("executive ESTOP stimulus");
                self.controller_mode = ControllerMode::Pause;
                "ESTOP".into()
            }
            Effect::Hold | Effect::None => {
                self.controller_mode = ControllerMode::Pause;
                format!("now {}", state_name(self.state))
            }
            Effect::Teleop => {
                self.controller_mode = self.operator_mode();
                self.publish_operator_assist(out);
                format!("now {}", state_name(self.state))
            }
            Effect::Finish => {
                self.controller_mode = ControllerMode::Pause;
                let m = if self.journal.in_progress.is_none()
                    && self.journal.cursor >= self.plan_len()
                {
                    "plan complete. Returning to 'Idle' state".to_string()
                } else {
                    "plan abandoned. Returning to 'Idle' state".to_string()
                };
                // A finished or abandoned plan stays loaded but starts from its first action
                // next time.
                self.journal.cursor = 0;
                self.journal.in_progress = None;
                let _ = self.save();
                self.say(m.clone());
                m
            }
            Effect::Resume => {
                let p = self.journal.in_progress.expect("resume needs an action");
                if !self.save() {
                    return self.pause_unjournaled(p.index);
                }
                self.issue(p.index, p.segment_id, out);
                format!("continuing step {}", self.step_number(p.index))
            }
            Effect::Fetch => self.fetch_and_parse(out),
        }
    }

    /// FetchandParse(): issue the next action of the plan.
    fn fetch_and_parse(&mut self, out: &mut dyn Outputs) -> String {
        let len = self.plan_len();
        if self.plan.is_none() || self.journal.cursor >= len {
            let _ = self.save();
            let m = if self.plan.is_none() {
                "Task plan file cannot be opened. Returning to 'Idle' state"
            } else {
                "no action left in the plan. Returning to 'Idle' state"
            };
            let (s, e) = after_fetch(Fetched::Error);
            self.enter(s, e, out);
            self.say(m.into());
            return m.into();
        }
        let index = self.journal.cursor;
        let segment_id = match self.kind_at(index) {
            ActionKind::Move => {
                self.journal.next_segment_id += 1;
                self.journal.next_segment_id
            }
            ActionKind::Teleop => 0,
        };
        self.journal.cursor += 1;
        self.journal.in_progress = Some(InProgress { index, segment_id });
        let n = self.step_number(index);
        self.journal.issued.push(n);
        // Written before the servo hears of it: a crash now resumes this same action.
        if !self.save() {
            return self.pause_unjournaled(index);
        }
        self.issue(index, segment_id, out);
        let fetched = if self.journal.cursor >= len {
            Fetched::Done
        } else {
            Fetched::Cont
        };
        let (s, e) = after_fetch(fetched);
        self.state = s;
        let _ = e;
        format!("step {n} issued")
    }

    fn step_number(&self, index: usize) -> u32 {
        self.plan
            .as_ref()
            .and_then(|(p, _)| p.steps.get(index))
            .map(|s| s.number)
            .unwrap_or(0)
    }

    /// Tells the servo (and the assist service) what action `index` needs.
    fn issue(&mut self, index: usize, segment_id: u64, out: &mut dyn Outputs) {
        let Some((plan, goals)) = &self.plan else {
            return;
        };
        let step = &plan.steps[index];
        match &step.action {
            Action::Move(m) => {
                let Some(q) = goals.get(index).copied().flatten() else {
                    self.say(format!(
                        "step {}: no joint goal (failed check)",
                        step.number
                    ));
                    return;
                };
                let mut q_goal = [0.0; 6];
                q_goal.copy_from_slice(q.as_slice());
                out.segment(Segment {
                    segment_id,
                    q_goal,
                    duration_s: m.duration_s,
                    gripper: m.gripper,
                    plan_step: step.number,
                    ..Default::default()
                });
                self.controller_mode = ControllerMode::Traj;
            }
            Action::TeleopManual => {
                self.publish_assist(AssistConfig::default(), out);
                self.controller_mode = ControllerMode::Teleop;
            }
            Action::TeleopAssist(def) => {
                // A step without its own definition (the seed's B-14 step 18 has none) uses
                // the operator's (`hmctl assist set`); with neither there is nothing to assist
                // with, and the operator gets plain TELEOP rather than a TELEOPAS that would
                // wait for an assist chain with no constraint to apply.
                let cfg = match (def, &self.operator_definition) {
                    (Some(d), _) => assist_config(d),
                    (None, Some((c, _))) => *c,
                    (None, None) => AssistConfig::default(),
                };
                self.publish_assist(cfg, out);
                self.controller_mode = if cfg.functions == 0 {
                    ControllerMode::Teleop
                } else {
                    ControllerMode::Teleopas
                };
            }
        }
    }

    fn operator_mode(&self) -> ControllerMode {
        if self.operator_assist == 0 {
            ControllerMode::Teleop
        } else {
            ControllerMode::Teleopas
        }
    }

    fn publish_operator_assist(&mut self, out: &mut dyn Outputs) {
        let base = self
            .operator_definition
            .as_ref()
            .map_or_else(default_assist, |(c, _)| *c);
        let cfg = AssistConfig {
            functions: self.operator_assist,
            ..base
        };
        self.publish_assist(cfg, out);
    }

    /// The assist definition in force (what was last published).
    pub fn assist_in_force(&self) -> AssistConfig {
        self.published_assist
    }

    /// The one way a definition goes out: what is published is what `assist show` and the
    /// status call in force.
    fn publish_assist(&mut self, cfg: AssistConfig, out: &mut dyn Outputs) {
        self.published_assist = cfg;
        out.assist(cfg);
    }

    /// Outside teleoperation no assist is in force: once the controller mode is neither
    /// TELEOP nor TELEOPAS, a definition still published is withdrawn, so the assist service
    /// applies nothing and `assist show` says so at once (issue #17: `assist off` in IDLE
    /// left planar "in force" until the next teleop). Entering teleop publishes it again.
    fn withdraw_assist_outside_teleop(&mut self, out: &mut dyn Outputs) {
        let teleop = matches!(
            self.controller_mode,
            ControllerMode::Teleop | ControllerMode::Teleopas
        );
        if !teleop && self.published_assist.functions != 0 {
            self.publish_assist(AssistConfig::default(), out);
        }
    }

    fn in_operator_teleop(&self) -> bool {
        self.state.fsm == FsmState::ManualTeleop || self.state.sub == SubchainState::UnplanTeleop
    }

    /// The operator chose assist functions for teleoperation (mini-master teleop screen).
    pub fn select_assist(&mut self, functions: u8, out: &mut dyn Outputs) -> Answer {
        let functions = functions
            & (assist_fn::FORCE | assist_fn::PLANAR | assist_fn::LINEAR | assist_fn::VELOCITY);
        // An assist needs its geometry (plane points, line, goal, reference wrench): from the
        // master there is only the choice. Switching to TELEOPAS without it would leave the arm
        // still under the operator's hand: refuse and stay in TELEOP.
        let defined = self
            .operator_definition
            .as_ref()
            .map_or(0, |(c, _)| c.functions);
        if functions & !defined != 0 {
            return Answer {
                accepted: false,
                // Short: the mini-master's LCD line has room for about 30 characters.
                message: "no definition".into(),
                body: "an assist needs its geometry: define it with `hmctl assist set` (or a \
                       teleop_assist plan step); the master only chooses among what is defined"
                    .into(),
            };
        }
        self.operator_assist = functions;
        self.save_operator_assist();
        let teleop = self.in_operator_teleop();
        if teleop {
            self.controller_mode = self.operator_mode();
            self.publish_operator_assist(out);
        }
        Answer::ok(format!(
            "assist {}{}",
            assist_fn::names(self.operator_assist),
            if teleop { "" } else { " (applies in teleop)" }
        ))
    }

    /// The operator's assist geometry (`hmctl assist set`): the keys of a `teleop_assist` step.
    /// Checked like a plan step and by the assist math itself (collinear points, a line of one
    /// point…); a refused definition leaves the previous one in force. Empty text clears it.
    pub fn define_assist(&mut self, text: &str, out: &mut dyn Outputs) -> Answer {
        if text.trim().is_empty() {
            self.operator_definition = None;
            return self.select_assist(0, out);
        }
        let cfg = match checked_definition(text) {
            Ok(cfg) => cfg,
            Err(message) => {
                return Answer {
                    accepted: false,
                    message,
                    body: String::new(),
                }
            }
        };
        self.operator_definition = Some((cfg, text.trim().to_string()));
        let a = self.select_assist(cfg.functions, out);
        Answer::ok(format!(
            "assist defined: {}; {}",
            assist_fn::names(cfg.functions),
            a.message
        ))
    }

    /// The operator's definition, the choice, and what the assist service was last given.
    pub fn show_assist(&self) -> Answer {
        let names = assist_fn::names;
        let mm = |p: [f64; 3]| format!("{:.1} {:.1} {:.1}", p[0] * 1e3, p[1] * 1e3, p[2] * 1e3);
        let c = &self.published_assist;
        let body = format!(
            "operator definition: {}\noperator choice: {}\nin force: {}\n  goal {} mm\n  p1 {} mm\n  p2 {} mm\n  \
             safe distance {:.1} mm, scales linear {} angular {}\n  reference wrench {:?} N, N·m \
             on {}\n  accuracy {:.1} mm, {:.3} rad",
            self.operator_definition
                .as_ref()
                .map_or("none", |(_, t)| t.as_str()),
            names(self.operator_assist),
            names(c.functions),
            mm(c.goal),
            mm(c.p1),
            mm(c.p2),
            c.safe_distance * 1e3,
            c.linear_scale,
            c.angular_scale,
            c.reference_wrench,
            shared_types::force_axis::names(c.force_axes),
            c.position_accuracy * 1e3,
            c.rotation_accuracy,
        );
        Answer {
            accepted: true,
            message: format!("assist in force: {}", names(c.functions)),
            body,
        }
    }

    /// Checks `text`; loads it if it passes and no plan is running. The loaded plan stays if
    /// this one is refused.
    pub fn load_plan(&mut self, name: &str, text: &str, legacy: bool, load: bool) -> Answer {
        let opts = ParseOptions {
            file_name: name.to_string(),
            legacy_typos: legacy,
        };
        let mut plan = match hmctr_plan::parse(text, &opts) {
            Ok(p) => p,
            Err(e) => {
                let a = Answer {
                    accepted: false,
                    message: format!("{e}"),
                    body: String::new(),
                };
                return a;
            }
        };
        let start = self.servo_q.unwrap_or_else(home);
        hmctr_plan::scale_durations(&mut plan, self.time_scale, &self.model, &start);
        let report = hmctr_plan::check(&plan, &self.model, &start, &CheckOptions::default());
        let body = format!("{report}");
        if !report.is_ok() {
            return Answer {
                accepted: false,
                message: format!("{name}: the plan fails its check; the loaded plan is unchanged"),
                body,
            };
        }
        if !load {
            return Answer {
                accepted: true,
                message: format!("{name}: check passed"),
                body,
            };
        }
        if self.state.fsm == FsmState::Autoexec {
            return Answer {
                accepted: false,
                message: "a plan is running: Quit first".into(),
                body,
            };
        }
        let goals = report.steps.iter().map(|s| s.q_goal).collect();
        let next_id = self.journal.next_segment_id;
        self.plan = Some((plan, goals));
        self.journal = Journal::new(name, text, legacy, next_id);
        let _ = self.save();
        self.sync_health();
        self.say(format!("plan {name} loaded ({} steps)", self.plan_len()));
        Answer {
            accepted: true,
            message: format!("{name} loaded"),
            body,
        }
    }

    /// The loaded plan as file text (for editing), its name in the message.
    pub fn plan_text(&self) -> Answer {
        let Some((plan, _)) = &self.plan else {
            return Answer::no("no plan loaded");
        };
        Answer {
            accepted: true,
            message: self.journal.plan_name.clone(),
            body: hmctr_plan::write(plan),
        }
    }

    /// The loaded plan's name and length; its steps with their progress are
    /// [`Executor::step_statuses`].
    pub fn show_plan(&self) -> Answer {
        let Some((plan, _)) = &self.plan else {
            return Answer::no("no plan loaded");
        };
        Answer::ok(format!(
            "{} ({} steps)",
            self.journal.plan_name,
            plan.steps.len()
        ))
    }

    /// The state's name as the message and the operator messages, one a line, as the body;
    /// the state itself is [`Executor::fill_state`] and [`Executor::step_statuses`].
    pub fn status(&self) -> Answer {
        Answer {
            accepted: true,
            message: state_name(self.state),
            body: self.messages.join("\n"),
        }
    }

    /// Every step of the loaded plan with its progress in this run (empty without a plan).
    pub fn step_statuses(&self) -> Vec<StepStatus> {
        let Some((plan, _)) = &self.plan else {
            return Vec::new();
        };
        plan.steps
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let running =
                    matches!(self.state.sub, SubchainState::Exec | SubchainState::EndPlan);
                let state = if self.journal.in_progress.is_some_and(|p| p.index == i) {
                    // Never "running" while the plan waits (issue #17).
                    if running {
                        StepState::Running
                    } else {
                        StepState::Paused
                    }
                } else if i < self.journal.cursor {
                    StepState::Done
                } else {
                    StepState::Pending
                };
                StepStatus {
                    number: s.number,
                    action: match s.action {
                        Action::Move(_) => StepAction::Move,
                        Action::TeleopManual => StepAction::TeleopManual,
                        Action::TeleopAssist(_) => StepAction::TeleopAssist,
                    } as u8,
                    state: state as u8,
                    ..Default::default()
                }
            })
            .collect()
    }

    /// Writes the executive's state into a reply's fields: FSM, subchain, the mode it asks
    /// for, the plan and where it is, the assist.
    pub fn fill_state(&self, r: &mut ExecutiveReply) {
        let p = self.journal.in_progress;
        r.fsm_state = self.state.fsm as u8;
        r.subchain_state = self.state.sub as u8;
        r.controller_mode = self.controller_mode as u8;
        r.segment_id = p.map_or(0, |p| p.segment_id);
        r.step_in_progress = p.map_or(0, |p| self.step_number(p.index));
        let loaded = self.plan.is_some();
        r.plan_name = Text::new(if loaded { &self.journal.plan_name } else { "" });
        r.plan_steps = self.plan_len() as u32;
        r.cursor = if loaded {
            self.journal.cursor as u32
        } else {
            0
        };
        r.issued = if loaded {
            self.journal.issued.len() as u32
        } else {
            0
        };
        r.completed = if loaded {
            self.journal.completed.len() as u32
        } else {
            0
        };
        r.assist_in_force = self.published_assist.functions;
        r.operator_assist = self.operator_assist;
        r.operator_defined = self
            .operator_definition
            .as_ref()
            .map_or(0, |(c, _)| c.functions);
    }

    /// What `hmctr/executive/mode` says now.
    pub fn mode(&self) -> shared_types::ExecutiveMode {
        let p = self.journal.in_progress;
        shared_types::ExecutiveMode {
            segment_id: p.map(|p| p.segment_id).unwrap_or(0),
            plan_step: p.map(|p| self.step_number(p.index)).unwrap_or(0),
            controller_mode: self.controller_mode as u8,
            fsm_state: self.state.fsm as u8,
            subchain_state: self.state.sub as u8,
            ..Default::default()
        }
    }

    pub fn journal(&self) -> &Journal {
        &self.journal
    }
}

/// The seed's defaults (2.4.1): scales 0.1, rotation accuracy 0.06 rad.
fn default_assist() -> AssistConfig {
    AssistConfig {
        linear_scale: 0.1,
        angular_scale: 0.1,
        rotation_accuracy: 0.06,
        position_accuracy: 0.005,
        ..Default::default()
    }
}

/// A plan step's assist definition as the assist service reads it, seed defaults filled in.
fn assist_config(d: &hmctr_plan::AssistDef) -> AssistConfig {
    let base = default_assist();
    AssistConfig {
        functions: d.functions_bits(),
        goal: d.goal_m.unwrap_or_default(),
        p1: d.p1_m.unwrap_or_default(),
        p2: d.p2_m.unwrap_or_default(),
        reference_wrench: d.wrench.unwrap_or_default(),
        force_axes: d.force_axes.unwrap_or(shared_types::force_axis::ALL),
        safe_distance: d.safe_distance_m.unwrap_or(0.0),
        linear_scale: d.linear_scale.unwrap_or(base.linear_scale),
        angular_scale: d.angular_scale.unwrap_or(base.angular_scale),
        ..base
    }
}

/// The simulator's home pose, used as the start of a plan check before the servo is heard.
fn home() -> Joints {
    hmctr_plan::assumed_start()
}

pub fn state_name(s: State) -> String {
    match s.fsm {
        FsmState::Autoexec => format!("AUTOEXEC/{}", s.sub.name().to_uppercase()),
        f => f.name().to_uppercase(),
    }
}

/// The file in the state directory that keeps the operator's assist.
pub const OPERATOR_ASSIST_FILE: &str = "operator-assist.txt";

/// An operator's assist definition (the keys of a `teleop_assist` step), checked like a plan
/// step and by the assist math itself (collinear points, a line of one point…).
fn checked_definition(text: &str) -> Result<AssistConfig, String> {
    let def = hmctr_plan::parse_assist_definition(text, "assist definition")
        .map_err(|e| e.to_string())?;
    let cfg = assist_config(&def);
    // The geometry must make a frame wherever the tool is: try it from the goal point and
    // from a point off every axis.
    for mip in [
        cfg.goal,
        [cfg.goal[0] + 0.37, cfg.goal[1] - 0.21, cfg.goal[2] + 0.13],
    ] {
        hmctr_assist::AssistChain::from_config(&cfg, mip)
            .map_err(|e| format!("assist definition refused: {e}"))?;
    }
    Ok(cfg)
}
