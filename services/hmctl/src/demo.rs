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

pub fn run(ipc: &Ipc, time_scale: f64) -> anyhow::Result<bool> {
    let instance = hmctr_ipc::instance();
    let mut own_lab = None;
    if servo::wait_state(ipc, Duration::from_millis(300)).is_err() {
        let mut paths = lab::LabPaths::discover(&instance)?;
        paths.time_scale = time_scale;
        let script = paths.config_dir.join("operator/b14.txt");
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
    let plan = config_dir.join("plans/fig_b14.plan");
    println!(
        "[demo] loading {} (the seed's Figure B-14; legacy spelling accepted)",
        display(&plan)
    );
    if !retry(|| executive::plan(ipc, &plan, true, true))? {
        return Err(anyhow!("the executive refused the plan (see above)"));
    }
    let cut = cutting_plane(&plan)?;
    if !retry(|| executive::define_assist(ipc, &cut.definition))? {
        return Err(anyhow!(
            "the executive refused the demo's assist definition (see above)"
        ));
    }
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
    let (mut last_step, mut steps_seen, mut worst_track, mut overruns0) =
        (0u32, 0u32, 0.0f64, None);
    let mut last_overruns = 0;
    let deadline = Duration::from_secs(900);
    let mut left_idle = false;
    loop {
        if t0.elapsed() > deadline {
            return Err(anyhow!("the plan did not finish within {deadline:?}"));
        }
        let now = monotonic_ns();
        if let Some(s) = state.latest(now).map(|l| l.sample) {
            let o = *overruns0.get_or_insert(s.timing.overruns);
            last_overruns = s.timing.overruns - o;
            if s.mode == ControllerMode::Teleopas as u8 {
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
        let teleopas = mode
            .latest(now)
            .is_some_and(|m| m.sample.controller_mode == ControllerMode::Teleopas as u8);
        master.drain(|m| {
            if let (true, Some(t)) = (teleopas, last_master) {
                let dt = m.stamp_ns.saturating_sub(t) as f64 * 1e-9;
                let v = nalgebra::Vector3::new(m.twist[0], m.twist[1], m.twist[2]);
                operator_along += v.dot(&cut.normal) * dt.min(0.05);
                operator_off = operator_off.max(operator_along.abs());
            }
            last_master = Some(m.stamp_ns);
        });
        if let Some(m) = mode.latest(now).map(|l| l.sample) {
            let fsm = FsmState::from_u8(m.fsm_state);
            if fsm != Some(FsmState::Idle) {
                left_idle = true;
            }
            if m.plan_step != 0 && m.plan_step != last_step {
                last_step = m.plan_step;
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
            if m.subchain_state == SubchainState::Pause as u8 && left_idle {
                println!(
                    "  {:6.1} s  paused by the executive (see `hmctl status`); continuing",
                    t0.elapsed().as_secs_f64()
                );
                std::thread::sleep(Duration::from_millis(300));
                let _ = executive::stimulus(ipc, Stimulus::Continue);
            }
            if left_idle && fsm == Some(FsmState::Idle) {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = servo::wait_state(ipc, Duration::from_secs(1))?;
    println!(
        "[demo] summary: {steps_seen} plan steps in {:.1} s, worst tracking error {:.2} deg, servo overruns {last_overruns}, inputs rejected {}, e-stop {}",
        t0.elapsed().as_secs_f64(),
        worst_track.to_degrees(),
        s.rejected_inputs,
        if s.estop_latched == 1 { "LATCHED" } else { "clear" },
    );
    println!(
        "[demo] assist deviation (step 18, planar): the tool left the cutting plane by at most {:.1} mm; the operator's own motion would have taken it {:.1} mm off",
        assisted_off * 1e3,
        operator_off * 1e3
    );
    let _ = executive::show(ipc, shared_types::ControlKind::ShowPlan);
    let _ = executive::define_assist(ipc, "");
    drop(own_lab);
    Ok(true)
}

/// The demo's cutting plane for B-14's `teleop_assist` step.
struct CuttingPlane {
    /// `hmctl assist set`'s text (mm).
    definition: String,
    origin: nalgebra::Vector3<f64>,
    normal: nalgebra::Vector3<f64>,
}

/// A plane through the pose of the move before the plan's first bare `teleop_assist`, with
/// the tool's Z as its normal and the goal 150 mm ahead along the tool's X.
fn cutting_plane(plan: &Path) -> anyhow::Result<CuttingPlane> {
    use hmctr_plan::{Action, ParseOptions};
    let text = std::fs::read_to_string(plan).map_err(|e| anyhow!("{}: {e}", plan.display()))?;
    let opts = ParseOptions::new(plan.display().to_string()).with_legacy_typos();
    let p = hmctr_plan::parse(&text, &opts)?;
    let mut before = None;
    for step in &p.steps {
        match &step.action {
            Action::Move(m) => before = Some(m.clone()),
            Action::TeleopAssist(None) => break,
            _ => {}
        }
    }
    let m = before.ok_or_else(|| anyhow!("the plan has no move before a teleop_assist step"))?;
    let r = hmctr_kinematics::Rpy::new(m.rpy_rad[0], m.rpy_rad[1], m.rpy_rad[2]).to_rotation();
    let (x, y, z) = (
        r * nalgebra::Vector3::x(),
        r * nalgebra::Vector3::y(),
        r * nalgebra::Vector3::z(),
    );
    let origin = nalgebra::Vector3::from(m.position_m);
    let goal = origin + x * 0.15;
    let p2 = goal - y * 0.15;
    let mm =
        |v: nalgebra::Vector3<f64>| format!("{:.3} {:.3} {:.3}", v.x * 1e3, v.y * 1e3, v.z * 1e3);
    Ok(CuttingPlane {
        definition: format!(
            "function planar gp {} p1 {} p2 {}",
            mm(goal),
            mm(origin),
            mm(p2)
        ),
        origin,
        normal: z,
    })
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
