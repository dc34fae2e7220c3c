//! Whether the arm and the tool it carries stay clear of the model's parts along a move.
//!
//! The arm is seven capsules: one around each DH link (frame i−1's origin to frame i's),
//! then the jaw (flange to tool point), each with the radius `config/planner.toml` gives it;
//! a tool is the capsules of [`crate::Tool::body`]. Parts are their solids
//! ([`hmctr_parts::Part::solids`]). The executive moves in joint space (a quintic in each
//! joint from the start to the goal), so a move is sampled along the straight joint-space
//! line, finely enough that no point of the arm moves more than [`SAMPLE_STEP`] between
//! samples.

use hmctr_kinematics::{Joints, Titan2};
use hmctr_parts::Solid;
use nalgebra::{Isometry3, Point3};

use crate::config::Capsule;

/// The largest joint step between samples of a move, rad: 0.25° moves a point 2 m from
/// the axis by 8.7 mm, under half the default margin.
pub const SAMPLE_STEP: f64 = 0.25 * std::f64::consts::PI / 180.0;

/// The names of the arm's capsules, in the order of [`arm_capsules`].
pub const ARM_SEGMENTS: [&str; 7] = [
    "shoulder (link 1)",
    "upper arm (link 2)",
    "forearm (link 3)",
    "wrist (link 4)",
    "wrist (link 5)",
    "wrist (link 6)",
    "jaw",
];

/// What may touch what on one move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allowance {
    /// The part the tool works on in this step, and whether its working capsule may be in
    /// it (the blade in the cut) or must only not touch it (coming and going).
    pub working_on: Option<(usize, bool)>,
}

/// A capsule of the arm or the tool too close to a part.
#[derive(Debug, Clone, PartialEq)]
pub struct Clash {
    /// The arm's segment or the tool's capsule.
    pub what: String,
    /// Index of the part in the model.
    pub part: usize,
    /// Its distance from the part, m (negative: inside it).
    pub clearance: f64,
    /// The clearance it needed, m.
    pub needed: f64,
    /// Where along the move, 0 at its start … 1 at its goal.
    pub at: f64,
}

/// The arm's capsules at `q`, world frame: `(a, b, radius)`.
pub fn arm_capsules(
    titan: &Titan2,
    q: &Joints,
    radius: &[f64; 7],
) -> [(Point3<f64>, Point3<f64>, f64); 7] {
    let frames = titan.frames(q);
    let origin = |f: &Isometry3<f64>| Point3::from(f.translation.vector);
    let tool = titan.fk(q);
    std::array::from_fn(|i| {
        if i < 6 {
            (origin(&frames[i]), origin(&frames[i + 1]), radius[i])
        } else {
            (origin(&frames[6]), origin(&tool), radius[6])
        }
    })
}

/// The worst clash along the joint-space move `from → to`, or `None` if every capsule stays
/// `margin` m from every part (the working capsule as `allowance` says). `tool` is the
/// carried tool's body in the jaw frame, empty for none; `solids` each part's
/// ([`hmctr_parts::Part::solids`]), in the model's order.
#[allow(clippy::too_many_arguments)]
pub fn clash_on_move(
    titan: &Titan2,
    from: &Joints,
    to: &Joints,
    link_radius: &[f64; 7],
    tool: &[Capsule],
    solids: &[Vec<Solid>],
    allowance: Allowance,
    margin: f64,
) -> Option<Clash> {
    let largest = (0..6).map(|i| (to[i] - from[i]).abs()).fold(0.0, f64::max);
    let n = ((largest / SAMPLE_STEP).ceil() as usize).max(1);
    let mut worst: Option<Clash> = None;
    let mut note = |what: &str, part: usize, clearance: f64, needed: f64, at: f64| {
        if clearance < needed
            && worst
                .as_ref()
                .is_none_or(|w| clearance - needed < w.clearance - w.needed)
        {
            worst = Some(Clash {
                what: what.into(),
                part,
                clearance,
                needed,
                at,
            });
        }
    };
    for k in 0..=n {
        let s = k as f64 / n as f64;
        let q = from + (to - from) * s;
        for (i, (a, b, r)) in arm_capsules(titan, &q, link_radius).iter().enumerate() {
            for (p, part) in solids.iter().enumerate() {
                let c = part
                    .iter()
                    .map(|sol| sol.clearance(a, b, *r))
                    .fold(f64::INFINITY, f64::min);
                note(ARM_SEGMENTS[i], p, c, margin, s);
            }
        }
        if tool.is_empty() {
            continue;
        }
        let jaw = titan.fk(&q);
        for cap in tool {
            let (a, b) = (jaw * cap.a, jaw * cap.b);
            for (p, part) in solids.iter().enumerate() {
                let needed = match allowance.working_on {
                    Some((w, inside)) if w == p && cap.working => {
                        if inside {
                            continue;
                        }
                        0.0
                    }
                    _ => margin,
                };
                let c = part
                    .iter()
                    .map(|sol| sol.clearance(&a, &b, cap.radius))
                    .fold(f64::INFINITY, f64::min);
                note(cap.name, p, c, needed, s);
            }
        }
    }
    worst
}
