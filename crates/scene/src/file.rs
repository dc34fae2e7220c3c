//! Scene files: TOML, lengths in millimetres, angles in degrees.
//!
//! ```toml
//! version = 1
//!
//! [[surface]]
//! name = "floor"
//! shape = "plane"            # plane | panel | cylinder | box | sphere | part
//! point = [0, 0, 0]          # plane: a point on it, and its outward normal
//! normal = [0, 0, 1]
//! texture = { kind = "checker", cell = 250, dark = 0.25, light = 0.55 }
//!
//! [[surface]]
//! name = "pipe-a"
//! shape = "cylinder"         # from, to, diameter
//! from = [1200, -300, 700]
//! to = [1200, 300, 700]
//! diameter = 60.3
//! texture = { kind = "noise", scale = 8, mean = 0.5, amplitude = 0.35, seed = 1 }
//!
//! [[surface]]
//! name = "tee-3in"
//! shape = "part"             # a catalogue part (hmctr_parts)
//! part = "tee"               # pipe | tee | elbow90 | elbow45 | flange
//! size = 3                   # nominal, inches: 1 | 2 | 2.5 | 3 | 4
//! schedule = 40              # 40 | 80
//! position = [1500, 300, 900]  # the part frame's origin
//! rpy = [0, 0, 90]           # the part frame's orientation
//! texture = { kind = "noise", scale = 6, mean = 0.5, amplitude = 0.35, seed = 3 }
//! ```
//!
//! A panel has `center`, `normal` (the side it faces), `up` and `size = [width, height]`;
//! a box `center`, `size = [x, y, z]` and optional `rpy` (degrees, R = Rz·Ry·Rx); a sphere
//! `center`, `diameter`. A part has `part`, `size`, `schedule`, `position`, optional `rpy`
//! (as a box's) and, for pipes only, `length`; its frame is `hmctr_parts::Form`'s, and it
//! becomes the surfaces `<name>/<piece>` (see [`crate::PlacedPart`]). Textures: `uniform`
//! (`value`), `checker` (`cell`, `dark`, `light`), `grid` (`cell = [w, h]`, `line`, `paper`,
//! `ink`), `noise` (`scale`, `mean`, `amplitude`, `seed`). Errors name the file, the line of
//! the surface and the field.

use std::path::Path;

use hmctr_parts::{CatalogueError, NominalSize, Part, PartError, PartKind, Schedule};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::shape::ShapeError;
use crate::{Scene, Shape, Surface, Texture};

const MM: f64 = 1e-3;

/// A scene file that cannot be used, and where: `file:line: problem` (`file: problem` when
/// the line is not known).
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {problem}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    pub file: String,
    /// 1-based line, when known.
    pub line: Option<usize>,
    pub problem: SceneProblem,
}

/// What is wrong with a scene file.
#[derive(Debug, thiserror::Error)]
pub enum SceneProblem {
    /// The file could not be read.
    #[error("{0}")]
    Read(std::io::Error),
    /// TOML syntax, a wrong type, an unknown or a missing key: the parser's message.
    #[error("{0}")]
    Toml(String),
    #[error("version {0} is not supported (this build reads 1)")]
    Version(u32),
    /// A `[[surface]]` that cannot be used.
    #[error("surface \"{name}\": {problem}")]
    Surface { name: String, problem: SurfaceError },
}

/// What is wrong with one `[[surface]]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurfaceError {
    /// The name (or, for a part, one of its surfaces' `<name>/<piece>`) is already used.
    #[error("the name is used twice")]
    NameTwice,
    #[error("unknown shape `{0}` (plane, panel, cylinder, box, sphere, part)")]
    UnknownShape(String),
    /// A field the shape does not use (almost always a typo'd shape).
    #[error("a {shape} has no `{field}`")]
    Unused {
        shape: &'static str,
        field: &'static str,
    },
    #[error("a {shape} needs `{field}`")]
    Missing {
        shape: &'static str,
        field: &'static str,
    },
    #[error("`size` of a {shape} has {expected} numbers, not {found}")]
    SizeCount {
        shape: &'static str,
        expected: usize,
        found: usize,
    },
    /// A part's `size` given as a list: it is one nominal size.
    #[error("`size` of a part is its nominal size in inches, one number, not a list")]
    NominalSize,
    /// A `part`, `size` or `schedule` the catalogue does not have: its message.
    #[error("`{field}`: {problem}")]
    Catalogue {
        field: &'static str,
        problem: CatalogueError,
    },
    /// A part that cannot be placed (`hmctr_parts`' message: position, orientation, length).
    #[error(transparent)]
    Part(PartError),
    /// The values given do not make the shape.
    #[error(transparent)]
    Shape(#[from] ShapeError),
    #[error("texture: {0}")]
    Texture(TextureError),
}

/// A texture field out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TextureError {
    #[error("`{field}` = {value} is not a reflectance in 0 … 1")]
    Reflectance { field: &'static str, value: f64 },
    #[error("`{field}` = {value} must be a positive length (mm)")]
    Length { field: &'static str, value: f64 },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    version: u32,
    #[serde(default)]
    surface: Vec<toml::Spanned<RawSurface>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSurface {
    name: String,
    shape: String,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    up: Option<[f64; 3]>,
    center: Option<[f64; 3]>,
    size: Option<RawSize>,
    from: Option<[f64; 3]>,
    to: Option<[f64; 3]>,
    diameter: Option<f64>,
    rpy: Option<[f64; 3]>,
    part: Option<String>,
    schedule: Option<u32>,
    position: Option<[f64; 3]>,
    length: Option<f64>,
    texture: Option<RawTexture>,
}

/// `size`: extents (mm) of a panel or box, the nominal size (inches) of a part.
#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "a number (a part's nominal size) or a list of numbers (extents, mm)"
)]
enum RawSize {
    Nominal(f64),
    Extents(Vec<f64>),
}

/// What a `[[surface]]` describes.
enum Described {
    Shape(Shape),
    Part(Part),
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum RawTexture {
    Uniform {
        value: f64,
    },
    Checker {
        cell: f64,
        dark: f64,
        light: f64,
    },
    Grid {
        cell: [f64; 2],
        line: f64,
        paper: f64,
        ink: f64,
    },
    Noise {
        scale: f64,
        mean: f64,
        amplitude: f64,
        seed: u32,
    },
}

pub(crate) fn load(path: &Path) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SceneError {
        file: file.clone(),
        line: None,
        problem: SceneProblem::Read(e),
    })?;
    parse(&text, &file)
}

pub(crate) fn parse(text: &str, file: &str) -> Result<Scene, SceneError> {
    let raw: RawScene = toml::from_str(text).map_err(|e| SceneError {
        file: file.into(),
        line: e.span().map(|s| line_of(text, s.start)),
        problem: SceneProblem::Toml(e.message().to_string()),
    })?;
    if raw.version != 1 {
        return Err(SceneError {
            file: file.into(),
            line: None,
            problem: SceneProblem::Version(raw.version),
        });
    }
    let mut scene = Scene::default();
    for spanned in &raw.surface {
        let line = line_of(text, spanned.span().start);
        let s = spanned.get_ref();
        let fail = |problem: SurfaceError| SceneError {
            file: file.into(),
            line: Some(line),
            problem: SceneProblem::Surface {
                name: s.name.clone(),
                problem,
            },
        };
        if scene.name_taken(&s.name) {
            return Err(fail(SurfaceError::NameTwice));
        }
        let described = describe(s).map_err(fail)?;
        let texture = match &s.texture {
            None => Texture::Uniform(0.5),
            Some(t) => texture(t).map_err(|e| fail(SurfaceError::Texture(e)))?,
        };
        match described {
            Described::Shape(shape) => {
                scene.push(Surface {
                    name: s.name.clone(),
                    shape,
                    texture,
                });
            }
            Described::Part(part) => {
                scene.place(&s.name, part, texture).map_err(fail)?;
            }
        }
    }
    Ok(scene)
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

fn need<T: Copy>(
    v: Option<T>,
    field: &'static str,
    shape: &'static str,
) -> Result<T, SurfaceError> {
    v.ok_or(SurfaceError::Missing { shape, field })
}

fn mm(p: [f64; 3]) -> Point3<f64> {
    Point3::new(p[0] * MM, p[1] * MM, p[2] * MM)
}

/// R = Rz(rpy₀)·Ry(rpy₁)·Rx(rpy₂), degrees: the seed's convention (kinematics::Rpy).
fn rotation(rpy: Option<[f64; 3]>) -> UnitQuaternion<f64> {
    let rpy = rpy.unwrap_or([0.0; 3]).map(f64::to_radians);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rpy[0])
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rpy[1])
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rpy[2])
}

fn describe(s: &RawSurface) -> Result<Described, SurfaceError> {
    // Fields a shape does not use are refused: they are almost always a typo'd shape.
    let (kind, used): (&'static str, &[&'static str]) = match s.shape.as_str() {
        "plane" => ("plane", &["point", "normal"]),
        "panel" => ("panel", &["center", "normal", "up", "size"]),
        "cylinder" => ("cylinder", &["from", "to", "diameter"]),
        "box" => ("box", &["center", "size", "rpy"]),
        "sphere" => ("sphere", &["center", "diameter"]),
        "part" => (
            "part",
            &["part", "size", "schedule", "position", "rpy", "length"],
        ),
        other => return Err(SurfaceError::UnknownShape(other.into())),
    };
    let present = [
        ("point", s.point.is_some()),
        ("normal", s.normal.is_some()),
        ("up", s.up.is_some()),
        ("center", s.center.is_some()),
        ("size", s.size.is_some()),
        ("from", s.from.is_some()),
        ("to", s.to.is_some()),
        ("diameter", s.diameter.is_some()),
        ("rpy", s.rpy.is_some()),
        ("part", s.part.is_some()),
        ("schedule", s.schedule.is_some()),
        ("position", s.position.is_some()),
        ("length", s.length.is_some()),
    ];
    if let Some((field, _)) = present.iter().find(|(f, p)| *p && !used.contains(f)) {
        return Err(SurfaceError::Unused { shape: kind, field });
    }
    if kind == "part" {
        part(s).map(Described::Part)
    } else {
        shape(kind, s).map(Described::Shape)
    }
}

/// A catalogue part: the catalogue names kind, size and schedule; [`Part::check`] the rest.
fn part(s: &RawSurface) -> Result<Part, SurfaceError> {
    const KIND: &str = "part";
    let catalogue = |field: &'static str| move |problem| SurfaceError::Catalogue { field, problem };
    let kind =
        PartKind::parse(need(s.part.as_deref(), "part", KIND)?).map_err(catalogue("part"))?;
    let size = match &s.size {
        None => Err(SurfaceError::Missing {
            shape: KIND,
            field: "size",
        }),
        Some(RawSize::Nominal(inches)) => {
            NominalSize::from_inches(*inches).map_err(catalogue("size"))
        }
        Some(RawSize::Extents(_)) => Err(SurfaceError::NominalSize),
    }?;
    let schedule = Schedule::from_number(need(s.schedule, "schedule", KIND)?)
        .map_err(catalogue("schedule"))?;
    let part = Part {
        kind,
        size,
        schedule,
        position: mm(need(s.position, "position", KIND)?),
        orientation: rotation(s.rpy),
        length: s.length.map(|l| l * MM),
    };
    part.check().map_err(SurfaceError::Part)?;
    Ok(part)
}

fn shape(kind: &'static str, s: &RawSurface) -> Result<Shape, SurfaceError> {
    let size = |n: usize| -> Result<Vec<f64>, SurfaceError> {
        let v = match &s.size {
            None => {
                return Err(SurfaceError::Missing {
                    shape: kind,
                    field: "size",
                })
            }
            Some(RawSize::Nominal(x)) => vec![*x],
            Some(RawSize::Extents(v)) => v.clone(),
        };
        if v.len() != n {
            return Err(SurfaceError::SizeCount {
                shape: kind,
                expected: n,
                found: v.len(),
            });
        }
        Ok(v.into_iter().map(|x| x * MM).collect())
    };
    let built = match kind {
        "plane" => Shape::plane(
            mm(need(s.point, "point", kind)?),
            need(s.normal, "normal", kind)?.into(),
        ),
        "panel" => {
            let wh = size(2)?;
            Shape::panel(
                mm(need(s.center, "center", kind)?),
                need(s.normal, "normal", kind)?.into(),
                need(s.up, "up", kind)?.into(),
                wh[0],
                wh[1],
            )
        }
        "cylinder" => Shape::cylinder(
            mm(need(s.from, "from", kind)?),
            mm(need(s.to, "to", kind)?),
            need(s.diameter, "diameter", kind)? * MM / 2.0,
        ),
        "box" => {
            let xyz = size(3)?;
            Shape::cuboid(
                mm(need(s.center, "center", kind)?),
                rotation(s.rpy),
                Vector3::new(xyz[0], xyz[1], xyz[2]),
            )
        }
        _ => Shape::sphere(
            mm(need(s.center, "center", kind)?),
            need(s.diameter, "diameter", kind)? * MM / 2.0,
        ),
    };
    Ok(built?)
}

fn texture(t: &RawTexture) -> Result<Texture, TextureError> {
    let unit = |field: &'static str, value: f64| {
        if (0.0..=1.0).contains(&value) {
            Ok(value)
        } else {
            Err(TextureError::Reflectance { field, value })
        }
    };
    let positive = |field: &'static str, value: f64| {
        if value > 0.0 && value.is_finite() {
            Ok(value * MM)
        } else {
            Err(TextureError::Length { field, value })
        }
    };
    Ok(match *t {
        RawTexture::Uniform { value } => Texture::Uniform(unit("value", value)?),
        RawTexture::Checker { cell, dark, light } => Texture::Checker {
            cell: positive("cell", cell)?,
            dark: unit("dark", dark)?,
            light: unit("light", light)?,
        },
        RawTexture::Grid {
            cell,
            line,
            paper,
            ink,
        } => Texture::Grid {
            cell: [positive("cell", cell[0])?, positive("cell", cell[1])?],
            line: positive("line", line)?,
            paper: unit("paper", paper)?,
            ink: unit("ink", ink)?,
        },
        RawTexture::Noise {
            scale,
            mean,
            amplitude,
            seed,
        } => Texture::Noise {
            scale: positive("scale", scale)?,
            mean: unit("mean", mean)?,
            amplitude: unit("amplitude", amplitude)?,
            seed,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
version = 1

[[surface]]
name = "floor"
shape = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
texture = { kind = "checker", cell = 250, dark = 0.25, light = 0.55 }

[[surface]]
name = "pipe"
shape = "cylinder"
from = [1000, -300, 700]
to = [1000, 300, 700]
diameter = 60.3
"#;

    #[test]
    fn reads_millimetres_into_metres() {
        let scene = parse(GOOD, "good.toml").unwrap();
        let (_, pipe) = scene.surface("pipe").unwrap();
        match &pipe.shape {
            Shape::Cylinder { a, radius, .. } => {
                assert!((a.x - 1.0).abs() < 1e-12);
                assert!((radius - 0.03015).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let bad = GOOD.replace("diameter = 60.3", "diameter = -1");
        let e = parse(&bad, "bad.toml").unwrap_err();
        assert_eq!(e.line, Some(11), "{e}");
        assert!(
            e.to_string().starts_with("bad.toml:11: surface \"pipe\""),
            "{e}"
        );
        assert!(
            matches!(
                &e.problem,
                SceneProblem::Surface { name, problem: SurfaceError::Shape(ShapeError::Radius(r)) }
                    if name == "pipe" && *r < 0.0
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "bad.toml:11: surface \"pipe\": radius -0.0005 must be positive"
        );

        let e = parse(&GOOD.replace("to = [", "too = ["), "bad.toml").unwrap_err();
        assert!(e.problem.to_string().contains("too"), "{e}");

        let e = parse(
            &GOOD.replace("shape = \"cylinder\"", "shape = \"cylindre\""),
            "b",
        )
        .unwrap_err();
        assert!(
            e.problem.to_string().contains("unknown shape `cylindre`"),
            "{e}"
        );

        let e = parse(
            &GOOD.replace("normal = [0, 0, 1]", "normal = [0, 0, 0]"),
            "b",
        )
        .unwrap_err();
        assert!(
            e.problem.to_string().contains("normal has zero length") && e.line == Some(4),
            "{e}"
        );

        let e = parse(&GOOD.replace("dark = 0.25", "dark = 2.5"), "b").unwrap_err();
        assert!(e.problem.to_string().contains("texture: `dark`"), "{e}");

        let e = parse(&GOOD.replace("\"pipe\"", "\"floor\""), "b").unwrap_err();
        assert!(e.problem.to_string().contains("twice"), "{e}");

        let e = parse("version = 2", "b").unwrap_err();
        assert!(e.problem.to_string().contains("version 2"), "{e}");
    }

    const FITTINGS: &str = include_str!("../tests/fittings.toml");

    /// The problem and line of parsing the fittings scene with `from` replaced by `to`.
    fn fittings_error(from: &str, to: &str) -> SceneError {
        assert!(FITTINGS.contains(from), "{from}");
        parse(&FITTINGS.replacen(from, to, 1), "fittings.toml").unwrap_err()
    }

    #[test]
    fn part_errors_name_file_line_and_field() {
        // The tee's [[surface]] is on line 13.
        let e = fittings_error("part = \"tee\"", "part = \"valve\"");
        assert_eq!(e.line, Some(13), "{e}");
        assert_eq!(
            e.to_string(),
            "fittings.toml:13: surface \"tee-3in\": `part`: unknown part kind \"valve\", the \
             library has pipe, tee, elbow90, elbow45, flange"
        );
        let e = fittings_error("size = 3\n", "size = 1.5\n");
        assert!(
            matches!(&e.problem, SceneProblem::Surface { problem: SurfaceError::Catalogue {
                field: "size", problem: CatalogueError::UnknownSize(s) }, .. } if *s == 1.5),
            "{e:?}"
        );
        assert!(e.to_string().contains("`size`: no 1.5 in parts"), "{e}");
        let e = fittings_error("schedule = 40", "schedule = 160");
        assert!(e.to_string().contains("`schedule`: no schedule 160"), "{e}");
        let e = fittings_error("size = 3\n", "size = [3]\n");
        assert!(matches!(
            e.problem,
            SceneProblem::Surface {
                problem: SurfaceError::NominalSize,
                ..
            }
        ));
        // Fields the parts library checks: its message.
        let e = fittings_error("rpy = [0, 0, 90]", "rpy = [0, 0, 90]\nlength = 300");
        assert_eq!(
            e.to_string(),
            "fittings.toml:13: surface \"tee-3in\": a tee has the catalogue's size, it takes \
             no length"
        );
        let e = fittings_error("length = 400\n", "");
        assert!(e.to_string().ends_with("a pipe needs a length"), "{e}");
        let e = fittings_error("length = 400", "length = -5");
        assert!(
            e.to_string().contains("pipe length -5 mm is not positive"),
            "{e}"
        );
        let e = fittings_error("position = [1500, 300, 900]", "position = [1500, nan, 900]");
        assert!(
            e.to_string().contains("position is not a finite number"),
            "{e}"
        );
        let e = fittings_error("rpy = [0, 0, 90]", "rpy = [0, inf, 90]");
        assert!(
            e.to_string().contains("orientation is not a finite number"),
            "{e}"
        );
        let e = fittings_error("position = [1500, 300, 900]\n", "");
        assert!(e.to_string().ends_with("a part needs `position`"), "{e}");
        // Fields of other shapes, and part fields on other shapes.
        let e = fittings_error(
            "schedule = 40\nposition = [1500, 300",
            "schedule = 40\ncenter = [0, 0, 0]\nposition = [1500, 300",
        );
        assert!(e.to_string().ends_with("a part has no `center`"), "{e}");
        let e = fittings_error("normal = [0, 0, 1]", "normal = [0, 0, 1]\nschedule = 40");
        assert!(e.to_string().ends_with("a plane has no `schedule`"), "{e}");
        let box_of_size_3 = GOOD.to_string()
            + "[[surface]]\nname = \"crate\"\nshape = \"box\"\ncenter = [0, 0, 0]\nsize = 3\n";
        let e = parse(&box_of_size_3, "b").unwrap_err();
        assert!(
            e.to_string()
                .ends_with("`size` of a box has 3 numbers, not 1"),
            "{e}"
        );
        // Names: a part's own, and its surfaces' `<name>/<piece>`.
        let e = fittings_error("name = \"pipe-2in\"", "name = \"tee-3in\"");
        assert!(
            e.to_string()
                .contains("surface \"tee-3in\": the name is used twice"),
            "{e}"
        );
        let e = fittings_error("name = \"floor\"", "name = \"tee-3in/run\"");
        assert_eq!(e.line, Some(13), "{e}");
        assert!(matches!(
            e.problem,
            SceneProblem::Surface {
                problem: SurfaceError::NameTwice,
                ..
            }
        ));
        let later = FITTINGS.to_string()
            + "[[surface]]\nname = \"flange-3in\"\nshape = \"sphere\"\ncenter = [0, 0, 0]\ndiameter = 5\n";
        assert!(parse(&later, "b")
            .unwrap_err()
            .to_string()
            .contains("used twice"));
    }

    proptest::proptest! {
        /// Whatever the values of a part's fields, parsing returns a scene or an error, and a
        /// scene that loads can be ray cast and touched.
        #[test]
        fn no_part_field_value_panics(
            kind in proptest::sample::select(vec!["pipe", "tee", "elbow90", "elbow45", "flange", "valve", ""]),
            size in proptest::sample::select(vec!["1", "2", "2.5", "3", "4", "1.5", "-1", "nan", "inf", "[1, 2]", "\"3\""]),
            schedule in proptest::sample::select(vec!["40", "80", "0", "-40", "4e1"]),
            position in proptest::array::uniform3(proptest::sample::select(vec!["0", "-1e300", "1e300", "nan", "-inf", "1500.5"])),
            rpy in proptest::array::uniform3(proptest::sample::select(vec!["0", "90", "-720.25", "nan", "inf", "1e308"])),
            length in proptest::sample::select(vec!["", "length = 400", "length = 0", "length = -1", "length = nan", "length = 1e-9", "length = 1e300"]),
        ) {
            let text = format!(
                "version = 1\n[[surface]]\nname = \"p\"\nshape = \"part\"\npart = \"{kind}\"\n\
                 size = {size}\nschedule = {schedule}\nposition = [{}]\nrpy = [{}]\n{length}\n",
                position.join(", "),
                rpy.join(", "),
            );
            if let Ok(scene) = parse(&text, "p.toml") {
                let o = Point3::new(0.0, 0.0, 0.0);
                for d in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()] {
                    if let Some(hit) = scene.ray_cast(&o, &d, f64::INFINITY) {
                        scene.brightness(&hit);
                    }
                }
                scene.contact(&o, 0.1);
            }
        }
    }

    #[test]
    fn the_shipped_scene_loads() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/scene/mockup.toml"
        );
        let scene = Scene::load(path).unwrap();
        assert!(scene.surface("grid-panel").is_some());
    }
}
