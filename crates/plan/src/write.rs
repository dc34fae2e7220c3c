//! The plan-file writer: one line per step, in the spelling each move remembers.

use std::fmt::Write as _;

use crate::assist::AssistDef;
use crate::model::{Action, Move, Plan, Separator};
use crate::units::{Unit, DEG, MM, MM_PLAIN, PERCENT, PLAIN};

/// Writes a plan file. Every line ends with `\n`; comments, blank lines and source line
/// numbers are not kept. Teleop steps, which carry no spelling of their own, use the
/// separator of the nearest move before them (after them for leading ones; tabs when
/// the plan has no move). Numbers: see the crate documentation ("Writer precision").
pub fn write(plan: &Plan) -> String {
    let separators = teleop_separators(plan);
    let mut out = String::new();
    for (step, sep) in plan.steps.iter().zip(separators) {
        let sep = sep.as_str();
        let mut fields: Vec<String> = vec![step.number.to_string(), step.action.keyword().into()];
        match &step.action {
            Action::Move(m) => fields.extend(move_fields(m)),
            Action::TeleopManual | Action::TeleopAssist(None) => {}
            Action::TeleopAssist(Some(def)) => fields.extend(assist_fields(def)),
        }
        let _ = writeln!(out, "{}", fields.join(sep));
    }
    out
}

/// The separator each step's line is written with.
fn teleop_separators(plan: &Plan) -> Vec<Separator> {
    let own = |i: usize| match &plan.steps[i].action {
        Action::Move(m) => Some(m.style.separator),
        _ => None,
    };
    let n = plan.steps.len();
    let first_move = (0..n).find_map(own).unwrap_or_default();
    let mut last = first_move;
    (0..n)
        .map(|i| {
            if let Some(s) = own(i) {
                last = s;
            }
            last
        })
        .collect()
}

fn field(key: &str, values: &[f64], unit: Unit) -> String {
    let mut text = key.to_string();
    for &v in values {
        text.push(' ');
        text.push_str(&unit.format(v));
    }
    text
}

fn move_fields(m: &Move) -> Vec<String> {
    let [x, y, z] = m.position_m;
    let [roll, pitch, yaw] = m.rpy_rad;
    vec![
        field("x", &[x], MM),
        field("y", &[y], MM),
        field("z", &[z], MM),
        field("roll", &[roll], DEG),
        field("pitch", &[pitch], DEG),
        field("yaw", &[yaw], DEG),
        field("Gripper", &[m.gripper], PERCENT),
        field(m.style.duration_key.as_str(), &[m.duration_s], PLAIN),
    ]
}

fn assist_fields(def: &AssistDef) -> Vec<String> {
    let mut fields = vec![format!("function {}", def.functions.to_file_text())];
    let points = [("gp", def.goal_m), ("p1", def.p1_m), ("p2", def.p2_m)];
    for (key, p) in points {
        if let Some(p) = p {
            fields.push(field(key, &p, MM));
        }
    }
    if let Some(s) = def.safe_distance_m {
        fields.push(field("safe", &[s], MM_PLAIN));
    }
    if let Some(s) = def.linear_scale {
        fields.push(field("linear_scale", &[s], PLAIN));
    }
    if let Some(s) = def.angular_scale {
        fields.push(field("angular_scale", &[s], PLAIN));
    }
    if let Some(w) = def.wrench {
        fields.push(field("wrench", &w, PLAIN));
    }
    if let Some(axes) = def.force_axes {
        fields.push(format!(
            "force_axes {}",
            hmctr_domain::force_axis::names(axes)
        ));
    }
    fields
}
