//! Talking to the executive over `hmctr/executive/control`. Texts longer than one request
//! (a plan) go in parts, and long replies (a check report, the plan text, the steps of a long
//! plan) are fetched part by part (`shared_types::TextPart`): nothing is cut.

use std::path::Path;
use std::time::Duration;

use anyhow::anyhow;
use hmctr_ipc::{Ipc, ServiceClient};
use serde::Serialize;
use shared_types::{
    assist_fn, monotonic_ns, ControlKind, ControllerMode, ExecutiveControl, ExecutiveReply,
    ExecutiveRequest, FsmState, RequestFlags, RequestSource, StepAction, StepState, StepStatus,
    Stimulus, SubchainState, Text, TextAssembly, TextPart, TEXT_TOTAL_MAX,
};

/// How long one request may take.
const TIMEOUT: Duration = Duration::from_secs(2);

/// A whole answer: the first part's fields, all of the body, every step.
pub struct Full {
    pub reply: ExecutiveReply,
    pub body: String,
    pub steps: Vec<StepStatus>,
}

impl Full {
    pub fn accepted(&self) -> bool {
        self.reply.accepted == 1
    }
    pub fn message(&self) -> &str {
        self.reply.message.as_str()
    }
}

struct Talk {
    client: ServiceClient<ExecutiveControl>,
}

impl Talk {
    fn open(ipc: &Ipc) -> anyhow::Result<Talk> {
        Ok(Talk {
            client: ipc.client::<ExecutiveControl>()?,
        })
    }

    fn send(&mut self, mut r: ExecutiveRequest) -> anyhow::Result<ExecutiveReply> {
        r.source = RequestSource::Hmctl as u8;
        self.client.request(r, TIMEOUT).map_err(|e| match e {
            hmctr_ipc::RequestError::NoServer(_) | hmctr_ipc::RequestError::Timeout(..) => {
                anyhow!("{e}. Is hmctr-executive running? (`hmctl up` starts the simulated lab)")
            }
            e => anyhow!(e),
        })
    }

    /// `first` and the parts after it.
    fn rest(&mut self, first: ExecutiveReply) -> anyhow::Result<Full> {
        let broken = |e: &dyn std::fmt::Display| anyhow!("the executive's reply came apart: {e}");
        let mut body = TextAssembly::start(&first.body).map_err(|e| broken(&e))?;
        let mut steps = first.step_page().to_vec();
        for k in 1..first.body.count() {
            let r = self.send(ExecutiveRequest {
                kind: ControlKind::ReplyPart as u8,
                reply_id: first.body.transfer_id,
                reply_part: k,
                ..Default::default()
            })?;
            if r.accepted != 1 {
                return Err(broken(&r.message.as_str()));
            }
            body.push(&r.body).map_err(|e| broken(&e))?;
            if r.steps_first as usize != steps.len() {
                return Err(broken(&format!(
                    "part {} holds steps from {}, expected {}",
                    k + 1,
                    r.steps_first + 1,
                    steps.len() + 1
                )));
            }
            steps.extend_from_slice(r.step_page());
        }
        Ok(Full {
            reply: first,
            body: body.into_text(),
            steps,
        })
    }

    /// A request without text, answered whole.
    fn ask(&mut self, r: ExecutiveRequest) -> anyhow::Result<Full> {
        let first = self.send(r)?;
        self.rest(first)
    }

    /// A request carrying `text`, in as many parts as it needs; the answer to the last part,
    /// whole (or the refusal of an earlier part).
    fn ask_with_text(&mut self, r: ExecutiveRequest, text: &str) -> anyhow::Result<Full> {
        if text.len() > TEXT_TOTAL_MAX {
            return Err(anyhow!(
                "{} bytes: the executive takes at most {TEXT_TOTAL_MAX}",
                text.len()
            ));
        }
        let transfer = (monotonic_ns() ^ (u64::from(std::process::id()) << 40)) | 1;
        let parts = TextPart::split(text, transfer);
        let n = parts.len();
        for (k, p) in parts.into_iter().enumerate() {
            let reply = self.send(ExecutiveRequest { text: p, ..r })?;
            if k + 1 == n || reply.accepted != 1 {
                return self.rest(reply);
            }
        }
        unreachable!("split gives at least one part")
    }
}

fn ask(ipc: &Ipc, r: ExecutiveRequest) -> anyhow::Result<Full> {
    Talk::open(ipc)?.ask(r)
}

fn kind(k: ControlKind) -> ExecutiveRequest {
    ExecutiveRequest {
        kind: k as u8,
        ..Default::default()
    }
}

/// A file name that fits the request's name field, visibly shortened when it does not.
fn short_name(name: &str) -> String {
    const MAX: usize = 64;
    if name.len() <= MAX {
        return name.to_string();
    }
    let mut end = MAX - "…".len();
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &name[..end])
}

/// Sends a stimulus and prints the answer; Ok(false) when refused.
pub fn stimulus(ipc: &Ipc, s: Stimulus) -> anyhow::Result<bool> {
    let a = ask(
        ipc,
        ExecutiveRequest {
            stimulus: s as u8,
            ..kind(ControlKind::Stimulus)
        },
    )?;
    let verdict = if a.accepted() { "accepted" } else { "refused" };
    println!("{}: {verdict}: {}", s.name().to_uppercase(), a.message());
    if !a.body.is_empty() {
        println!("{}", a.body);
    }
    Ok(a.accepted())
}

/// Checks (and with `load`, loads) a plan file of any length; prints the per-step report.
/// Whether an executive runs in this lab (its node is alive): without one, `plan check`
/// checks offline.
pub fn running() -> bool {
    crate::lab_exists()
        && hmctr_ipc::liveness::Census::take(&hmctr_ipc::instance())
            .is_ok_and(|c| c.alive(&hmctr_ipc::liveness::EXECUTIVE))
}

/// `plan check` with no executive: the same parse and check the executive runs, with the arm
/// model in `titan2` and from the pose the executive assumes without a servo
/// ([`hmctr_plan::assumed_start`]), durations as written. Prints the report.
/// `joint_margin`: the servo's `position_margin_deg`, rad (a goal closer to a limit is one
/// it refuses).
pub fn check_offline(
    titan2: &Path,
    joint_margin: f64,
    file: &Path,
    legacy: bool,
) -> anyhow::Result<bool> {
    let text = std::fs::read_to_string(file).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let model =
        hmctr_kinematics::Titan2::load(titan2).map_err(|e| anyhow!("{}: {e}", titan2.display()))?;
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let opts = hmctr_plan::ParseOptions {
        file_name: name.clone(),
        legacy_typos: legacy,
    };
    let plan = match hmctr_plan::parse(&text, &opts) {
        Ok(p) => p,
        Err(e) => {
            println!("{e}");
            return Ok(false);
        }
    };
    let start = hmctr_plan::assumed_start();
    let options = hmctr_plan::CheckOptions {
        joint_margin_rad: joint_margin,
        ..hmctr_plan::CheckOptions::default()
    };
    let report = hmctr_plan::check(&plan, &model, &start, &options);
    println!("{report}");
    let ok = report.is_ok();
    println!(
        "{name}: {} (offline, no executive running: arm model {}, the servo's {:.1}° joint margin, from the home pose)",
        if ok {
            "check passed"
        } else {
            "the plan fails its check"
        },
        titan2.display(),
        joint_margin.to_degrees()
    );
    Ok(ok)
}

pub fn plan(ipc: &Ipc, file: &Path, legacy: bool, load: bool) -> anyhow::Result<bool> {
    let text = std::fs::read_to_string(file).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let r = ExecutiveRequest {
        name: Text::new(&short_name(&name)),
        flags: if legacy {
            RequestFlags::LEGACY_TYPOS
        } else {
            RequestFlags::empty()
        }
        .bits(),
        ..kind(if load {
            ControlKind::LoadPlan
        } else {
            ControlKind::CheckPlan
        })
    };
    let a = Talk::open(ipc)?
        .ask_with_text(r, &text)
        .map_err(|e| anyhow!("{}: {e}", file.display()))?;
    if !a.body.is_empty() {
        println!("{}", a.body);
    }
    println!("{}", a.message());
    Ok(a.accepted())
}

/// The executive's state, as data (`hmctl status --json`) and for the text views.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExecutiveStatus {
    pub fsm: &'static str,
    pub subchain: &'static str,
    /// The controller mode it asks the servo for.
    pub controller_mode: &'static str,
    /// The loaded plan's file name (null: none loaded).
    pub plan: Option<String>,
    pub plan_steps: u32,
    /// Index of the next action to fetch.
    pub cursor: u32,
    /// Step number of the action in progress (null: none).
    pub step_in_progress: Option<u32>,
    /// Its segment (null: none, or a teleop step).
    pub segment_id: Option<u64>,
    /// Actions issued and completed in this run.
    pub issued: u32,
    pub completed: u32,
    pub assist_in_force: Vec<&'static str>,
    pub operator_assist: Vec<&'static str>,
    pub operator_defined: Vec<&'static str>,
    pub steps: Vec<StepReport>,
    /// Recent operator messages, oldest first.
    pub messages: Vec<String>,
}

/// One plan step's progress.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    pub number: u32,
    pub action: &'static str,
    pub state: &'static str,
}

/// `move`, `teleop_manual`, `teleop_assist` (the plan's words).
fn action_word(a: u8) -> &'static str {
    match StepAction::from_u8(a) {
        Some(StepAction::Move) => "move",
        Some(StepAction::TeleopManual) => "teleop_manual",
        Some(StepAction::TeleopAssist) => "teleop_assist",
        None => "?",
    }
}

fn state_word(s: u8) -> &'static str {
    match StepState::from_u8(s) {
        Some(StepState::Pending) => "pending",
        Some(StepState::Running) => "running",
        Some(StepState::Paused) => "paused",
        Some(StepState::Done) => "done",
        None => "?",
    }
}

/// `["planar", "velocity"]` from assist bits.
pub fn function_names(f: u8) -> Vec<&'static str> {
    assist_fn::list(f).collect()
}

fn name_of<E: Copy>(
    v: u8,
    f: impl Fn(u8) -> Option<E>,
    n: impl Fn(E) -> &'static str,
) -> &'static str {
    f(v).map(n).unwrap_or("?")
}

impl ExecutiveStatus {
    /// From a whole Status answer.
    pub fn from_reply(a: &Full) -> ExecutiveStatus {
        let r = &a.reply;
        let plan = Some(r.plan_name.as_str().to_string()).filter(|p| !p.is_empty());
        ExecutiveStatus {
            fsm: name_of(r.fsm_state, FsmState::from_u8, |s| s.name()),
            subchain: name_of(r.subchain_state, SubchainState::from_u8, |s| s.name()),
            controller_mode: name_of(r.controller_mode, ControllerMode::from_u8, |s| s.name()),
            plan,
            plan_steps: r.plan_steps,
            cursor: r.cursor,
            step_in_progress: Some(r.step_in_progress).filter(|n| *n != 0),
            segment_id: Some(r.segment_id).filter(|n| *n != 0),
            issued: r.issued,
            completed: r.completed,
            assist_in_force: function_names(r.assist_in_force),
            operator_assist: function_names(r.operator_assist),
            operator_defined: function_names(r.operator_defined),
            steps: a
                .steps
                .iter()
                .map(|s| StepReport {
                    number: s.number,
                    action: action_word(s.action),
                    state: state_word(s.state),
                })
                .collect(),
            messages: a.body.lines().map(str::to_string).collect(),
        }
    }

    /// `3 of 10` for the action in progress, `-` without one.
    pub fn step_text(&self) -> String {
        match self.step_in_progress {
            None => "-".into(),
            Some(n) => match self.steps.iter().position(|s| s.number == n) {
                Some(i) => format!("{n} ({} of {})", i + 1, self.plan_steps),
                None => n.to_string(),
            },
        }
    }

    /// The operator's view: state, plan and progress, then the messages.
    pub fn text(&self) -> String {
        let names = |v: &[&str]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join("+")
            }
        };
        let done = self.steps.iter().filter(|s| s.state == "done").count();
        let mut out = format!(
            "executive: {} / {}, wants {}\n  plan {}, step {}, {done} of {} steps done \
             ({} issued, {} completed in this run)\n  assist in force {}, operator choice {}, \
             defined {}\n",
            self.fsm,
            self.subchain,
            self.controller_mode,
            self.plan.as_deref().unwrap_or("none"),
            self.step_text(),
            self.plan_steps,
            self.issued,
            self.completed,
            names(&self.assist_in_force),
            names(&self.operator_assist),
            names(&self.operator_defined),
        );
        if !self.messages.is_empty() {
            out += "messages:\n";
            for m in &self.messages {
                out += &format!("  {m}\n");
            }
        }
        out
    }
}

/// The executive's whole status.
pub fn status(ipc: &Ipc) -> anyhow::Result<ExecutiveStatus> {
    Ok(ExecutiveStatus::from_reply(&ask(
        ipc,
        kind(ControlKind::Status),
    )?))
}

/// Prints the executive's answer to a show/status request.
pub fn show(ipc: &Ipc, k: ControlKind) -> anyhow::Result<bool> {
    let a = ask(ipc, kind(k))?;
    match k {
        ControlKind::Status => print!("{}", ExecutiveStatus::from_reply(&a).text()),
        ControlKind::ShowPlan => {
            println!("{}", a.message());
            print!("{}", plan_table(ipc, &a));
        }
        _ => {
            println!("{}", a.message());
            if !a.body.is_empty() {
                println!("{}", a.body);
            }
        }
    }
    Ok(a.accepted())
}

/// `plan show`'s rows: each step's action, state, the progress of the one in progress (the
/// servo's, for a move) and the goal pose a move goes to (mm, degrees, from the plan's text).
fn plan_table(ipc: &Ipc, a: &Full) -> String {
    let goals: Vec<(u32, String)> = plan_text(ipc)
        .ok()
        .and_then(|(name, text)| {
            let opts = hmctr_plan::ParseOptions {
                file_name: name,
                legacy_typos: true,
            };
            hmctr_plan::parse(&text, &opts).ok()
        })
        .map(|plan| {
            plan.steps
                .iter()
                .filter_map(|s| match &s.action {
                    hmctr_plan::Action::Move(m) => Some((s.number, goal_text(m))),
                    _ => None,
                })
                .collect()
        })
        .unwrap_or_default();
    let servo = crate::servo::wait_state(ipc, std::time::Duration::from_millis(300)).ok();
    let segment = a.reply.segment_id;
    let mut out = String::new();
    for s in &a.steps {
        let state = match StepState::from_u8(s.state) {
            Some(StepState::Pending) => "",
            _ => state_word(s.state),
        };
        let in_progress = matches!(
            StepState::from_u8(s.state),
            Some(StepState::Running | StepState::Paused)
        );
        let progress = match servo {
            Some(sv) if in_progress && segment != 0 && sv.segment_id == segment => {
                format!("{:5.1}%", sv.segment_progress * 100.0)
            }
            _ => String::new(),
        };
        let goal = goals
            .iter()
            .find(|(n, _)| *n == s.number)
            .map_or("", |(_, g)| g.as_str());
        let row = format!(
            "{:>4}  {:<14} {state:<8} {progress:>6}  {goal}",
            s.number,
            action_word(s.action)
        );
        out += row.trim_end();
        out.push('\n');
    }
    if segment != 0 {
        if let Some(n) = Some(a.reply.step_in_progress).filter(|n| *n != 0) {
            out += &format!(
                "in progress: step {n}, segment {}\n",
                short_segment(segment)
            );
        }
    }
    out
}

/// A move's goal as the plan gives it: `to x 1238.3 y -31.8 z 1080.7 mm, roll … deg`.
fn goal_text(m: &hmctr_plan::Move) -> String {
    let p = m.position_m.map(|c| c * 1e3);
    let r = m.rpy_rad.map(f64::to_degrees);
    format!(
        "to x {:.1} y {:.1} z {:.1} mm, roll {:.1} pitch {:.1} yaw {:.1} deg",
        p[0], p[1], p[2], r[0], r[1], r[2]
    )
}

/// A segment id as the operator reads it: its last four hex digits (`#3f2a`), enough to tell
/// one move from the next; the whole id is in `--json`.
pub fn short_segment(id: u64) -> String {
    format!("#{:04x}", id & 0xffff)
}

/// The operator's assist definition as `assist set` gave it (None: none defined).
pub fn operator_definition(ipc: &Ipc) -> anyhow::Result<Option<String>> {
    let a = ask(ipc, kind(ControlKind::ShowAssist))?;
    Ok(a.body
        .lines()
        .find_map(|l| l.strip_prefix("operator definition: "))
        .filter(|d| *d != "none")
        .map(str::to_string))
}

/// Defines (or with empty text clears) the operator's assist geometry; prints the answer.
pub fn define_assist(ipc: &Ipc, text: &str) -> anyhow::Result<bool> {
    let a = Talk::open(ipc)?.ask_with_text(kind(ControlKind::DefineAssist), text)?;
    println!("{}", a.message());
    if !a.body.is_empty() {
        println!("{}", a.body);
    }
    Ok(a.accepted())
}

/// The loaded plan's name and file text.
pub fn plan_text(ipc: &Ipc) -> anyhow::Result<(String, String)> {
    let a = ask(ipc, kind(ControlKind::PlanText))?;
    if !a.accepted() {
        return Err(anyhow!(a.message().to_string()));
    }
    Ok((a.message().to_string(), a.body))
}

/// `hmctl plan edit`: the loaded plan in `$EDITOR`; loaded only if it passes the check.
pub fn edit_plan(ipc: &Ipc, legacy: bool) -> anyhow::Result<bool> {
    let (name, text) = plan_text(ipc)?;
    let dir = std::env::temp_dir().join(format!("hmctl-edit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
    let base = if name.is_empty() {
        "plan.plan".to_string()
    } else {
        name
    };
    let file = dir.join(&base);
    std::fs::write(&file, &text).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let editor = std::env::var("VISUAL")
        .or_else(|_| std::env::var("EDITOR"))
        .unwrap_or_else(|_| "vi".into());
    // $EDITOR may carry arguments ("code --wait"): let the shell split it.
    let status = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("{editor} \"$1\""))
        .arg("hmctl-editor")
        .arg(&file)
        .status()
        .map_err(|e| anyhow!("cannot run the editor {editor:?}: {e}"))?;
    if !status.success() {
        return Err(anyhow!(
            "the editor {editor:?} failed ({status}); the loaded plan is unchanged (your copy: {})",
            file.display()
        ));
    }
    let edited = std::fs::read_to_string(&file).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    if edited == text {
        println!("no change: the loaded plan stays as it is");
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(true);
    }
    let ok = plan(ipc, &file, legacy, true)?;
    if ok {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        println!(
            "the loaded plan is unchanged; your edited copy is {} (fix it and `hmctl plan load` it)",
            file.display()
        );
    }
    Ok(ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_file_name_is_shortened_visibly() {
        assert_eq!(short_name("fig3.plan"), "fig3.plan");
        let long = format!("{}.plan", "é".repeat(40));
        let s = short_name(&long);
        assert!(s.len() <= 64 && s.ends_with('…'), "{s}");
    }

    #[test]
    fn status_fields_become_data_and_text() {
        let mut r = ExecutiveReply {
            fsm_state: FsmState::Autoexec as u8,
            subchain_state: SubchainState::Exec as u8,
            controller_mode: ControllerMode::Traj as u8,
            plan_name: Text::new("fig3.plan"),
            plan_steps: 3,
            cursor: 2,
            step_in_progress: 2,
            segment_id: 77,
            assist_in_force: assist_fn::PLANAR | assist_fn::VELOCITY,
            ..Default::default()
        };
        r.steps_len = 0;
        let steps = [
            (1, StepState::Done),
            (2, StepState::Running),
            (3, StepState::Pending),
        ]
        .map(|(n, s)| StepStatus {
            number: n,
            action: StepAction::Move as u8,
            state: s as u8,
            ..Default::default()
        })
        .to_vec();
        let s = ExecutiveStatus::from_reply(&Full {
            reply: r,
            body: "plan fig3.plan loaded (3 steps)\nstep 1 issued".into(),
            steps,
        });
        assert_eq!(
            (s.fsm, s.subchain, s.controller_mode),
            ("Autoexec", "Exec", "Traj")
        );
        assert_eq!(s.plan.as_deref(), Some("fig3.plan"));
        assert_eq!(s.step_text(), "2 (2 of 3)");
        assert_eq!(s.assist_in_force, ["planar", "velocity"]);
        assert_eq!(s.steps[1].state, "running");
        assert_eq!(s.messages.len(), 2);
        let t = s.text();
        assert!(
            t.contains("plan fig3.plan, step 2 (2 of 3), 1 of 3 steps done"),
            "{t}"
        );
    }
}
