//! `config/planner.toml`: what the planner knows beyond the arm's kinematics — the space the
//! arm's links take, the tool library (seed §2.3's Select tool and Tool settings windows) and
//! the defaults a spec may override. Millimetres and degrees in the file, SI inside.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use serde::Deserialize;

use crate::error::{line_of, Located};

/// The planner's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Radius of the capsule around each of the arm's seven segments, m (see
    /// [`crate::clearance`]).
    pub link_radius: [f64; 7],
    /// The tools, in file order.
    pub tools: Vec<Tool>,
    /// Default clearance of the arm and its tool from every part, m.
    pub margin: f64,
    /// Default duration of a free move, s (B-14: 15 s).
    pub move_s: f64,
    /// Default distance of the approach point before the cut point, m.
    pub approach: f64,
    /// Distance of a cut's clear point behind its approach point, m.
    pub retreat: f64,
}

/// A tool the arm can hold (or the bare jaw).
#[derive(Debug, Clone, PartialEq)]
pub struct Tool {
    /// The name a spec picks it by.
    pub name: String,
    /// What it does, with its geometry.
    pub kind: ToolKind,
    /// The gripper's opening while it holds the tool, 0 closed … 1 open (B-14: 70 %).
    pub grip: f64,
    /// The opening that lets the tool go (B-14: 100 %).
    pub release: f64,
    /// The working point (the saw's cutting edge, the drill's tip) in the jaw's tool frame
    /// (X approach, Z normal to the saw's blade), m.
    pub point: Vector3<f64>,
    /// Where the tool hangs when the arm does not hold it; `None` for the bare jaw.
    pub stand: Option<Stand>,
    /// The force assist's reference wrench for this tool's work, N and N·m, if it has one.
    pub wrench: Option<[f64; 6]>,
}

/// What a tool does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolKind {
    /// A band saw: its blade runs along the tool frame's Y across a throat, the cutting
    /// edge faces +X, and the body wraps the throat from behind (seed Fig. 16–19).
    Saw(Saw),
    /// A drill: its bit along +X, the tip at the working point.
    Drill(Drill),
    /// The bare jaw: nothing to fetch, nothing that cuts.
    Gripper,
}

impl ToolKind {
    /// `saw`, `drill`, `gripper`: the file's word.
    pub fn word(&self) -> &'static str {
        match self {
            ToolKind::Saw(_) => "saw",
            ToolKind::Drill(_) => "drill",
            ToolKind::Gripper => "gripper",
        }
    }
}

/// A band saw's geometry and settings, m and m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saw {
    /// The opening between the blade guides, along Y: the widest part it can cut.
    pub throat: f64,
    /// From the cutting edge back to the body, along −X: how deep a cut can go.
    pub depth: f64,
    /// Blade thickness.
    pub blade: f64,
    /// Diameter of each guide arm either side of the throat.
    pub arm: f64,
    /// Diameter of the body behind the throat.
    pub body: f64,
    /// The cutting edge's distance from the part's surface at the cut point.
    pub clearance: f64,
    /// How far the edge goes past the part's far side at the final point: enough to part
    /// the pipe, little enough not to trap the blade (seed §3, Fig. 18).
    pub overtravel: f64,
    /// Feed while cutting: the cut's duration is its travel over this.
    pub feed: f64,
}

/// A drill's geometry and settings, m and m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drill {
    /// Length of the bit beyond the chuck.
    pub bit_length: f64,
    /// Bit diameter.
    pub bit: f64,
    /// Diameter of the drill's body behind the chuck.
    pub body: f64,
    /// The tip's distance from the part's surface at the start point.
    pub clearance: f64,
    /// How far the tip goes past the inside of the wall at the final point.
    pub overtravel: f64,
    /// Feed while drilling.
    pub feed: f64,
}

/// A tool stand: where the jaw grasps the tool, and how it comes and goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stand {
    /// The jaw's pose when it holds the tool on the stand (world frame).
    pub grasp: Isometry3<f64>,
    /// Where the jaw comes from, open, before the grasp: an offset from the grasp, world
    /// frame, m (B-14 steps 1–2).
    pub approach: Vector3<f64>,
    /// Where it lifts the tool to after the grasp, an offset from the grasp, m (B-14 step 4).
    pub lift: Vector3<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    margin_mm: f64,
    move_s: f64,
    approach_mm: f64,
    retreat_mm: f64,
    arm: RawArm,
    tool: Vec<toml::Spanned<RawTool>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawArm {
    link_radius_mm: [f64; 7],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTool {
    name: String,
    kind: String,
    #[serde(default)]
    grip_percent: Option<f64>,
    #[serde(default)]
    release_percent: Option<f64>,
    #[serde(default)]
    point_mm: [f64; 3],
    stand: Option<RawStand>,
    wrench: Option<[f64; 6]>,
    // Saw
    throat_mm: Option<f64>,
    depth_mm: Option<f64>,
    blade_mm: Option<f64>,
    arm_mm: Option<f64>,
    body_mm: Option<f64>,
    // Drill
    bit_length_mm: Option<f64>,
    bit_mm: Option<f64>,
    // Both
    clearance_mm: Option<f64>,
    overtravel_mm: Option<f64>,
    feed_mm_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStand {
    grasp_mm: [f64; 3],
    grasp_rpy_deg: [f64; 3],
    approach_mm: [f64; 3],
    lift_mm: [f64; 3],
}

const MM: f64 = 1e-3;

fn v_mm(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2]) * MM
}

impl Stand {
    /// The jaw's poses at the stand: (approach, grasp, lift).
    pub fn poses(&self) -> [Isometry3<f64>; 3] {
        let at = |offset: Vector3<f64>| {
            let mut p = self.grasp;
            p.translation.vector += offset;
            p
        };
        [at(self.approach), self.grasp, at(self.lift)]
    }
}

/// A pose from the plan file's units (mm, and roll/pitch/yaw in degrees).
pub fn pose_mm_deg(xyz_mm: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    let [x, y, z] = xyz_mm;
    let [r, p, w] = rpy_deg;
    hmctr_kinematics::pose_from_plan_mm_deg(x, y, z, r, p, w)
}

impl PlannerConfig {
    /// Parses `text`; errors name `file`, the line and the field.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, Located> {
        let raw: RawConfig =
            toml::from_str(text).map_err(|e| Located::from_toml(file, text, &e))?;
        let at = |line: usize, field: &str, message: String| Located {
            file: file.into(),
            line,
            field: field.into(),
            message,
        };
        let top = |field: &str, v: f64| -> Result<f64, Located> {
            positive(v).map_err(|m| at(0, field, m))
        };
        let margin = top("margin_mm", raw.margin_mm)? * MM;
        let move_s = top("move_s", raw.move_s)?;
        let approach = top("approach_mm", raw.approach_mm)? * MM;
        let retreat = top("retreat_mm", raw.retreat_mm)? * MM;
        let mut link_radius = [0.0; 7];
        for (i, r) in raw.arm.link_radius_mm.iter().enumerate() {
            link_radius[i] = positive(*r).map_err(|m| at(0, "arm.link_radius_mm", m))? * MM;
        }
        let mut tools: Vec<Tool> = Vec::new();
        for spanned in &raw.tool {
            let line = line_of(text, spanned.span().start);
            let t = spanned.get_ref();
            if tools.iter().any(|o| o.name == t.name) {
                return Err(at(
                    line,
                    "name",
                    format!("a second tool named {:?}", t.name),
                ));
            }
            tools.push(tool(t).map_err(|(field, m)| at(line, field, m))?);
        }
        if tools.is_empty() {
            return Err(at(0, "tool", "the library has no tool".into()));
        }
        Ok(Self {
            link_radius,
            tools,
            margin,
            move_s,
            approach,
            retreat,
        })
    }

    /// The tool called `name`.
    pub fn tool(&self, name: &str) -> Option<&Tool> {
        self.tools.iter().find(|t| t.name == name)
    }

    /// The tools' names, for messages.
    pub fn tool_names(&self) -> String {
        let names: Vec<&str> = self.tools.iter().map(|t| t.name.as_str()).collect();
        names.join(", ")
    }
}

fn positive(v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

fn tool(t: &RawTool) -> Result<Tool, (&'static str, String)> {
    let need = |field: &'static str, v: Option<f64>| -> Result<f64, (&'static str, String)> {
        let v = v.ok_or((field, format!("a {} needs `{field}`", t.kind)))?;
        positive(v).map(|v| v * MM).map_err(|m| (field, m))
    };
    let kind = match t.kind.as_str() {
        "saw" => ToolKind::Saw(Saw {
            throat: need("throat_mm", t.throat_mm)?,
            depth: need("depth_mm", t.depth_mm)?,
            blade: need("blade_mm", t.blade_mm)?,
            arm: need("arm_mm", t.arm_mm)?,
            body: need("body_mm", t.body_mm)?,
            clearance: need("clearance_mm", t.clearance_mm)?,
            overtravel: need("overtravel_mm", t.overtravel_mm)?,
            feed: need("feed_mm_s", t.feed_mm_s)?,
        }),
        "drill" => ToolKind::Drill(Drill {
            bit_length: need("bit_length_mm", t.bit_length_mm)?,
            bit: need("bit_mm", t.bit_mm)?,
            body: need("body_mm", t.body_mm)?,
            clearance: need("clearance_mm", t.clearance_mm)?,
            overtravel: need("overtravel_mm", t.overtravel_mm)?,
            feed: need("feed_mm_s", t.feed_mm_s)?,
        }),
        "gripper" => ToolKind::Gripper,
        other => {
            return Err((
                "kind",
                format!("unknown tool kind {other:?}, expected saw, drill or gripper"),
            ))
        }
    };
    let percent = |field: &'static str, v: Option<f64>, default: f64| match v {
        None => Ok(default),
        Some(p) if (0.0..=100.0).contains(&p) => Ok(p / 100.0),
        Some(p) => Err((field, format!("{p} is outside 0–100 (percent open)"))),
    };
    let grip = percent("grip_percent", t.grip_percent, 0.7)?;
    let release = percent("release_percent", t.release_percent, 1.0)?;
    if t.point_mm.iter().any(|c| !c.is_finite()) {
        return Err(("point_mm", "not a finite point".into()));
    }
    let stand = t.stand.as_ref().map(|s| Stand {
        grasp: pose_mm_deg(s.grasp_mm, s.grasp_rpy_deg),
        approach: v_mm(s.approach_mm),
        lift: v_mm(s.lift_mm),
    });
    match (&kind, &stand) {
        (ToolKind::Gripper, Some(_)) => {
            return Err(("stand", "the bare jaw has no stand".into()));
        }
        (ToolKind::Saw(_) | ToolKind::Drill(_), None) => {
            return Err((
                "stand",
                format!("a {} needs a [tool.stand] to be fetched from", t.kind),
            ));
        }
        _ => {}
    }
    Ok(Tool {
        name: t.name.clone(),
        kind,
        grip,
        release,
        point: v_mm(t.point_mm),
        stand,
        wrench: t.wrench,
    })
}

/// One of a tool's solids: `radius` around the segment `a–b` in the jaw's tool frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// What it is, for messages ("blade", "guide arm").
    pub name: &'static str,
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub radius: f64,
    /// The part that does the work (blade, bit): it meets the part it works on.
    pub working: bool,
}

impl Tool {
    /// The tool's body as capsules in the jaw's tool frame. The bare jaw has none (the
    /// arm's last segment is the jaw).
    pub fn body(&self) -> Vec<Capsule> {
        let p = Point3::from(self.point);
        let at = |x: f64, y: f64| p + Vector3::new(x, y, 0.0);
        let to_jaw = |from: Point3<f64>, radius: f64| Capsule {
            name: "handle",
            a: Point3::origin(),
            b: from,
            radius,
            working: false,
        };
        match self.kind {
            ToolKind::Saw(s) => {
                let w = s.throat / 2.0 + s.arm / 2.0;
                let back = -s.depth - s.body / 2.0;
                vec![
                    Capsule {
                        name: "blade",
                        a: at(0.0, -s.throat / 2.0),
                        b: at(0.0, s.throat / 2.0),
                        radius: s.blade / 2.0,
                        working: true,
                    },
                    Capsule {
                        name: "guide arm",
                        a: at(back, -w),
                        b: at(0.0, -w),
                        radius: s.arm / 2.0,
                        working: false,
                    },
                    Capsule {
                        name: "guide arm",
                        a: at(back, w),
                        b: at(0.0, w),
                        radius: s.arm / 2.0,
                        working: false,
                    },
                    Capsule {
                        name: "saw body",
                        a: at(back, -w),
                        b: at(back, w),
                        radius: s.body / 2.0,
                        working: false,
                    },
                    to_jaw(at(back, 0.0), s.arm / 2.0),
                ]
            }
            ToolKind::Drill(d) => vec![
                Capsule {
                    name: "bit",
                    a: at(-d.bit_length, 0.0),
                    b: p,
                    radius: d.bit / 2.0,
                    working: true,
                },
                Capsule {
                    name: "drill body",
                    a: Point3::origin(),
                    b: at(-d.bit_length, 0.0),
                    radius: d.body / 2.0,
                    working: false,
                },
            ],
            ToolKind::Gripper => Vec::new(),
        }
    }

    /// The jaw pose that puts the working point at `point_pose` (same orientation).
    pub fn jaw_for(&self, point_pose: &Isometry3<f64>) -> Isometry3<f64> {
        point_pose * Translation3::from(-self.point)
    }
}
