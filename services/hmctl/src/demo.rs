//! `hmctl demo`: the main job on the simulated lab. The seed's Figure B-14 plan runs through
//! the executive; the scripted operator (config/operator/b14.txt) ends its two teleop
//! episodes on the mini-master; progress is shown per step and a summary at the end.
//!
//! B-14's step 18 is a `teleop_assist` without geometry of its own. The demo gives the
//! operator's definition first (what `hmctl assist set` does): a cutting plane through the
//! tool's pose at the end of step 17, the constraint frame the tool's own (so the assist goes
//! straight to its task phase). The scripted operator sweeps the master in and out of that
//! plane; the summary reports how far the tool left the plane against how far the operator's
//! own motion would have taken it.
//!
//! `--plan FILE` runs another plan the same way (one `hmctl plan make` wrote, say): an
//! assisted step with a planar definition of its own is measured against that plane, and
//! `--operator SCRIPT` picks the scripted operator of the demo's own lab. Each move's
//! arrival — how far the tool ended from the move's goal — is printed as it ends.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::Ipc;
use shared_types::{
    monotonic_ns, ControllerMode, ExecutiveMode, FsmState, MasterState, ServoState, Stimulus,
    SubchainState,
};

use crate::{executive, lab, servo};

/// B-14's durations add up to about ten minutes; this makes the demo take about one, while
/// the executive keeps every move at or above what the joints allow.
pub const DEFAULT_TIME_SCALE: f64 = 0.05;

/// What the demo runs: the plan file and, for a lab it starts, the scripted operator.
#[derive(Debug, Clone, Default)]
pub struct Choice {
    /// `None`: the seed's Figure B-14 (legacy spelling accepted).
    pub plan: Option<std::path::PathBuf>,
    /// `None`: config/operator/b14.txt.
    pub operator: Option<std::path::PathBuf>,
}

pub fn run(ipc: &Ipc, time_scale: f64, real_arm: bool, choice: &Choice) -> anyhow::Result<bool> {
    let instance = hmctr_ipc::instance();
    let mut own_lab = None;
    let running = servo::wait_state(ipc, Duration::from_millis(300)).is_ok();
    if running && !simulated(&instance) {
        // On the lab host the running lab is the real arm (issue #16).
        if !real_arm {
            return Err(anyhow!(
                "the running lab's arm is not the simulator (no simulated controller answers in \
                 {}): the demo moves the arm by itself. Run it with no lab running (it starts a \
                 simulated one), or pass --real-arm if that is what you mean",
                lab::LabPaths::discover(&instance)?.run_dir.display()
            ));
        }
        println!(
            "[demo] WARNING: this lab's arm is not the simulator: the demo moves the REAL arm"
        );
    }
    if !running {
        let mut paths = lab::LabPaths::discover(&instance)?;
        paths.time_scale = time_scale;
        let script = choice
            .operator
            .clone()
            .unwrap_or_else(|| paths.config_dir.join("operator/b14.txt"));
        println!("[demo] no lab running: starting one (time scale {time_scale})");
        own_lab = Some(lab::Lab::start(paths, Some(&script), &mut |m| {
            println!("[lab] {m}")
        })?);
    } else {
        println!("[demo] using the running lab (its operator and time scale)");
    }
    let config_dir = lab::LabPaths::discover(&instance)?.config_dir;
    let started = Instant::now();
    loop {
        let s = servo::wait_state(ipc, Duration::from_secs(10))?;
        if s.link_healthy == 1 {
            break;
        }
        if started.elapsed() > Duration::from_secs(10) {
            return Err(anyhow!(
                "the servo has no link to the arm controller (see the lab logs)"
            ));
        }
    }
    let (plan, legacy) = match &choice.plan {
        Some(p) => {
            println!("[demo] loading {}", display(p));
            (p.clone(), false)
        }
        None => {
            let p = config_dir.join("plans/fig_b14.plan");
            println!(
                "[demo] loading {} (the seed's Figure B-14; legacy spelling accepted)",
                display(&p)
            );
            (p, true)
        }
    };
    if !retry(|| executive::plan(ipc, &plan, legacy, true))? {
        return Err(anyhow!("the executive refused the plan (see above)"));
    }
    let parsed = read_plan(&plan, legacy)?;
    let cut = cutting_plane(&parsed)?;
    // The operator's own definition comes back at the end.
    let operator_definition = executive::operator_definition(ipc)?;
    if let Some(definition) = cut.as_ref().and_then(|c| c.definition.as_ref()) {
        if !retry(|| executive::define_assist(ipc, definition))? {
            return Err(anyhow!(
                "the executive refused the demo's assist definition (see above)"
            ));
        }
    }
    let mut arrivals = Arrivals::new(&parsed);
    for s in [Stimulus::Autoexec, Stimulus::Execute] {
        if !retry(|| executive::stimulus(ipc, s))? {
            return Err(anyhow!("{} refused", s.name()));
        }
    }

    let mut mode = ipc.subscriber::<ExecutiveMode>()?;
    let mut state = ipc.subscriber::<ServoState>()?;
    let mut master = ipc.subscriber::<MasterState>()?;
    // During TELEOPAS: the tool's largest distance from the plane, and the operator's own
    // motion along its normal, integrated.
    let (mut assisted_off, mut operator_off, mut operator_along) = (0.0f64, 0.0f64, 0.0f64);
    let mut last_master: Option<u64> = None;
    let t0 = Instant::now();
    let (mut steps_seen, mut worst_track) = (0u32, 0.0f64);
    // The servo's counters at the start: the summary reports what happened during the plan.
    let (mut first, mut last): (Option<ServoState>, Option<ServoState>) = (None, None);
    let mut watch = Watch::new(own_lab.is_some());
    let mut pause = Pauses::default();
    let mut left_idle = false;
    loop {
        if let Some(lab) = own_lab.as_mut() {
            // A member that died comes back, as under `hmctl up` and the units.
            lab.supervise(&mut |m| println!("  {:6.1} s  [lab] {m}", t0.elapsed().as_secs_f64()));
        }
        let now = monotonic_ns();
        let servo_now = state.latest(now);
        let mode_latest = mode.latest(now);
        watch.check(
            t0.elapsed(),
            servo_now.as_ref().map(|l| l.age_ns),
            mode_latest.as_ref().map(|l| l.age_ns),
            mode_latest.as_ref().map(|l| &l.sample),
        )?;
        let mode_now = mode_latest.map(|l| l.sample);
        if let Some(s) = servo_now.map(|l| l.sample) {
            first.get_or_insert(s);
            last = Some(s);
            if let (true, Some(cut)) = (s.mode == ControllerMode::Teleopas as u8, &cut) {
                let d = (nalgebra::Vector3::from(s.tool_position) - cut.origin).dot(&cut.normal);
                assisted_off = assisted_off.max(d.abs());
            }
            if s.mode == ControllerMode::Traj as u8 {
                let track =
                    s.q.iter()
                        .zip(&s.q_cmd)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                worst_track = worst_track.max(track);
            }
        }
        let teleopas =
            mode_now.is_some_and(|m| m.controller_mode == ControllerMode::Teleopas as u8);
        master.drain(|m| {
            if let (true, Some(t), Some(cut)) = (teleopas, last_master, &cut) {
                let dt = m.stamp_ns.saturating_sub(t) as f64 * 1e-9;
                let v = nalgebra::Vector3::new(m.twist[0], m.twist[1], m.twist[2]);
                operator_along += v.dot(&cut.normal) * dt.min(0.05);
                operator_off = operator_off.max(operator_along.abs());
            }
            last_master = Some(m.stamp_ns);
        });
        if let Some(m) = mode_now {
            let fsm = FsmState::from_u8(m.fsm_state);
            if fsm != Some(FsmState::Idle) {
                left_idle = true;
            }
            if m.plan_step != watch.step {
                // The step before has ended: where did its move take the tool?
                if let Some(line) = arrivals.ended(watch.step, last.as_ref()) {
                    println!("  {:6.1} s  {line}", t0.elapsed().as_secs_f64());
                }
            }
            if m.plan_step != 0 && watch.step_started(m.plan_step, t0.elapsed()) {
                steps_seen += 1;
                let what = match ControllerMode::from_u8(m.controller_mode) {
                    Some(ControllerMode::Traj) => "move",
                    Some(ControllerMode::Teleop) => "teleop (the operator ends it with Next)",
                    Some(ControllerMode::Teleopas) => {
                        "teleop with assist (the operator ends it with Next)"
                    }
                    _ => "",
                };
                println!(
                    "  {:6.1} s  step {:>2}  {what}",
                    t0.elapsed().as_secs_f64(),
                    m.plan_step
                );
            }
            let paused = m.subchain_state == SubchainState::Pause as u8 && left_idle;
            if let Some(why) = pause.update(paused, t0.elapsed(), || {
                executive::status(ipc)
                    .ok()
                    .and_then(|s| s.messages.last().cloned())
            }) {
                println!(
                    "  {:6.1} s  PAUSED by the executive: {why}",
                    t0.elapsed().as_secs_f64()
                );
            }
            if pause.wants_continue(t0.elapsed()) {
                // As the operator would after reading the reason: Continue (printed with the
                // executive's answer; refused while the cause lasts, and asked again).
                print!("  {:6.1} s  ", t0.elapsed().as_secs_f64());
                let _ = executive::stimulus(ipc, Stimulus::Continue);
            }
            if left_idle && fsm == Some(FsmState::Idle) {
                if let Some(line) = arrivals.ended(watch.step, last.as_ref()) {
                    println!("  {:6.1} s  {line}", t0.elapsed().as_secs_f64());
                }
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = servo::wait_state(ipc, Duration::from_secs(1)).ok().or(last);
    let (Some(s), Some(s0)) = (s, first) else {
        return Err(anyhow!("the servo published nothing during the plan"));
    };
    println!(
        "[demo] summary: {steps_seen} plan steps in {:.1} s, worst tracking error {:.2} deg, servo overruns {}, link losses {}, pauses {}, inputs rejected {}, e-stop {}",
        t0.elapsed().as_secs_f64(),
        worst_track.to_degrees(),
        s.timing.overruns.saturating_sub(s0.timing.overruns),
        s.link_losses.saturating_sub(s0.link_losses),
        pause.count,
        s.rejected_inputs,
        if s.estop_latched == 1 { "LATCHED" } else { "clear" },
    );
    println!("[demo] {}", arrivals.summary());
    match &cut {
        Some(cut) => println!(
            "[demo] assist deviation (step {}, planar): the tool left the cutting plane by at most {:.1} mm; the operator's own motion would have taken it {:.1} mm off",
            cut.step,
            assisted_off * 1e3,
            operator_off * 1e3
        ),
        None => println!("[demo] the plan has no planar assisted step to measure"),
    }
    let _ = executive::show(ipc, shared_types::ControlKind::ShowPlan);
    restore_definition(ipc, operator_definition.as_deref());
    drop(own_lab);
    Ok(true)
}

/// Whether `instance`'s arm is the simulated controller: its control socket in the lab's run
/// directory answers.
fn simulated(instance: &str) -> bool {
    let Ok(paths) = lab::LabPaths::discover(instance) else {
        return false;
    };
    let socket = paths.run_dir.join("titan.ctl");
    socket.exists() && crate::lab::sim_answers(&socket)
}

/// Puts the operator's assist definition back as it was before the demo (none: cleared).
fn restore_definition(ipc: &Ipc, definition: Option<&str>) {
    let text = definition.unwrap_or("");
    if !matches!(executive::define_assist(ipc, text), Ok(true)) {
        println!("[demo] could not restore the operator's assist definition: {text:?}");
    }
}

/// The plane the demo measures the plan's first assisted step against.
struct CuttingPlane {
    /// The step.
    step: u32,
    /// `hmctl assist set`'s text (mm), when the demo defines the plane itself (the step has
    /// no definition of its own).
    definition: Option<String>,
    origin: nalgebra::Vector3<f64>,
    normal: nalgebra::Vector3<f64>,
}

fn read_plan(plan: &Path, legacy: bool) -> anyhow::Result<hmctr_plan::Plan> {
    use hmctr_plan::ParseOptions;
    let text = std::fs::read_to_string(plan).map_err(|e| anyhow!("{}: {e}", plan.display()))?;
    let mut opts = ParseOptions::new(plan.display().to_string());
    opts.legacy_typos = legacy;
    Ok(hmctr_plan::parse(&text, &opts)?)
}

/// The first `teleop_assist` step's plane: its own planar definition's (through GP, PP1,
/// PP2); for a bare one, a plane through the pose of the move before it, with the tool's Z
/// as its normal and the goal 150 mm ahead along the tool's X (defined by the demo). `None`
/// when the plan has no assisted step, or one without a plane.
fn cutting_plane(plan: &hmctr_plan::Plan) -> anyhow::Result<Option<CuttingPlane>> {
    use hmctr_plan::Action;
    use nalgebra::Vector3;
    let mut before = None;
    for step in &plan.steps {
        match &step.action {
            Action::Move(m) => before = Some(m.clone()),
            Action::TeleopAssist(Some(def)) => {
                let (Some(gp), Some(p1), Some(p2), true) =
                    (def.goal_m, def.p1_m, def.p2_m, def.functions.planar)
                else {
                    return Ok(None);
                };
                let (gp, p1, p2) = (Vector3::from(gp), Vector3::from(p1), Vector3::from(p2));
                return Ok(Some(CuttingPlane {
                    step: step.number,
                    definition: None,
                    origin: gp,
                    normal: (p1 - gp).cross(&(p2 - gp)).normalize(),
                }));
            }
            Action::TeleopAssist(None) => {
                let m = before
                    .ok_or_else(|| anyhow!("the plan has no move before its teleop_assist step"))?;
                let r = hmctr_kinematics::Rpy::new(m.rpy_rad[0], m.rpy_rad[1], m.rpy_rad[2])
                    .to_rotation();
                let (x, y, z) = (r * Vector3::x(), r * Vector3::y(), r * Vector3::z());
                let origin = Vector3::from(m.position_m);
                let goal = origin + x * 0.15;
                let p2 = goal - y * 0.15;
                let mm =
                    |v: Vector3<f64>| format!("{:.3} {:.3} {:.3}", v.x * 1e3, v.y * 1e3, v.z * 1e3);
                return Ok(Some(CuttingPlane {
                    step: step.number,
                    definition: Some(format!(
                        "function planar gp {} p1 {} p2 {}",
                        mm(goal),
                        mm(origin),
                        mm(p2)
                    )),
                    origin,
                    normal: z,
                }));
            }
            Action::TeleopManual => {}
        }
    }
    Ok(None)
}

/// How far each move's tool ended from the move's goal (position and orientation), from the
/// servo's last state when the executive went on to the next step.
struct Arrivals {
    goals: std::collections::HashMap<u32, nalgebra::Isometry3<f64>>,
    worst_mm: (f64, u32),
    worst_deg: (f64, u32),
    count: usize,
}

impl Arrivals {
    fn new(plan: &hmctr_plan::Plan) -> Self {
        let goals = plan
            .steps
            .iter()
            .filter_map(|s| match &s.action {
                hmctr_plan::Action::Move(m) => Some((s.number, m.pose())),
                _ => None,
            })
            .collect();
        Self {
            goals,
            worst_mm: (0.0, 0),
            worst_deg: (0.0, 0),
            count: 0,
        }
    }

    /// The line for move `step`, which has just ended, with the tool where `state` has it;
    /// `None` for a step that is no move, or was reported already.
    fn ended(&mut self, step: u32, state: Option<&ServoState>) -> Option<String> {
        let s = state?;
        // Each move once: the step's end is seen when the next begins, or the plan ends.
        let goal = self.goals.remove(&step)?;
        let [x, y, z, w] = s.tool_orientation;
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let mm = (nalgebra::Vector3::from(s.tool_position) - goal.translation.vector).norm() * 1e3;
        let deg = goal.rotation.angle_to(&q).to_degrees();
        if mm > self.worst_mm.0 {
            self.worst_mm = (mm, step);
        }
        if deg > self.worst_deg.0 {
            self.worst_deg = (deg, step);
        }
        self.count += 1;
        Some(format!(
            "step {step:>2}  arrived {mm:.1} mm, {deg:.2}° from its goal"
        ))
    }

    fn summary(&self) -> String {
        format!(
            "arrivals: {} moves, worst {:.1} mm (step {}), {:.2}° (step {})",
            self.count, self.worst_mm.0, self.worst_mm.1, self.worst_deg.0, self.worst_deg.1
        )
    }
}

/// Pauses of the plan: each counted once, its reason printed, Continue asked for every
/// second while it lasts.
#[derive(Default)]
struct Pauses {
    count: u32,
    since: Option<Duration>,
    asked: Option<Duration>,
}

impl Pauses {
    /// The reason (from `reason`) when a pause begins.
    fn update(
        &mut self,
        paused: bool,
        t: Duration,
        reason: impl FnOnce() -> Option<String>,
    ) -> Option<String> {
        match (paused, self.since) {
            (true, None) => {
                self.count += 1;
                self.since = Some(t);
                self.asked = None;
                Some(reason().unwrap_or_else(|| "(the executive gave no reason)".into()))
            }
            (false, Some(_)) => {
                self.since = None;
                None
            }
            _ => None,
        }
    }

    /// Whether to send Continue now: 300 ms into a pause, then every second.
    fn wants_continue(&mut self, t: Duration) -> bool {
        let Some(since) = self.since else {
            return false;
        };
        let due = match self.asked {
            None => since + Duration::from_millis(300),
            Some(a) => a + Duration::from_secs(1),
        };
        if t >= due {
            self.asked = Some(t);
        }
        t >= due
    }
}

/// A lab that went away, and a step that cannot end, end the demo with the reason instead
/// of a wait without end.
struct Watch {
    /// The demo's own scripted operator ends the teleop steps; an external one may take long.
    scripted: bool,
    step: u32,
    step_since: Duration,
    warned: Duration,
}

/// No servo state for this long: the lab is gone.
const SERVO_SILENT: Duration = Duration::from_secs(5);
/// No executive for this long (a killed one is back within a few seconds).
const EXECUTIVE_SILENT: Duration = Duration::from_secs(30);
/// A step that has not ended in this long is stuck (B-14's longest move at time scale 1 is
/// under a minute; the scripted operator ends a teleop step within seconds).
const STEP_STUCK: Duration = Duration::from_secs(180);

impl Watch {
    fn new(scripted: bool) -> Self {
        Self {
            scripted,
            step: 0,
            step_since: Duration::ZERO,
            warned: Duration::ZERO,
        }
    }

    /// Whether `step` is a new one (its start noted).
    fn step_started(&mut self, step: u32, t: Duration) -> bool {
        if step == self.step {
            return false;
        }
        self.step = step;
        self.step_since = t;
        self.warned = t;
        true
    }

    fn check(
        &mut self,
        t: Duration,
        servo_age_ns: Option<u64>,
        mode_age_ns: Option<u64>,
        mode: Option<&ExecutiveMode>,
    ) -> anyhow::Result<()> {
        // Ages of the last samples (the executive publishes its mode every cycle); none yet
        // counts from the demo's start.
        let age = |a: Option<u64>| a.map_or(t, Duration::from_nanos);
        let silent = age(servo_age_ns);
        if silent > SERVO_SILENT {
            return Err(anyhow!(
                "the lab went away: no servo state for {:.0} s (is the lab still up? see its logs)",
                silent.as_secs_f64()
            ));
        }
        let gone = age(mode_age_ns);
        if gone > EXECUTIVE_SILENT {
            return Err(anyhow!(
                "the executive is gone: no mode from it for {:.0} s",
                gone.as_secs_f64()
            ));
        }
        let on_step = t.saturating_sub(self.step_since);
        let teleop = mode.is_some_and(|m| {
            m.controller_mode == ControllerMode::Teleop as u8
                || m.controller_mode == ControllerMode::Teleopas as u8
        });
        if self.step != 0 && on_step > STEP_STUCK {
            if self.scripted || !teleop {
                return Err(anyhow!(
                    "step {} has not ended in {:.0} s: stuck (see `hmctl status` and the lab logs)",
                    self.step,
                    on_step.as_secs_f64()
                ));
            }
            if t.saturating_sub(self.warned) > Duration::from_secs(60) {
                self.warned = t;
                println!(
                    "  step {} has waited {:.0} s for the operator's Next on the mini-master",
                    self.step,
                    on_step.as_secs_f64()
                );
            }
        }
        Ok(())
    }
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

/// The executive may still be starting: retry a request for a few seconds.
fn retry(mut f: impl FnMut() -> anyhow::Result<bool>) -> anyhow::Result<bool> {
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if Instant::now() < end => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(e) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: f64) -> Duration {
        Duration::from_secs_f64(t)
    }

    #[test]
    fn a_pause_is_counted_once_with_its_reason_and_continue_is_asked_each_second() {
        let mut p = Pauses::default();
        assert_eq!(p.update(false, s(0.0), || None), None);
        let why = p.update(true, s(1.0), || Some("arm link lost".into()));
        assert_eq!(why.as_deref(), Some("arm link lost"));
        assert_eq!(p.update(true, s(1.1), || panic!("asked once")), None);
        assert!(!p.wants_continue(s(1.2)));
        assert!(p.wants_continue(s(1.3)));
        assert!(!p.wants_continue(s(2.2)));
        assert!(p.wants_continue(s(2.3)));
        assert_eq!(p.update(false, s(2.5), || None), None);
        assert!(!p.wants_continue(s(9.0)), "not paused: nothing to continue");
        let why = p.update(true, s(10.0), || None);
        assert_eq!(why.as_deref(), Some("(the executive gave no reason)"));
        assert_eq!(p.count, 2);
    }

    #[test]
    fn a_silent_lab_and_a_stuck_step_end_the_demo_with_the_reason() {
        let ms = |t: f64| Some((t * 1e9) as u64);
        let mode = ExecutiveMode {
            controller_mode: ControllerMode::Teleop as u8,
            ..Default::default()
        };
        let mut w = Watch::new(true);
        assert!(w.check(s(1.0), ms(0.001), ms(0.01), Some(&mode)).is_ok());
        let e = w.check(s(9.0), ms(6.0), ms(0.01), Some(&mode)).unwrap_err();
        assert!(e.to_string().contains("no servo state for 6 s"), "{e}");
        let e = w.check(s(40.0), ms(0.001), ms(31.0), None).unwrap_err();
        assert!(e.to_string().contains("executive is gone"), "{e}");
        assert!(w.step_started(7, s(10.0)));
        assert!(!w.step_started(7, s(11.0)));
        assert!(w.check(s(180.0), ms(0.001), ms(0.01), Some(&mode)).is_ok());
        let e = w
            .check(s(191.0), ms(0.001), ms(0.01), Some(&mode))
            .unwrap_err();
        assert!(
            e.to_string().contains("step 7 has not ended in 181 s"),
            "{e}"
        );
        // An external operator may take long over a teleop step: reminded, not ended.
        let mut w = Watch::new(false);
        w.step_started(7, s(10.0));
        assert!(w.check(s(400.0), ms(0.001), ms(0.01), Some(&mode)).is_ok());
    }
}
