//! The planner's input, a declarative spec (`hmctl plan make SPEC.toml`): what the seed's
//! windows ask (Select tool, Tool settings, Mode selection, Cut point selection, Via points,
//! More cuts), written down so the same answers give the same plan.
//!
//! ```toml
//! model = "../models/mockup.model"   # the master part list, relative to this file
//! tool = "bandsaw"                   # from config/planner.toml
//! margin_mm = 20                     # optional: clearance from every part
//! move_s = 15                        # optional: duration of a free move
//! approach_mm = 25                   # optional: approach point before the cut point
//! via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]   # x y z mm, roll pitch yaw deg
//! park = [-265, 1000, 1100, 90, 43, 0]               # optional last move
//!
//! [[cut]]
//! part = 1              # the model file's first part
//! offset_mm = 500       # the cut plane's distance from the part's base end, along its axis
//! approach_deg = 30     # optional: the approach arrow turned about the axis, from across the
//!                       # axis away from the arm (+ turns it down over a level pipe); when
//!                       # left out, the first reachable of 0°, ±15° … ±90°
//! feed_mm_s = 0.8       # optional: the cutting feed, if not the tool's
//! mode = "autonomous"   # autonomous, teleop or assist
//! assist = "planar+velocity"   # mode = "assist" only; the default
//! via_after = []        # via points after this cut
//! ```

use std::collections::BTreeSet;

use hmctr_kinematics::Joints;
use hmctr_plan::AssistFunctions;
use nalgebra::Isometry3;
use serde::Deserialize;
use toml::Spanned;

use crate::config::pose_mm_deg;
use crate::error::{line_of, Located};

/// A value and the line it was written on.
#[derive(Debug, Clone, PartialEq)]
pub struct Field<T> {
    pub value: T,
    pub line: usize,
}

/// A parsed spec, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// The file name, for messages.
    pub file: String,
    /// The model file, as written (relative to the spec's directory).
    pub model: Field<String>,
    /// The tool every cut uses unless it names its own.
    pub tool: Field<String>,
    /// Overrides of the planner config's defaults, m and s.
    pub margin: Option<f64>,
    pub move_s: Option<f64>,
    pub approach: Option<f64>,
    /// Joints the plan starts from (default: the simulated arm's home).
    pub start: Option<Joints>,
    /// Via points after the first tool is fetched (B-14 step 5).
    pub via_after_fetch: Vec<Field<Isometry3<f64>>>,
    /// The plan's last move, after the tool is back on its stand.
    pub park: Option<Field<Isometry3<f64>>>,
    /// The operations, in order.
    pub cuts: Vec<CutSpec>,
}

/// One cut (or hole, with a drill).
#[derive(Debug, Clone, PartialEq)]
pub struct CutSpec {
    /// 1-based number of the cut in the spec, for messages.
    pub number: usize,
    /// The line of `[[cut]]`.
    pub line: usize,
    /// 0-based index into the model's parts (the file's `part` is 1-based).
    pub part: Field<usize>,
    /// Distance of the cut plane from the part's base end along its axis, m.
    pub offset: Field<f64>,
    /// The approach direction's turn about the part's axis, rad; `None`: the planner turns
    /// it to the first reachable of 0°, ±15°, … ±90°.
    pub approach_angle: Option<Field<f64>>,
    /// The tool, if not the spec's.
    pub tool: Option<Field<String>>,
    /// The feed while cutting, m/s, if not the tool's (the seed's Tool settings window).
    pub feed: Option<Field<f64>>,
    /// Autonomous, teleoperated or assisted.
    pub mode: Field<Mode>,
    /// Via points after this cut.
    pub via_after: Vec<Field<Isometry3<f64>>>,
}

/// The seed's Mode selection window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// The arm makes the cut by itself: approach, cut, final, back.
    Autonomous,
    /// The operator makes it, unassisted (`teleop_manual` at the approach point).
    Teleop,
    /// The operator makes it with these assist functions, defined from the cut.
    Assist(AssistFunctions),
}

impl Mode {
    /// `autonomous`, `teleop`, `assist planar+velocity`.
    pub fn describe(&self) -> String {
        match self {
            Mode::Autonomous => "autonomous".into(),
            Mode::Teleop => "teleop".into(),
            Mode::Assist(f) => format!("assist {}", f.to_file_text()),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    model: Spanned<String>,
    tool: Spanned<String>,
    margin_mm: Option<Spanned<f64>>,
    move_s: Option<Spanned<f64>>,
    approach_mm: Option<Spanned<f64>>,
    start_deg: Option<Spanned<[f64; 6]>>,
    #[serde(default)]
    via_after_fetch: Vec<Spanned<[f64; 6]>>,
    park: Option<Spanned<[f64; 6]>>,
    #[serde(default)]
    cut: Vec<Spanned<RawCut>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCut {
    part: Spanned<i64>,
    offset_mm: Spanned<f64>,
    #[serde(default)]
    approach_deg: Option<Spanned<f64>>,
    tool: Option<Spanned<String>>,
    feed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    mode: Option<Spanned<String>>,
    assist: Option<Spanned<String>>,
    #[serde(default)]
    via_after: Vec<Spanned<[f64; 6]>>,
}

/// The default assist of an assisted cut: held on the cut plane, slowed near its end.
pub const DEFAULT_ASSIST: &str = "planar+velocity";

/// Parses a spec; errors name `file`, the line and the field.
pub fn parse_spec(text: &str, file: &str) -> Result<Spec, Located> {
    let raw: RawSpec = toml::from_str(text).map_err(|e| Located::from_toml(file, text, &e))?;
    let line = |start: usize| line_of(text, start);
    let err = |at: usize, field: String, message: String| Located {
        file: file.into(),
        line: line(at),
        field,
        message,
    };
    let field = |s: &Spanned<String>| Field {
        value: s.get_ref().clone(),
        line: line(s.span().start),
    };
    let length =
        |s: &Option<Spanned<f64>>, name: &str, scale: f64| -> Result<Option<f64>, Located> {
            match s {
                None => Ok(None),
                Some(v) if v.get_ref().is_finite() && *v.get_ref() > 0.0 => {
                    Ok(Some(v.get_ref() * scale))
                }
                Some(v) => Err(err(
                    v.span().start,
                    name.into(),
                    format!("{} must be a positive number", v.get_ref()),
                )),
            }
        };
    let pose = |s: &Spanned<[f64; 6]>, name: String| -> Result<Field<Isometry3<f64>>, Located> {
        let p = s.get_ref();
        if p.iter().any(|c| !c.is_finite()) {
            return Err(err(s.span().start, name, "not a finite pose".into()));
        }
        Ok(Field {
            value: pose_mm_deg([p[0], p[1], p[2]], [p[3], p[4], p[5]]),
            line: line(s.span().start),
        })
    };
    let poses = |list: &[Spanned<[f64; 6]>], name: &str| -> Result<Vec<_>, Located> {
        list.iter()
            .enumerate()
            .map(|(i, s)| pose(s, format!("{name}[{}]", i + 1)))
            .collect()
    };
    let start = match &raw.start_deg {
        None => None,
        Some(s) if s.get_ref().iter().all(|c| c.is_finite()) => {
            Some(Joints::from(s.get_ref().map(f64::to_radians)))
        }
        Some(s) => {
            return Err(err(s.span().start, "start_deg".into(), "not finite".into()));
        }
    };
    let mut cuts = Vec::new();
    for (i, c) in raw.cut.iter().enumerate() {
        let number = i + 1;
        let name = |f: &str| format!("cut[{number}].{f}");
        let r = c.get_ref();
        let part = *r.part.get_ref();
        if part < 1 {
            return Err(err(
                r.part.span().start,
                name("part"),
                format!("{part}: parts are numbered from 1, in the model file's order"),
            ));
        }
        let offset = *r.offset_mm.get_ref();
        if !offset.is_finite() {
            return Err(err(
                r.offset_mm.span().start,
                name("offset_mm"),
                "not finite".into(),
            ));
        }
        let angle = match &r.approach_deg {
            None => None,
            Some(a) if a.get_ref().is_finite() => Some(Field {
                value: a.get_ref().to_radians(),
                line: line(a.span().start),
            }),
            Some(a) => {
                return Err(err(
                    a.span().start,
                    name("approach_deg"),
                    "not finite".into(),
                ));
            }
        };
        let mode_word = r
            .mode
            .as_ref()
            .map_or("autonomous", |m| m.get_ref().as_str());
        let mode_line = r
            .mode
            .as_ref()
            .map_or(line(c.span().start), |m| line(m.span().start));
        let mode = match (mode_word, &r.assist) {
            ("autonomous" | "teleop", Some(a)) => {
                return Err(err(
                    a.span().start,
                    name("assist"),
                    format!("assist functions are for mode = \"assist\", not {mode_word:?}"),
                ))
            }
            ("autonomous", None) => Mode::Autonomous,
            ("teleop", None) => Mode::Teleop,
            ("assist", a) => {
                let text = a.as_ref().map_or(DEFAULT_ASSIST, |a| a.get_ref().as_str());
                let at = a.as_ref().map_or(c.span().start, |a| a.span().start);
                Mode::Assist(functions(text).map_err(|m| err(at, name("assist"), m))?)
            }
            (other, _) => {
                let at = r.mode.as_ref().map_or(c.span().start, |m| m.span().start);
                return Err(err(
                    at,
                    name("mode"),
                    format!("unknown mode {other:?}, expected autonomous, teleop or assist"),
                ));
            }
        };
        let feed = match &r.feed_mm_s {
            None => None,
            Some(f) if f.get_ref().is_finite() && *f.get_ref() > 0.0 => Some(Field {
                value: f.get_ref() * 1e-3,
                line: line(f.span().start),
            }),
            Some(f) => {
                return Err(err(
                    f.span().start,
                    name("feed_mm_s"),
                    format!("{} must be a positive number", f.get_ref()),
                ))
            }
        };
        cuts.push(CutSpec {
            number,
            line: line(c.span().start),
            part: Field {
                value: (part - 1) as usize,
                line: line(r.part.span().start),
            },
            offset: Field {
                value: offset * 1e-3,
                line: line(r.offset_mm.span().start),
            },
            approach_angle: angle,
            tool: r.tool.as_ref().map(field),
            feed,
            mode: Field {
                value: mode,
                line: mode_line,
            },
            via_after: poses(&r.via_after, &name("via_after"))?,
        });
    }
    if cuts.is_empty() {
        return Err(Located {
            file: file.into(),
            line: 0,
            field: "cut".into(),
            message: "the spec has no [[cut]]: nothing to plan".into(),
        });
    }
    Ok(Spec {
        file: file.into(),
        model: field(&raw.model),
        tool: field(&raw.tool),
        margin: length(&raw.margin_mm, "margin_mm", 1e-3)?,
        move_s: length(&raw.move_s, "move_s", 1.0)?,
        approach: length(&raw.approach_mm, "approach_mm", 1e-3)?,
        start,
        via_after_fetch: poses(&raw.via_after_fetch, "via_after_fetch")?,
        park: raw
            .park
            .as_ref()
            .map(|p| pose(p, "park".into()))
            .transpose()?,
        cuts,
    })
}

/// `planar+velocity` → the functions, each named once.
fn functions(text: &str) -> Result<AssistFunctions, String> {
    let mut f = AssistFunctions::default();
    let mut seen = BTreeSet::new();
    for word in text.split('+') {
        let Some(flag) = f.flag_mut(word) else {
            return Err(format!(
                "unknown assist function {word:?}, expected {}",
                AssistFunctions::NAMES.join(", ")
            ));
        };
        if !seen.insert(word) {
            return Err(format!("{word} named twice"));
        }
        *flag = true;
    }
    Ok(f)
}

/// A spec in its file's own terms (mm, degrees, names), for a program that writes one — the
/// wizard of `hmctl plan new` — and reads one back to edit. [`parse_spec`] checks it.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Draft {
    pub model: String,
    pub tool: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub margin_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub move_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub approach_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_deg: Option<[f64; 6]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub via_after_fetch: Vec<[f64; 6]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub park: Option<[f64; 6]>,
    #[serde(default)]
    pub cut: Vec<DraftCut>,
}

/// One `[[cut]]` of a [`Draft`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DraftCut {
    pub part: i64,
    pub offset_mm: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub approach_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feed_mm_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub assist: Option<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub via_after: Vec<[f64; 6]>,
}

impl Draft {
    /// The spec file's text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a draft is plain values and tables")
    }

    /// A spec file read as a draft (not checked: [`parse_spec`] does that).
    pub fn from_toml(text: &str, file: &str) -> Result<Self, Located> {
        toml::from_str(text).map_err(|e| Located::from_toml(file, text, &e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_draft_written_reads_back_as_the_same_spec_and_draft() {
        let draft = Draft {
            model: "m.model".into(),
            tool: "bandsaw".into(),
            margin_mm: Some(25.0),
            via_after_fetch: vec![[100.0, 1200.0, 1300.0, 90.0, 45.0, 0.0]],
            park: Some([-265.0, 1000.0, 1100.0, 90.0, 43.0, 0.0]),
            cut: vec![
                DraftCut {
                    part: 1,
                    offset_mm: 850.0,
                    ..DraftCut::default()
                },
                DraftCut {
                    part: 2,
                    offset_mm: 300.5,
                    approach_deg: Some(-15.0),
                    tool: Some("drill".into()),
                    feed_mm_s: Some(0.4),
                    mode: Some("assist".into()),
                    assist: Some("linear+velocity".into()),
                    via_after: vec![[600.0, 1000.0, 1400.0, 90.0, 45.0, 0.0]],
                },
            ],
            ..Draft::default()
        };
        let text = draft.to_toml();
        assert_eq!(Draft::from_toml(&text, "d.toml").unwrap(), draft);
        let spec = parse_spec(&text, "d.toml").unwrap();
        assert_eq!(spec.margin, Some(0.025));
        assert_eq!(spec.cuts.len(), 2);
        let c = &spec.cuts[1];
        assert_eq!((c.part.value, c.offset.value), (1, 0.3005));
        assert_eq!(c.tool.as_ref().unwrap().value, "drill");
        assert!(matches!(c.mode.value, Mode::Assist(f) if f.linear && f.velocity && !f.planar));
        assert_eq!(c.via_after.len(), 1);
    }
}
