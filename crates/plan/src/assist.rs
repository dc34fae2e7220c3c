//! Assist definitions carried by `teleop_assist` steps (the seed's "velocity maps
//! included in the task plan", report §2.4 and Appendix A).

use std::fmt;

use hmctr_domain::assist_fn;
use nalgebra::Vector3;

/// Points closer than this (m) count as the same point; a plane or line through them
/// is undefined. 1 mm is ten times the plan file's printed resolution.
pub const MIN_POINT_SEPARATION_M: f64 = 1e-3;

/// Which assist functions an episode enables (`function planar+velocity+force`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AssistFunctions {
    /// Planar constraint ("P"): motion kept in the plane GP, PP1, PP2.
    pub planar: bool,
    /// Linear constraint ("L"): motion kept on the line LP1–LP2.
    pub linear: bool,
    /// Velocity scaling ("V"): slower near the task location GP.
    pub velocity: bool,
    /// Force assist: velocity scaled by the contact wrench against a reference.
    pub force: bool,
}

impl AssistFunctions {
    /// File names of the functions, in the order the writer prints them.
    pub const NAMES: [&'static str; 4] = ["planar", "linear", "velocity", "force"];

    /// No function selected.
    pub fn is_empty(&self) -> bool {
        !(self.planar || self.linear || self.velocity || self.force)
    }

    /// The flag for a file name (`"planar"` …), if it is one.
    pub fn flag_mut(&mut self, name: &str) -> Option<&mut bool> {
        match name {
            "planar" => Some(&mut self.planar),
            "linear" => Some(&mut self.linear),
            "velocity" => Some(&mut self.velocity),
            "force" => Some(&mut self.force),
            _ => None,
        }
    }

    /// `planar+velocity`-style text (canonical order), empty when none.
    pub fn to_file_text(&self) -> String {
        let on = [self.planar, self.linear, self.velocity, self.force];
        Self::NAMES
            .iter()
            .zip(on)
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join("+")
    }

    /// The `hmctr_domain::assist_fn` bits.
    pub fn bits(&self) -> u8 {
        let mut b = 0;
        if self.force {
            b |= assist_fn::FORCE;
        }
        if self.planar {
            b |= assist_fn::PLANAR;
        }
        if self.linear {
            b |= assist_fn::LINEAR;
        }
        if self.velocity {
            b |= assist_fn::VELOCITY;
        }
        b
    }
}

/// The assist definition of a `teleop_assist` step, SI units (file: mm, N, N·m).
///
/// Optional fields are `None` when the file does not give them; the executive then uses
/// its defaults (the seed's scales are 0.1). Which fields a function needs is checked by
/// [`AssistDef::validate`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssistDef {
    /// Enabled functions (`function`).
    pub functions: AssistFunctions,
    /// Goal point GP (planar, linear) or task location (velocity), world frame, m (`gp`).
    pub goal_m: Option<[f64; 3]>,
    /// PP1 (planar) or LP1 (linear), world frame, m (`p1`).
    pub p1_m: Option<[f64; 3]>,
    /// PP2 (planar) or LP2 (linear), world frame, m (`p2`).
    pub p2_m: Option<[f64; 3]>,
    /// Velocity assist: distance from GP inside which speed is scaled, m (`safe`).
    pub safe_distance_m: Option<f64>,
    /// Scale of the constrained linear axes, (0, 1] (`linear_scale`).
    pub linear_scale: Option<f64>,
    /// Scale of the constrained rotations, (0, 1] (`angular_scale`).
    pub angular_scale: Option<f64>,
    /// Force assist reference wrench `[Fx Fy Fz Mx My Mz]` in the constraint frame,
    /// N and N·m (`wrench`).
    pub wrench: Option<[f64; 6]>,
    /// The axes force assist scales, `hmctr_domain::force_axis` bits (`force_axes fz+mx`);
    /// `None`: all six, as the seed (a zero reference then holds that force at zero).
    pub force_axes: Option<u8>,
}

/// Why an [`AssistDef`] is unusable; `key` is the file key to blame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AssistDefError {
    /// File key of the offending (or missing) value: `function`, `gp`, `p1`, …
    pub key: &'static str,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for AssistDefError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for AssistDefError {}

fn err(key: &'static str, message: impl Into<String>) -> AssistDefError {
    AssistDefError {
        key,
        message: message.into(),
    }
}

fn v3(p: [f64; 3]) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

impl AssistDef {
    /// Keys that are given but read by none of the enabled functions, in file order
    /// (a stray `wrench` usually means a forgotten `+force`). The parser and the checker
    /// warn about them.
    pub fn unused_keys(&self) -> Vec<&'static str> {
        let f = &self.functions;
        let constrained = f.planar || f.linear;
        [
            ("gp", constrained || f.velocity, self.goal_m.is_some()),
            ("p1", constrained, self.p1_m.is_some()),
            ("p2", constrained, self.p2_m.is_some()),
            ("safe", f.velocity, self.safe_distance_m.is_some()),
            ("linear_scale", constrained, self.linear_scale.is_some()),
            ("angular_scale", constrained, self.angular_scale.is_some()),
            ("wrench", f.force, self.wrench.is_some()),
            ("force_axes", f.force, self.force_axes.is_some()),
        ]
        .iter()
        .filter(|(_, used, given)| *given && !used)
        .map(|(key, _, _)| *key)
        .collect()
    }

    /// `safe and wrench are not used by function planar`, if any key is unused.
    pub fn unused_keys_message(&self) -> Option<String> {
        let unused = self.unused_keys();
        if unused.is_empty() {
            return None;
        }
        let verb = if unused.len() == 1 { "is" } else { "are" };
        Some(format!(
            "{} {verb} not used by function {}",
            unused.join(" and "),
            self.functions.to_file_text()
        ))
    }

    /// The `hmctr_domain::assist_fn` bits of the enabled functions.
    pub fn functions_bits(&self) -> u8 {
        self.functions.bits()
    }

    /// Checks that every enabled function has what it needs:
    ///
    /// * at least one function;
    /// * planar: `gp`, `p1`, `p2`, pairwise ≥ 1 mm apart and not collinear (p2 ≥ 1 mm
    ///   from the line gp–p1);
    /// * linear: `p1`, `p2` ≥ 1 mm apart (`gp` optional);
    /// * velocity: `gp` and `safe` > 0;
    /// * force: `wrench`;
    /// * every value finite, scales in (0, 1].
    ///
    /// Keys no enabled function reads are allowed (see [`AssistDef::unused_keys`]).
    pub fn validate(&self) -> Result<(), AssistDefError> {
        let f = &self.functions;
        if f.is_empty() {
            return Err(err("function", "no assist function selected"));
        }
        let points = [("gp", self.goal_m), ("p1", self.p1_m), ("p2", self.p2_m)];
        for (key, p) in points {
            if p.is_some_and(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(err(key, format!("{key} must be finite")));
            }
        }
        let scalars = [
            ("safe", self.safe_distance_m),
            ("linear_scale", self.linear_scale),
            ("angular_scale", self.angular_scale),
        ];
        for (key, v) in scalars {
            if v.is_some_and(|v| !v.is_finite()) {
                return Err(err(key, format!("{key} must be finite")));
            }
        }
        if self
            .wrench
            .is_some_and(|w| !w.iter().all(|v| v.is_finite()))
        {
            return Err(err("wrench", "wrench must be finite"));
        }
        if let Some(axes) = self.force_axes {
            if axes == 0 || axes & !hmctr_domain::force_axis::ALL != 0 {
                return Err(err(
                    "force_axes",
                    format!("force_axes {axes:#04x} names no axis fx … mz"),
                ));
            }
        }

        let need = |key: &'static str, given: bool, func: &str| {
            if given {
                Ok(())
            } else {
                Err(err(key, format!("function {func} needs {key}")))
            }
        };
        if f.planar {
            need("gp", self.goal_m.is_some(), "planar")?;
            need("p1", self.p1_m.is_some(), "planar")?;
            need("p2", self.p2_m.is_some(), "planar")?;
            let (gp, p1, p2) = (
                v3(self.goal_m.unwrap()),
                v3(self.p1_m.unwrap()),
                v3(self.p2_m.unwrap()),
            );
            if (p1 - gp).norm() < MIN_POINT_SEPARATION_M {
                return Err(err("p1", "planar: p1 coincides with gp"));
            }
            if (p2 - gp).norm() < MIN_POINT_SEPARATION_M
                || (p2 - p1).norm() < MIN_POINT_SEPARATION_M
            {
                return Err(err("p2", "planar: p2 coincides with gp or p1"));
            }
            // Distance of p2 from the line gp–p1.
            let axis = (p1 - gp).normalize();
            if (p2 - gp).cross(&axis).norm() < MIN_POINT_SEPARATION_M {
                return Err(err(
                    "p2",
                    "planar: gp, p1 and p2 are collinear, they define no plane",
                ));
            }
        }
        if f.linear {
            need("p1", self.p1_m.is_some(), "linear")?;
            need("p2", self.p2_m.is_some(), "linear")?;
            if (v3(self.p2_m.unwrap()) - v3(self.p1_m.unwrap())).norm() < MIN_POINT_SEPARATION_M {
                return Err(err("p2", "linear: p1 and p2 coincide, they define no line"));
            }
        }
        if f.velocity {
            need("gp", self.goal_m.is_some(), "velocity")?;
            need("safe", self.safe_distance_m.is_some(), "velocity")?;
            if self.safe_distance_m.unwrap() <= 0.0 {
                return Err(err("safe", "velocity: safe distance must be > 0"));
            }
        }
        if f.force {
            need("wrench", self.wrench.is_some(), "force")?;
        }
        for (key, v) in [
            ("linear_scale", self.linear_scale),
            ("angular_scale", self.angular_scale),
        ] {
            if v.is_some_and(|s| !(s > 0.0 && s <= 1.0)) {
                return Err(err(key, format!("{key} must be in (0, 1]")));
            }
        }
        Ok(())
    }
}
