//! The plan checker (the seed's "Check and download plan" window, report §2.3): walks the
//! plan as the executive would run it and says, per step, whether the arm can do it.

use std::fmt;

use hmctr_kinematics::{Branch, Elbow, Joints, Shoulder, Titan2, Wrist};

use crate::model::{Action, Move, Plan, Step, WarningKind};

/// Peak speed of a rest-to-rest quintic (minimum-jerk) profile over Δq in time T is
/// `PEAK_SPEED_FACTOR · Δq / T` (at mid-time).
pub const PEAK_SPEED_FACTOR: f64 = 1.875;

/// Peak acceleration of the same profile is `PEAK_ACC_FACTOR · Δq / T²`
/// (10/√3, at t = T·(1/2 ± √3/6)).
pub const PEAK_ACC_FACTOR: f64 = 5.773_502_691_896_258;

/// What the checker demands beyond the arm model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckOptions {
    /// Every goal must be at least this far inside each joint's range, rad. Set it to
    /// the servo's `position_margin_deg` to predict refusals; 0 checks the bare limits.
    pub joint_margin_rad: f64,
    /// Allowed gripper opening `[min, max]` as a fraction (0 closed … 1 open); narrow it
    /// for a tool that must not open fully.
    pub gripper_range: [f64; 2],
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            joint_margin_rad: 0.0,
            gripper_range: [0.0, 1.0],
        }
    }
}

/// The verdict on one step.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// The step can be done as planned.
    Ok,
    /// It can be done, but the operator should know something.
    Warning(String),
    /// It cannot be done as planned; the plan must not be downloaded.
    Error(String),
}

/// The checker's result for one step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step number.
    pub number: u32,
    /// Source line.
    pub line: usize,
    /// Action keyword (`move`, `teleop_manual`, `teleop_assist`).
    pub action: &'static str,
    /// Ok, warning or error, with the reason.
    pub verdict: Verdict,
    /// Joint goal of a move, when inverse kinematics found one.
    pub q_goal: Option<Joints>,
    /// IK branch of `q_goal`.
    pub branch: Option<Branch>,
    /// Highest joint speed of the move's quintic profile as a fraction of that joint's
    /// `max_vel` (> 1 is an error).
    pub peak_joint_speed_fraction: Option<f64>,
    /// Highest joint acceleration as a fraction of `max_acc` (> 1 is an error).
    pub peak_joint_acc_fraction: Option<f64>,
    /// What was found when nothing is wrong (speed use, teleop episode), for the table.
    pub note: String,
}

/// The checker's result for a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// One report per plan step, in order.
    pub steps: Vec<StepReport>,
}

impl CheckReport {
    /// No step has an error (warnings are allowed).
    pub fn is_ok(&self) -> bool {
        self.errors() == 0
    }

    /// Number of steps with an error.
    pub fn errors(&self) -> usize {
        self.count(|v| matches!(v, Verdict::Error(_)))
    }

    /// Number of steps with a warning.
    pub fn warnings(&self) -> usize {
        self.count(|v| matches!(v, Verdict::Warning(_)))
    }

    /// The report of step `number`.
    pub fn step(&self, number: u32) -> Option<&StepReport> {
        self.steps.iter().find(|s| s.number == number)
    }

    fn count(&self, f: impl Fn(&Verdict) -> bool) -> usize {
        self.steps.iter().filter(|s| f(&s.verdict)).count()
    }
}

/// `shoulder front, elbow up, wrist no-flip`.
pub fn branch_text(b: &Branch) -> String {
    let shoulder = match b.shoulder {
        Shoulder::Front => "front",
        Shoulder::Back => "back",
    };
    let elbow = match b.elbow {
        Elbow::Up => "up",
        Elbow::Down => "down",
    };
    let wrist = match b.wrist {
        Wrist::NoFlip => "no-flip",
        Wrist::Flip => "flip",
    };
    format!("shoulder {shoulder}, elbow {elbow}, wrist {wrist}")
}

/// Where the arm is believed to be before the next move.
struct ArmState {
    q: Joints,
    /// Where `q` comes from ("the start joints", "step 6").
    source: String,
    /// Why `q` is only an assumption (a teleop episode or an unsolvable move since).
    assumed_because: Option<String>,
}

/// Checks a plan from joints `q_start`:
///
/// * each move is reachable by `Titan2::ik` within the joint limits (less
///   `joint_margin_rad`), solved from the previous goal (the first from `q_start`), as
///   the executive will solve it;
/// * each move stays on the IK branch of the joints it starts from;
/// * the quintic profile over the move's duration stays within every joint's
///   `max_vel` (peak 1.875·Δq/T) and `max_acc` (peak 5.7735·Δq/T²);
/// * gripper within `gripper_range`, duration finite and > 0;
/// * step numbers increase (error) without gaps (warning);
/// * teleop steps pass; the arm's position after them is unknown, so the next move is
///   checked from the last known joints with a warning that its start is assumed;
/// * assist definitions pass [`crate::AssistDef::validate`]; unused keys warn;
/// * the parser's legacy-typo warnings are repeated on their step.
pub fn check(plan: &Plan, titan: &Titan2, q_start: &Joints, options: &CheckOptions) -> CheckReport {
    let mut arm = ArmState {
        q: *q_start,
        source: "the start joints".into(),
        assumed_because: None,
    };
    let mut previous_number: Option<u32> = None;
    let mut steps = Vec::with_capacity(plan.steps.len());
    for step in &plan.steps {
        let mut errors = Vec::new();
        let mut warnings = Vec::new();

        let expected = previous_number.map_or(1, |p| p.saturating_add(1));
        match previous_number {
            Some(p) if step.number <= p => errors.push(format!(
                "step {} after step {p}: step numbers must increase",
                step.number
            )),
            _ if step.number > expected => warnings.push(if step.number - expected == 1 {
                format!("step {expected} missing")
            } else {
                format!("steps {expected}–{} missing", step.number - 1)
            }),
            _ => {}
        }
        previous_number = Some(step.number);
        warnings.extend(
            plan.warnings
                .iter()
                .filter(|w| w.line == step.line && w.kind == WarningKind::LegacyTypo)
                .map(|w| w.message.clone()),
        );

        let mut report = StepReport {
            number: step.number,
            line: step.line,
            action: step.action.keyword(),
            verdict: Verdict::Ok,
            q_goal: None,
            branch: None,
            peak_joint_speed_fraction: None,
            peak_joint_acc_fraction: None,
            note: String::new(),
        };
        match &step.action {
            Action::Move(m) => {
                check_move(
                    step,
                    m,
                    titan,
                    options,
                    &mut arm,
                    &mut report,
                    &mut errors,
                    &mut warnings,
                );
            }
            Action::TeleopManual => {
                report.note = "operator episode (pure teleoperation)".into();
                arm.assumed_because = Some(format!("teleop step {}", step.number));
            }
            Action::TeleopAssist(def) => {
                report.note = match def {
                    Some(d) => format!(
                        "operator episode with assist {}",
                        d.functions.to_file_text()
                    ),
                    None => "operator episode with assist (no definition in the plan)".into(),
                };
                if let Some(d) = def {
                    if let Err(e) = d.validate() {
                        errors.push(format!("assist definition: {e}"));
                    }
                    warnings.extend(d.unused_keys_message());
                }
                arm.assumed_because = Some(format!("teleop step {}", step.number));
            }
        }
        report.verdict = if !errors.is_empty() {
            errors.extend(warnings);
            Verdict::Error(errors.join("; "))
        } else if !warnings.is_empty() {
            Verdict::Warning(warnings.join("; "))
        } else {
            Verdict::Ok
        };
        steps.push(report);
    }
    CheckReport { steps }
}

#[allow(clippy::too_many_arguments)]
fn check_move(
    step: &Step,
    m: &Move,
    titan: &Titan2,
    options: &CheckOptions,
    arm: &mut ArmState,
    report: &mut StepReport,
    errors: &mut Vec<String>,
    warnings: &mut Vec<String>,
) {
    if let Some(why) = &arm.assumed_because {
        warnings.push(format!(
            "start assumed: arm position unknown after {why}, checked from {}",
            arm.source
        ));
    }
    let [g_min, g_max] = options.gripper_range;
    if !(m.gripper >= g_min && m.gripper <= g_max) {
        errors.push(format!(
            "gripper {:.0}% outside {:.0}–{:.0}%",
            m.gripper * 100.0,
            g_min * 100.0,
            g_max * 100.0
        ));
    }
    let duration_ok = m.duration_s.is_finite() && m.duration_s > 0.0;
    if !duration_ok {
        errors.push(format!(
            "duration {} s must be finite and > 0",
            m.duration_s
        ));
    }

    let pose = m.pose();
    let q = match titan.ik(&pose, &arm.q) {
        Ok(q) => q,
        Err(e) => {
            errors.push(format!("unreachable: {e}"));
            // The arm stays where it was believed to be; the next move says so.
            arm.assumed_because = Some(format!("step {} (no IK solution)", step.number));
            return;
        }
    };
    report.q_goal = Some(q);
    let branch = titan.branch_of(&q);
    report.branch = Some(branch);

    let names = titan.joint_names();
    let margin = options.joint_margin_rad;
    for (i, lim) in titan.limits.iter().enumerate() {
        if q[i] < lim.min + margin || q[i] > lim.max - margin {
            errors.push(format!(
                "{} at {:.1}° is within {:.1}° of its range [{:.1}°, {:.1}°]",
                names[i],
                q[i].to_degrees(),
                margin.to_degrees(),
                lim.min.to_degrees(),
                lim.max.to_degrees()
            ));
        }
    }

    let from_branch = titan.branch_of(&arm.q);
    if branch != from_branch {
        // Tell the planner whether re-planning on the old branch is possible at all.
        let same_branch_exists = titan
            .ik_all(&pose)
            .iter()
            .filter(|s| s.branch == from_branch)
            .any(|s| titan.nearest_within_limits(&s.q, &arm.q).is_ok());
        errors.push(format!(
            "IK branch changes from {} ({}) to {}{}",
            branch_text(&from_branch),
            arm.source,
            branch_text(&branch),
            if same_branch_exists {
                " (a solution on the old branch exists but is farther in joint space)"
            } else {
                " (no solution on the old branch within limits)"
            }
        ));
    }

    if duration_ok {
        check_speed(titan, &arm.q, &q, m.duration_s, report, errors);
    }

    arm.q = q;
    arm.source = format!("step {}", step.number);
    arm.assumed_because = None;
}

/// Peak joint speed and acceleration of the quintic from `from` to `to` in `t` s.
fn check_speed(
    titan: &Titan2,
    from: &Joints,
    to: &Joints,
    t: f64,
    report: &mut StepReport,
    errors: &mut Vec<String>,
) {
    let names = titan.joint_names();
    let mut worst_v = (0.0, 0); // (fraction, joint)
    let mut worst_a = (0.0, 0);
    let mut t_min: f64 = 0.0;
    for (i, lim) in titan.limits.iter().enumerate() {
        let dq = (to[i] - from[i]).abs();
        let fv = PEAK_SPEED_FACTOR * dq / t / lim.max_vel;
        let fa = PEAK_ACC_FACTOR * dq / (t * t) / lim.max_acc;
        if fv > worst_v.0 {
            worst_v = (fv, i);
        }
        if fa > worst_a.0 {
            worst_a = (fa, i);
        }
        t_min = t_min
            .max(PEAK_SPEED_FACTOR * dq / lim.max_vel)
            .max((PEAK_ACC_FACTOR * dq / lim.max_acc).sqrt());
    }
    report.peak_joint_speed_fraction = Some(worst_v.0);
    report.peak_joint_acc_fraction = Some(worst_a.0);
    let mut too_fast = Vec::new();
    if worst_v.0 > 1.0 {
        let i = worst_v.1;
        too_fast.push(format!(
            "{} peaks at {:.1}°/s (limit {:.1}°/s)",
            names[i],
            (worst_v.0 * titan.limits[i].max_vel).to_degrees(),
            titan.limits[i].max_vel.to_degrees()
        ));
    }
    if worst_a.0 > 1.0 {
        let i = worst_a.1;
        too_fast.push(format!(
            "{} peaks at {:.1}°/s² (limit {:.1}°/s²)",
            names[i],
            (worst_a.0 * titan.limits[i].max_acc).to_degrees(),
            titan.limits[i].max_acc.to_degrees()
        ));
    }
    if too_fast.is_empty() {
        report.note = if worst_v.0 == 0.0 {
            "no joint motion".into()
        } else {
            format!(
                "peak {} of speed limit ({}), {} of acceleration limit ({})",
                percent(worst_v.0),
                names[worst_v.1],
                percent(worst_a.0),
                names[worst_a.1]
            )
        };
    } else {
        // Round the needed duration up to the file's 0.1 s so that it is enough.
        let needed = (t_min * 10.0).ceil() / 10.0;
        errors.push(format!(
            "too fast in {t} s: {}; needs at least {needed:.1} s",
            too_fast.join(", ")
        ));
    }
}

/// `23%`, or `<1%` for a small non-zero fraction.
fn percent(fraction: f64) -> String {
    if fraction > 0.0 && fraction < 0.005 {
        "<1%".into()
    } else {
        format!("{:.0}%", fraction * 100.0)
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(match self {
            Verdict::Ok => "ok",
            Verdict::Warning(_) => "WARNING",
            Verdict::Error(_) => "ERROR",
        })
    }
}

/// An operator-readable table, one row per step, and a summary line.
impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "step  line  action         verdict  reason")?;
        for s in &self.steps {
            let reason = match &s.verdict {
                Verdict::Ok => s.note.clone(),
                Verdict::Warning(m) | Verdict::Error(m) if s.note.is_empty() => m.clone(),
                Verdict::Warning(m) | Verdict::Error(m) => format!("{m}; {}", s.note),
            };
            writeln!(
                f,
                "{:>4}  {:>4}  {:<13}  {:<7}  {}",
                s.number, s.line, s.action, s.verdict, reason
            )?;
        }
        write!(
            f,
            "{}: {} steps, {} with errors, {} with warnings",
            if self.is_ok() {
                "plan OK"
            } else {
                "plan REFUSED"
            },
            self.steps.len(),
            self.errors(),
            self.warnings()
        )
    }
}

/// Where a plan is checked from when the arm's pose is unknown (no servo state): the
/// simulated arm's home, `config/sim-titan.toml`'s `home_deg`. The executive and an offline
/// `hmctl plan check` start from it.
pub fn assumed_start() -> Joints {
    Joints::from([0.0, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians))
}

/// Multiplies every move's duration by `scale` (< 1 shortens a demo), but never below what
/// the joints allow with 10 % headroom, so a scaled plan passes the same check as the plan.
/// The floor is found from the plan's own joint goals, solved at its planned durations.
pub fn scale_durations(plan: &mut Plan, scale: f64, model: &Titan2, start: &Joints) {
    if scale == 1.0 {
        return;
    }
    let report = check(plan, model, start, &CheckOptions::default());
    let mut prev = *start;
    for (step, r) in plan.steps.iter_mut().zip(&report.steps) {
        let Action::Move(m) = &mut step.action else {
            continue;
        };
        let mut floor: f64 = 0.0;
        if let Some(q) = r.q_goal {
            for (i, l) in model.limits.iter().enumerate() {
                let h = (q[i] - prev[i]).abs();
                let t = (PEAK_SPEED_FACTOR * h / l.max_vel)
                    .max((PEAK_ACC_FACTOR * h / l.max_acc).sqrt());
                floor = floor.max(1.1 * t);
            }
            prev = q;
        }
        m.duration_s = (m.duration_s * scale)
            .max(floor)
            .min(m.duration_s.max(floor));
    }
}
