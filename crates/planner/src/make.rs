//! From a spec, the model, the tools and the arm to a checked plan (seed §2.3, Fig. 4; the
//! structure of Fig. B-14): fetch the tool (approach the stand, grasp, close, lift), the via
//! points, each cut (approach, cut point, final point, back; or a teleop episode at the
//! approach point, assisted with a definition made from the cut), the via points after it,
//! return the tool, park.

use std::fmt;

use hmctr_kinematics::{pose_to_plan_mm_deg, IkError, Joints, Titan2};
use hmctr_parts::Part;
use hmctr_plan::{
    AssistDef, CheckOptions, CheckReport, DurationKey, Move, MoveStyle, ParseOptions, Plan,
    Separator, Step, Verdict,
};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::clearance::{clash_on_move, Allowance, Clash};
use crate::config::{PlannerConfig, Tool};
use crate::error::Located;
use crate::geometry::{CutPlane, CutPoses};
use crate::spec::{CutSpec, Mode, Spec};

/// Free moves get this much more time than the joints need, at least.
const HEADROOM: f64 = 1.25;

/// What the planner needs besides the spec.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub config: &'a PlannerConfig,
    /// The master part list's parts, in the model file's order.
    pub model: &'a [Part],
    pub titan: &'a Titan2,
    /// How far inside each joint's range every goal must be, rad: the servo's
    /// `position_margin_deg` (it refuses a move whose goal is closer to a limit).
    pub joint_margin: f64,
}

/// What one plan step is for, beside what it does.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// In the operator's words: `cut 1: cut point`, `fetch bandsaw: grasp`.
    pub what: String,
    /// The spec's line the step comes from, and its field (`cut[1]`).
    pub line: usize,
    pub field: String,
    /// The tool the jaw holds during the step.
    pub carried: Option<String>,
    /// The part its working capsule meets, and whether it may be inside it.
    pub allowance: Allowance,
}

/// A planned, checked plan.
#[derive(Debug, Clone)]
pub struct Made {
    /// The plan as it reads back from [`Made::text`] (line numbers are the text's).
    pub plan: Plan,
    /// The plan file.
    pub text: String,
    /// One entry per plan step.
    pub steps: Vec<Planned>,
    /// The check of the written plan: `hmctr_plan::check` and the clearance of every move.
    pub report: CheckReport,
    /// Each cut's plane and working-point poses, in spec order (for the view and tests).
    pub cuts: Vec<(CutPlane, CutPoses)>,
}

/// The spec cannot be planned: what and where, and the check's table when it got that far.
#[derive(Debug, Clone)]
pub struct Refusal {
    pub problem: Located,
    pub report: Option<CheckReport>,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.problem.fmt(f)
    }
}

impl std::error::Error for Refusal {}

struct Builder<'a> {
    inputs: Inputs<'a>,
    spec: &'a Spec,
    margin: f64,
    move_s: f64,
    approach: f64,
    retreat: f64,
    q: Joints,
    steps: Vec<(hmctr_plan::Action, Planned)>,
    carried: Option<&'a Tool>,
    cuts: Vec<(CutPlane, CutPoses)>,
}

/// `v` with `decimals` decimals, as the plan parser reads it back (no `-0`).
fn in_file(v: f64, decimals: usize) -> f64 {
    format!("{v:.decimals$}").parse::<f64>().unwrap_or(v) + 0.0
}

/// m → the plan file's 0.1 mm, in m as the parser converts it.
fn file_m(v: f64) -> f64 {
    in_file(v * 1e3, 1) / 1000.0
}

/// A move to `jaw` in the plan file's resolution (0.1 mm, 0.01°, 1 %).
fn move_to(jaw: &Isometry3<f64>, gripper: f64, duration_s: f64) -> Move {
    let p = pose_to_plan_mm_deg(jaw);
    let mut m = Move::new(
        [0, 1, 2].map(|i| in_file(p[i], 1) / 1000.0),
        [3, 4, 5].map(|i| in_file(p[i], 2).to_radians()),
        in_file(gripper * 100.0, 0) / 100.0,
        duration_s,
    );
    m.style = MoveStyle {
        separator: Separator::Space,
        duration_key: DurationKey::TimeDur,
    };
    m
}

fn mm(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z].map(file_m)
}

fn part_name(parts: &[Part], i: usize) -> String {
    match parts.get(i) {
        Some(p) => format!("part {} (a {} {})", i + 1, p.size, p.kind),
        None => format!("part {}", i + 1),
    }
}

impl<'a> Builder<'a> {
    fn located(
        &self,
        line: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Refusal {
        Refusal {
            problem: Located {
                file: self.spec.file.clone(),
                line,
                field: field.into(),
                message: message.into(),
            },
            report: None,
        }
    }

    /// The shortest time the quintic from `from` to `to` takes within every joint's limits.
    fn floor(&self, from: &Joints, to: &Joints) -> f64 {
        let t = self.inputs.titan;
        (0..6)
            .map(|i| {
                let h = (to[i] - from[i]).abs();
                let l = &t.limits[i];
                (hmctr_plan::PEAK_SPEED_FACTOR * h / l.max_vel)
                    .max((hmctr_plan::PEAK_ACC_FACTOR * h / l.max_acc).sqrt())
            })
            .fold(0.0, f64::max)
    }

    /// Joint goals of `poses` solved one from the other from the current joints, as the
    /// executive will, on the current IK branch.
    fn solve(&self, poses: &[Isometry3<f64>]) -> Result<Vec<Joints>, String> {
        let t = self.inputs.titan;
        let branch = t.branch_of(&self.q);
        let mut q = self.q;
        let mut out = Vec::with_capacity(poses.len());
        for pose in poses {
            // The plan file's resolution, as the executive will read it.
            let m = move_to(pose, 0.0, 1.0);
            q = t.ik(&m.pose(), &q).map_err(|e| unreachable(&e))?;
            let margin = self.inputs.joint_margin;
            if let Some(i) = (0..6).find(|&i| {
                let l = &t.limits[i];
                q[i] < l.min + margin || q[i] > l.max - margin
            }) {
                let l = &t.limits[i];
                return Err(format!(
                    "out of the arm's reach: joint {} ({}) would be at {:.1}°, within the servo's {:.1}° margin of its range [{:.0}°, {:.0}°]",
                    i + 1,
                    t.joint_names()[i],
                    q[i].to_degrees(),
                    margin.to_degrees(),
                    l.min.to_degrees(),
                    l.max.to_degrees()
                ));
            }
            if t.branch_of(&q) != branch {
                return Err(format!(
                    "only on another IK branch ({}; the arm is on {})",
                    hmctr_plan::branch_text(&t.branch_of(&q)),
                    hmctr_plan::branch_text(&branch)
                ));
            }
            out.push(q);
        }
        Ok(out)
    }

    /// Adds a move to `jaw`; `duration` `None` is a free move (the spec's time, or what the
    /// joints need with headroom).
    fn push_move(
        &mut self,
        jaw: &Isometry3<f64>,
        q: Joints,
        gripper: f64,
        duration: Option<f64>,
        planned: Planned,
    ) {
        let floor = self.floor(&self.q, &q) * HEADROOM;
        let t = duration.unwrap_or(self.move_s).max(floor);
        let t = in_file((t * 10.0).ceil() / 10.0, 1);
        self.steps
            .push((hmctr_plan::Action::Move(move_to(jaw, gripper, t)), planned));
        self.q = q;
    }

    fn planned(&self, what: String, line: usize, field: &str, allowance: Allowance) -> Planned {
        Planned {
            what,
            line,
            field: field.into(),
            carried: self.carried.map(|t| t.name.clone()),
            allowance,
        }
    }

    fn free(&self, what: String, line: usize, field: &str) -> Planned {
        self.planned(what, line, field, Allowance { working_on: None })
    }

    /// Moves through `poses` (jaw poses), each a free move, or refuses naming `field`.
    fn via(
        &mut self,
        poses: &[crate::spec::Field<Isometry3<f64>>],
        field: &str,
        what: &str,
    ) -> Result<(), Refusal> {
        for (i, v) in poses.iter().enumerate() {
            let q = self.solve(std::slice::from_ref(&v.value)).map_err(|e| {
                self.located(
                    v.line,
                    format!("{field}[{}]", i + 1),
                    format!("the via point is {e}"),
                )
            })?[0];
            let g = self.gripper();
            let planned = self.free(format!("{what}: via point {}", i + 1), v.line, field);
            self.push_move(&v.value, q, g, None, planned);
        }
        Ok(())
    }

    fn gripper(&self) -> f64 {
        self.carried.map_or(1.0, |t| t.grip)
    }

    fn fetch(&mut self, tool: &'a Tool, line: usize, field: &str) -> Result<(), Refusal> {
        let [approach, grasp, lift] = tool
            .stand
            .expect("a tool to fetch has a stand (checked by the config)")
            .poses();
        let q = self
            .solve(&[approach, grasp, lift])
            .map_err(|e| self.located(line, field, format!("the {}'s stand is {e}", tool.name)))?;
        let name = &tool.name;
        let p = self.free(format!("fetch {name}: approach the stand"), line, field);
        self.push_move(&approach, q[0], tool.release, None, p);
        let p = self.free(format!("fetch {name}: reach the grasp"), line, field);
        self.push_move(&grasp, q[1], tool.release, None, p);
        let p = self.free(format!("fetch {name}: close on it"), line, field);
        self.push_move(&grasp, q[1], tool.grip, None, p);
        self.carried = Some(tool);
        let p = self.free(format!("fetch {name}: lift it off"), line, field);
        self.push_move(&lift, q[2], tool.grip, None, p);
        Ok(())
    }

    fn give_back(&mut self, line: usize, field: &str) -> Result<(), Refusal> {
        let Some(tool) = self.carried else {
            return Ok(());
        };
        let [away, grasp, lift] = tool.stand.expect("a carried tool has a stand").poses();
        let q = self
            .solve(&[lift, grasp, away])
            .map_err(|e| self.located(line, field, format!("the {}'s stand is {e}", tool.name)))?;
        let name = &tool.name;
        let p = self.free(format!("return {name}: above the stand"), line, field);
        self.push_move(&lift, q[0], tool.grip, None, p);
        let p = self.free(format!("return {name}: onto the stand"), line, field);
        self.push_move(&grasp, q[1], tool.grip, None, p);
        let p = self.free(format!("return {name}: let go"), line, field);
        self.push_move(&grasp, q[1], tool.release, None, p);
        self.carried = None;
        let p = self.free(format!("return {name}: back away"), line, field);
        self.push_move(&away, q[2], tool.release, None, p);
        Ok(())
    }

    fn cut(&mut self, c: &CutSpec, tool: &'a Tool) -> Result<(), Refusal> {
        let field = format!("cut[{}]", c.number);
        let parts = self.inputs.model;
        let part = parts.get(c.part.value).ok_or_else(|| {
            self.located(
                c.part.line,
                format!("{field}.part"),
                format!(
                    "there is no part {} in the model ({} parts)",
                    c.part.value + 1,
                    parts.len()
                ),
            )
        })?;
        let base = Point3::from(self.inputs.titan.mount.translation.vector);
        let what = format!("cut {} ({})", c.number, part_name(parts, c.part.value));
        let angles: Vec<f64> = match &c.approach_angle {
            Some(a) => vec![a.value],
            None => std::iter::once(0.0)
                .chain((1..=6).flat_map(|k| [k as f64 * 15.0, -(k as f64) * 15.0]))
                .map(f64::to_radians)
                .collect(),
        };
        // For each turn of the arrow, the plane's normal has two senses; take the first
        // turn the arm reaches on its branch, in the sense with the least joint motion.
        let mut best: Option<(CutPlane, CutPoses, Vec<Joints>, f64)> = None;
        let mut why = String::new();
        for angle in angles {
            let plane = CutPlane::new(part, c.offset.value, angle, &base)
                .map_err(|e| self.located(c.offset.line, format!("{field}.offset_mm"), e))?;
            for sign in [1.0, -1.0] {
                let poses = plane
                    .poses(tool, self.approach, self.retreat, sign)
                    .map_err(|e| self.located(c.line, field.clone(), format!("{what}: {e}")))?;
                let jaw =
                    [poses.clear, poses.approach, poses.cut, poses.fin].map(|p| tool.jaw_for(&p));
                match self.solve(&jaw) {
                    Ok(q) => {
                        let t = self.inputs.titan;
                        let cost =
                            t.joint_distance(&self.q, &q[0]) + t.joint_distance(&q[0], &q[3]);
                        if best.as_ref().is_none_or(|b| cost < b.3) {
                            best = Some((plane, poses, q, cost));
                        }
                    }
                    Err(e) if why.is_empty() => why = e,
                    Err(_) => {}
                }
            }
            if best.is_some() {
                break;
            }
        }
        let Some((plane, poses, q, _)) = best else {
            let (line, tried) = match &c.approach_angle {
                Some(a) => (
                    a.line,
                    format!("at approach_deg {:.0}", a.value.to_degrees()),
                ),
                None => (c.line, "at every approach from -90° to 90°".to_string()),
            };
            return Err(self.located(
                line,
                field,
                format!(
                    "{what}: the cut at {:.0} mm is {why} ({tried}); move the cut or turn the approach",
                    c.offset.value * 1e3
                ),
            ));
        };
        // Jaw poses and joints: 0 clear, 1 approach, 2 cut, 3 final.
        let jaw = [poses.clear, poses.approach, poses.cut, poses.fin].map(|p| tool.jaw_for(&p));
        let g = tool.grip;
        let coming = Allowance {
            working_on: Some((c.part.value, false)),
        };
        let inside = Allowance {
            working_on: Some((c.part.value, true)),
        };
        let p = self.planned(format!("{what}: clear point"), c.line, &field, coming);
        self.push_move(&jaw[0], q[0], g, None, p);
        let p = self.planned(format!("{what}: approach point"), c.line, &field, coming);
        self.push_move(&jaw[1], q[1], g, None, p);
        let feed = match (&c.feed, tool.kind) {
            (Some(f), _) => f.value,
            (None, crate::ToolKind::Saw(s)) => s.feed,
            (None, crate::ToolKind::Drill(d)) => d.feed,
            (None, crate::ToolKind::Gripper) => {
                unreachable!("the gripper cannot cut (refused by the geometry)")
            }
        };
        let travel = (poses.fin.translation.vector - poses.cut.translation.vector).norm();
        match c.mode.value {
            Mode::Autonomous => {
                let p = self.planned(format!("{what}: cut point"), c.line, &field, coming);
                self.push_move(&jaw[2], q[2], g, None, p);
                let p = self.planned(
                    format!("{what}: cut to the final point"),
                    c.line,
                    &field,
                    inside,
                );
                self.push_move(&jaw[3], q[3], g, Some(travel / feed), p);
                let p = self.planned(
                    format!("{what}: back out of the cut"),
                    c.line,
                    &field,
                    inside,
                );
                self.push_move(&jaw[2], q[2], g, Some(travel / feed), p);
            }
            Mode::Teleop => {
                let p = self.planned(format!("{what}: the operator cuts"), c.line, &field, inside);
                self.steps.push((hmctr_plan::Action::TeleopManual, p));
            }
            Mode::Assist(f) => {
                if f.planar && f.linear {
                    return Err(self.located(
                        c.mode.line,
                        format!("{field}.assist"),
                        "planar and linear share a definition's p1 and p2: pick one",
                    ));
                }
                let point = |i: usize| Point3::from(jaw[i].translation.vector);
                let (a, cut, fin) = (point(1), point(2), point(3));
                let mut def = AssistDef {
                    functions: f,
                    ..AssistDef::default()
                };
                if f.planar || f.velocity {
                    def.goal_m = Some(mm(&fin));
                }
                if f.planar {
                    // GP at the end of the cut, PP1 at the approach, PP2 across: the normal
                    // (PP1 − GP) × (PP2 − GP) is the tool's Z, the frame's X the cut's way.
                    let across = jaw[3].rotation * Vector3::y();
                    def.p1_m = Some(mm(&a));
                    def.p2_m = Some(mm(&(fin - across * 0.1)));
                }
                if f.linear {
                    def.p1_m = Some(mm(&cut));
                    def.p2_m = Some(mm(&fin));
                }
                if f.velocity {
                    def.safe_distance_m = Some(file_m((fin - a).norm()));
                }
                if f.force {
                    def.wrench = Some(tool.wrench.ok_or_else(|| {
                        self.located(
                            c.mode.line,
                            format!("{field}.assist"),
                            format!("force assist needs the {}'s reference `wrench` in the planner config", tool.name),
                        )
                    })?);
                }
                let p = self.planned(
                    format!("{what}: the operator cuts, assisted ({})", f.to_file_text()),
                    c.line,
                    &field,
                    inside,
                );
                self.steps
                    .push((hmctr_plan::Action::TeleopAssist(Some(def)), p));
            }
        }
        // Back to the approach point: after an episode the arm is where the operator left
        // it, which the check assumes to be the approach point.
        let p = self.planned(
            format!("{what}: retract to the approach point"),
            c.line,
            &field,
            coming,
        );
        self.push_move(&jaw[1], q[1], g, None, p);
        let p = self.planned(
            format!("{what}: back to the clear point"),
            c.line,
            &field,
            coming,
        );
        self.push_move(&jaw[0], q[0], g, None, p);
        self.cuts.push((plane, poses));
        Ok(())
    }
}

fn unreachable(e: &IkError) -> String {
    format!(
        "out of the arm's reach ({})",
        e.to_string().trim_start_matches("IK: ")
    )
}

/// Plans `spec`: the plan, its text, what each step is for, and the check of all of it.
/// Refused — with the spec's file, line and field — when a cut cannot be made, a pose is
/// out of reach, or the check finds an error (a clash names the step, the arm's segment or
/// the tool's part, and the model's part).
pub fn make(spec: &Spec, inputs: Inputs<'_>) -> Result<Made, Refusal> {
    let config = inputs.config;
    let start = spec.start.unwrap_or_else(hmctr_plan::assumed_start);
    let mut b = Builder {
        inputs,
        spec,
        margin: spec.margin.unwrap_or(config.margin),
        move_s: spec.move_s.unwrap_or(config.move_s),
        approach: spec.approach.unwrap_or(config.approach),
        retreat: config.retreat,
        q: start,
        steps: Vec::new(),
        carried: None,
        cuts: Vec::new(),
    };
    let tool_of = |b: &Builder, name: &crate::spec::Field<String>, field: &str| {
        config.tool(&name.value).ok_or_else(|| {
            b.located(
                name.line,
                field,
                format!(
                    "no tool {:?} in the planner config (it has {})",
                    name.value,
                    config.tool_names()
                ),
            )
        })
    };
    let mut fetched = false;
    for c in &spec.cuts {
        let (tool, line, field) = match &c.tool {
            Some(t) => (
                tool_of(&b, t, &format!("cut[{}].tool", c.number))?,
                t.line,
                format!("cut[{}].tool", c.number),
            ),
            None => (
                tool_of(&b, &spec.tool, "tool")?,
                spec.tool.line,
                "tool".to_string(),
            ),
        };
        if b.carried.map(|t| &t.name) != Some(&tool.name) {
            if matches!(tool.kind, crate::ToolKind::Gripper) {
                return Err(b.located(
                    line,
                    field,
                    format!(
                        "{} is the bare jaw: it cannot cut (pick a saw or a drill)",
                        tool.name
                    ),
                ));
            }
            b.give_back(line, &field)?;
            b.fetch(tool, line, &field)?;
            if !std::mem::replace(&mut fetched, true) {
                b.via(
                    &spec.via_after_fetch,
                    "via_after_fetch",
                    &format!("after fetching the {}", tool.name),
                )?;
            }
        }
        b.cut(c, tool)?;
        b.via(
            &c.via_after,
            &format!("cut[{}].via_after", c.number),
            &format!("after cut {}", c.number),
        )?;
    }
    let last = spec.cuts.last().map_or(0, |c| c.line);
    b.give_back(last, "tool")?;
    if let Some(park) = &spec.park {
        let q = b
            .solve(std::slice::from_ref(&park.value))
            .map_err(|e| b.located(park.line, "park", format!("the park pose is {e}")))?[0];
        let p = b.free("park".into(), park.line, "park");
        b.push_move(&park.value, q, 1.0, None, p);
    }
    finish(b, start)
}

fn finish(b: Builder<'_>, start: Joints) -> Result<Made, Refusal> {
    let (actions, steps): (Vec<_>, Vec<_>) = b.steps.into_iter().unzip();
    let plan = Plan {
        steps: actions
            .into_iter()
            .enumerate()
            .map(|(i, action)| Step {
                number: i as u32 + 1,
                action,
                line: i + 1,
            })
            .collect(),
        warnings: Vec::new(),
    };
    let text = hmctr_plan::write(&plan);
    let plan = hmctr_plan::parse(&text, &ParseOptions::new("(planned)"))
        .expect("the planner writes plans its parser reads");
    let inputs = b.inputs;
    let options = CheckOptions {
        joint_margin_rad: inputs.joint_margin,
        ..CheckOptions::default()
    };
    let mut report = hmctr_plan::check(&plan, inputs.titan, &start, &options);
    let tools: Vec<_> = inputs
        .config
        .tools
        .iter()
        .map(|t| (t.name.clone(), t.body()))
        .collect();
    let solids: Vec<_> = inputs.model.iter().map(Part::solids).collect();
    let mut q = start;
    let mut first: Option<(usize, String)> = None;
    for (i, (r, planned)) in report.steps.iter_mut().zip(&steps).enumerate() {
        let Some(goal) = r.q_goal else {
            continue;
        };
        let body = planned
            .carried
            .as_ref()
            .and_then(|n| tools.iter().find(|(t, _)| t == n))
            .map_or(&[][..], |(_, b)| b.as_slice());
        if let Some(clash) = clash_on_move(
            inputs.titan,
            &q,
            &goal,
            &inputs.config.link_radius,
            body,
            &solids,
            planned.allowance,
            b.margin,
        ) {
            let m = clash_text(&clash, inputs.model);
            r.verdict = match &r.verdict {
                Verdict::Error(e) => Verdict::Error(format!("{e}; {m}")),
                _ => Verdict::Error(m.clone()),
            };
            first.get_or_insert((i, m));
        }
        q = goal;
    }
    if first.is_none() {
        first = report
            .steps
            .iter()
            .enumerate()
            .find_map(|(i, s)| match &s.verdict {
                Verdict::Error(e) => Some((i, e.clone())),
                _ => None,
            });
    }
    if let Some((i, m)) = first {
        let p = &steps[i];
        return Err(Refusal {
            problem: Located {
                file: b.spec.file.clone(),
                line: p.line,
                field: p.field.clone(),
                message: format!("step {} ({}): {m}", i + 1, p.what),
            },
            report: Some(report),
        });
    }
    Ok(Made {
        plan,
        text,
        steps,
        report,
        cuts: b.cuts,
    })
}

fn clash_text(c: &Clash, parts: &[Part]) -> String {
    let how = if c.clearance < 0.0 {
        format!("would go {:.0} mm into", -c.clearance * 1e3)
    } else {
        format!("would pass {:.0} mm from", c.clearance * 1e3)
    };
    format!(
        "the {} {how} {} at {:.0} % of the move (it needs {:.0} mm)",
        c.what,
        part_name(parts, c.part),
        c.at * 100.0,
        c.needed * 1e3
    )
}
