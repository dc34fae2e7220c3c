//! The seed's system accuracy test (4.3.2, Table 4.3), repeated in the simulator: pipes are
//! modelled from two LRF spots on their ends through the calibrated geometry and
//! [`hmctr_parts::model_pipe`], and the modelled length is compared with the true one.
//!
//! The seed built 8 pipes "using the test grid panel as the wallpaper" about 0.6 m from the
//! head (lengths 100, 80, 100, 80, 400, 240, 400, 240 mm: 2 and 8 cells across, 2 and 6 cells
//! up) and 4 "with the manipulator workspace as the wallpaper" at 2.3 m (350, 360, 350,
//! 360 mm). [`seed_layout`] places real cylinders of catalogue outside diameters there,
//! square to the line of sight like the seed's pipes on their wallpaper: level across the
//! view or up it; the workspace ones hang over the table.
//!
//! # How an end is measured
//!
//! Aimed at a pipe's end, half the spot falls past it and the reading mixes the pipe with
//! what is behind (the AccuRange averages its spot; at 2.3 m the spot is an inch across).
//! So the operator's way is followed with the range finder's own evidence: the spot is
//! walked along the pipe's visible centre line from inside the end to beyond it, and the
//! end is where the reading steps from the pipe to the background ([`find_edge`]: half the
//! spot off the end, its centre on it). The range there is the pipe's, extrapolated along the
//! line from two readings inside. The operator's eye supplies only where to walk: the
//! pipe's true end, which the simulator's scene knows.

use hmctr_head_frames::{AimError, HeadGeometry};
use hmctr_parts::{
    model_pipe, Catalogue, ModelerConfig, NominalSize, PartKind, PlacementError, Schedule, Spot,
};
use hmctr_scene::{Scene, Shape, Surface, Texture};
use nalgebra::{Point3, Vector3};

use crate::head::{HeadError, Pointing};
use crate::procedure::{find_edge, mean_range, EdgeError};

/// Why the bench scene file could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneFileError {
    #[error(transparent)]
    Parse(#[from] toml::de::Error),
    #[error("the base scene has no [[surface]]")]
    NoSurfaces,
    #[error(transparent)]
    Write(#[from] toml::ser::Error),
}

/// Why a pipe could not be measured. Ranges in m.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasureError {
    /// The geometry cannot aim at a point of the walk.
    #[error(transparent)]
    Aim(#[from] AimError),
    #[error(transparent)]
    Head(#[from] HeadError),
    /// The walk off the end found no step.
    #[error(transparent)]
    Edge(#[from] EdgeError),
    #[error("no return from the pipe inside its end")]
    NoReturnInside,
    #[error("no return at the end")]
    NoReturnAtEnd,
    /// The reading steps by only `step` past the end.
    #[error(
        "the reading steps by only {:.0} mm past the end: too little behind it",
        step * 1e3
    )]
    SmallStep { step: f64 },
    /// The modeler refused the two spots.
    #[error(transparent)]
    Placement(#[from] PlacementError),
    #[error("the modeler gave no length")]
    NoLength,
}

/// Seed Table 4.3 as printed: (actual, modelled, absolute error, % error), mm and %.
///
/// The text under it says "the maximum absolute error is 10.3871mm", but its own sixth row
/// (240 mm modelled as 227.31 mm) is 12.69 mm off (and 5.288 % of 240 mm is 12.69 mm): the
/// text's maximum is the fifth row's. The goal (under 0.3 in = 7.6 mm at 1–3 m) does not
/// depend on which is right; the test below records the disagreement.
pub const SEED_TABLE_4_3: [(f64, f64, f64, f64); 12] = [
    (100.0, 104.129, 4.129, 4.129),
    (80.0, 73.7995, 6.205, 7.756),
    (100.0, 104.973, 4.973, 4.973),
    (80.0, 72.6606, 7.34, 9.175),
    (400.0, 389.613, 10.3871, 2.597),
    (240.0, 227.31, 12.69, 5.288),
    (400.0, 389.746, 10.254, 2.563),
    (240.0, 238.889, 1.111, 0.463),
    (350.0, 346.381, 3.619, 1.034),
    (360.0, 366.037, 6.037, 1.677),
    (350.0, 344.962, 5.038, 1.439),
    (360.0, 357.113, 2.887, 0.802),
];

/// Table 4.3's two groups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wallpaper {
    /// Near the head, the grid panel behind (0.6 m).
    GridPanel,
    /// The manipulator's workspace (2.3 m).
    Workspace,
}

impl Wallpaper {
    pub fn name(self) -> &'static str {
        match self {
            Wallpaper::GridPanel => "Grid panel",
            Wallpaper::Workspace => "Workspace",
        }
    }
}

/// One test pipe: its axis from `a` to `b` (end centres), world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TestPipe {
    pub wallpaper: Wallpaper,
    pub size: NominalSize,
    pub a: Point3<f64>,
    pub b: Point3<f64>,
}

impl TestPipe {
    pub fn length(&self) -> f64 {
        (self.b - self.a).norm()
    }

    pub fn radius(&self) -> f64 {
        Catalogue::dimensions(PartKind::Pipe, self.size, Schedule::Sch40).outer_diameter / 2.0
    }

    /// The pipe as a scene surface (a textured cylinder).
    pub fn surface(&self, index: usize) -> Surface {
        Surface {
            name: format!("test-pipe-{}", index + 1),
            shape: Shape::cylinder(self.a, self.b, self.radius()).expect("a valid test pipe"),
            texture: Texture::Uniform(0.5),
        }
    }
}

/// Which way a test pipe lies: square to the line of sight, as the seed's pipes on their
/// wallpaper did, so neither end face is seen (an end face toward the sensor would catch
/// the spot walked off the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lie {
    /// Level, across the view.
    Across,
    /// Up the view: square to it in the vertical plane through it.
    Up,
}

/// The seed's twelve pipes, placed for the head `nominal` (config/sensor-head.toml's mount):
/// (pan°, tilt°) of the pipe's centre, its distance from the LRF (m), length (mm), how it
/// lies, its size. The workspace ones hang over the mock-up's table (top at z = 0.8 m).
const LAYOUT: [(Wallpaper, f64, f64, f64, f64, Lie, NominalSize); 12] = [
    (
        Wallpaper::GridPanel,
        -35.0,
        -15.0,
        0.6,
        100.0,
        Lie::Across,
        NominalSize::Nps2,
    ),
    (
        Wallpaper::GridPanel,
        -10.0,
        -15.0,
        0.6,
        80.0,
        Lie::Up,
        NominalSize::Nps1,
    ),
    (
        Wallpaper::GridPanel,
        15.0,
        -15.0,
        0.6,
        100.0,
        Lie::Across,
        NominalSize::Nps3,
    ),
    (
        Wallpaper::GridPanel,
        40.0,
        -15.0,
        0.6,
        80.0,
        Lie::Up,
        NominalSize::Nps2,
    ),
    (
        Wallpaper::GridPanel,
        -20.0,
        -40.0,
        0.6,
        400.0,
        Lie::Across,
        NominalSize::Nps2,
    ),
    (
        Wallpaper::GridPanel,
        35.0,
        -40.0,
        0.6,
        240.0,
        Lie::Up,
        NominalSize::Nps3,
    ),
    (
        Wallpaper::GridPanel,
        0.0,
        -62.0,
        0.6,
        400.0,
        Lie::Across,
        NominalSize::Nps4,
    ),
    (
        Wallpaper::GridPanel,
        -55.0,
        -40.0,
        0.6,
        240.0,
        Lie::Up,
        NominalSize::Nps2_5,
    ),
    (
        Wallpaper::Workspace,
        -25.0,
        -20.0,
        2.3,
        350.0,
        Lie::Across,
        NominalSize::Nps2,
    ),
    (
        Wallpaper::Workspace,
        -13.0,
        -20.0,
        2.3,
        360.0,
        Lie::Up,
        NominalSize::Nps3,
    ),
    (
        Wallpaper::Workspace,
        -25.0,
        -27.0,
        2.3,
        350.0,
        Lie::Across,
        NominalSize::Nps4,
    ),
    (
        Wallpaper::Workspace,
        -5.0,
        -27.0,
        2.3,
        360.0,
        Lie::Up,
        NominalSize::Nps2_5,
    ),
];

/// The twelve pipes of Table 4.3.
pub fn seed_layout(nominal: &HeadGeometry) -> Vec<TestPipe> {
    LAYOUT
        .iter()
        .map(|&(wallpaper, pan, tilt, distance, length_mm, lie, size)| {
            let beam = nominal.lrf_beam(pan.to_radians(), tilt.to_radians());
            let centre = beam.at(distance);
            let across = Vector3::z().cross(&beam.direction).normalize();
            let axis = match lie {
                Lie::Across => across,
                Lie::Up => across.cross(&beam.direction),
            };
            let half = axis * (length_mm * 1e-3 / 2.0);
            TestPipe {
                wallpaper,
                size,
                a: centre - half,
                b: centre + half,
            }
        })
        .collect()
}

/// The bench scene: `base` without its own pipes (cylinders), with the test pipes added.
pub fn scene(base: &Scene, pipes: &[TestPipe]) -> Scene {
    let mut surfaces: Vec<Surface> = base
        .surfaces()
        .iter()
        .filter(|s| !matches!(s.shape, Shape::Cylinder { .. }))
        .cloned()
        .collect();
    surfaces.extend(pipes.iter().enumerate().map(|(i, p)| p.surface(i)));
    Scene::new(surfaces)
}

/// The bench scene as a scene file's text (for `hmctr-sim head`): the file `base_text`
/// without its cylinders, with the test pipes added (mm, as scene files are).
pub fn scene_file(base_text: &str, pipes: &[TestPipe]) -> Result<String, SceneFileError> {
    let mut table: toml::Table = toml::from_str(base_text)?;
    let surfaces = table
        .get_mut("surface")
        .and_then(|v| v.as_array_mut())
        .ok_or(SceneFileError::NoSurfaces)?;
    surfaces.retain(|s| s.get("shape").and_then(|v| v.as_str()) != Some("cylinder"));
    for (i, p) in pipes.iter().enumerate() {
        let mm = |q: &Point3<f64>| toml::Value::Array(q.iter().map(|v| (v * 1e3).into()).collect());
        let mut t = toml::Table::new();
        t.insert("name".into(), format!("test-pipe-{}", i + 1).into());
        t.insert("shape".into(), "cylinder".into());
        t.insert("from".into(), mm(&p.a));
        t.insert("to".into(), mm(&p.b));
        t.insert("diameter".into(), (2.0 * p.radius() * 1e3).into());
        let mut tex = toml::Table::new();
        tex.insert("kind".into(), "uniform".into());
        tex.insert("value".into(), 0.5.into());
        t.insert("texture".into(), tex.into());
        surfaces.push(t.into());
    }
    Ok(toml::to_string(&table)?)
}

/// The spot diameter the operator sees at distance `d` (seed Figure 40: almost an inch at
/// 2.3 m; the simulated AccuRange's 3 mm + 9.7 mrad).
pub fn spot_diameter(d: f64) -> f64 {
    0.003 + 9.7e-3 * d
}

/// Where the walk along a pipe's end starts and ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndWalk {
    /// On the pipe, two steps inside the end (for the range's slope).
    pub deep: Point3<f64>,
    /// On the pipe, one spot diameter (and a margin) inside the end.
    pub inside: Point3<f64>,
    /// Beyond the end by as much.
    pub outside: Point3<f64>,
}

/// The walk for the end `end` of `pipe` (the other end is `other`), seen from `sensor`: along
/// the visible centre line, the surface line nearest the sensor.
pub fn end_walk(
    pipe: &TestPipe,
    end: Point3<f64>,
    other: Point3<f64>,
    sensor: &Point3<f64>,
) -> EndWalk {
    let t = (end - other).normalize();
    let v = sensor - end;
    let n = (v - t * v.dot(&t)).normalize();
    let facing = end + n * pipe.radius();
    let step = spot_diameter(v.norm()) + 0.003;
    EndWalk {
        deep: facing - t * (2.0 * step),
        inside: facing - t * step,
        outside: facing + t * step,
    }
}

/// The modeler's spot on one end of `pipe`, found by walking the spot off it.
pub fn end_spot(
    head: &mut impl Pointing,
    g: &HeadGeometry,
    pipe: &TestPipe,
    end: Point3<f64>,
    other: Point3<f64>,
) -> Result<Spot, MeasureError> {
    let toward = g.aim_at(&end)?;
    let sensor = g.lrf_beam(toward.pan, toward.tilt).origin;
    let w = end_walk(pipe, end, other, &sensor);
    let aim = |p: &Point3<f64>| g.aim_at(p);
    let (deep, inside, outside) = (aim(&w.deep)?, aim(&w.inside)?, aim(&w.outside)?);
    head.point(deep.pan, deep.tilt)?;
    let r_deep = mean_range(head, 3)?.ok_or(MeasureError::NoReturnInside)?;
    // The pipe's range along the walk, from its two inside readings (filled in below).
    let r_inside = std::cell::Cell::new(f64::NAN);
    let slope =
        |r_in: f64| (r_in - r_deep) * ((w.outside - w.inside).norm() / (w.inside - w.deep).norm());
    let on = |s: f64, r: Option<f64>, ends: (Option<f64>, Option<f64>)| {
        let (Some(r), Some(r_in)) = (r, ends.0) else {
            return false;
        };
        r_inside.set(r_in);
        match ends.1 {
            None => true,
            Some(r_out) => r < 0.5 * (r_in + slope(r_in) * s + r_out),
        }
    };
    let c = find_edge(
        head,
        (inside.pan, inside.tilt),
        (outside.pan, outside.tilt),
        on,
    )?;
    let r_in = r_inside.get();
    if let (Some(a), Some(b)) = c.ends {
        if b - a < 3.0 * spot_diameter(a) {
            return Err(MeasureError::SmallStep { step: b - a });
        }
    }
    let range = r_in + slope(r_in) * c.s;
    let beam = g.lrf_beam(c.pan, c.tilt);
    Ok(Spot {
        point: beam.at(range),
        sensor: beam.origin,
    })
}

/// One row of Table 4.3.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub wallpaper: Wallpaper,
    pub size: NominalSize,
    /// Mean distance from the LRF to the two end spots, m.
    pub range: f64,
    pub actual: f64,
    /// `Err`: why the pipe could not be modelled.
    pub modelled: Result<f64, MeasureError>,
    /// For comparison: the length from spots aimed straight at the ends' facing points
    /// (half the spot past the end, the reading mixed), when measured.
    pub aimed: Option<Result<f64, MeasureError>>,
}

impl Row {
    /// |modelled − actual|, m.
    pub fn error(&self) -> Option<f64> {
        self.modelled.as_ref().ok().map(|m| (m - self.actual).abs())
    }
}

/// Models `pipe` from its two end spots with the geometry `g` (the calibrated one).
pub fn measure(head: &mut impl Pointing, g: &HeadGeometry, pipe: &TestPipe) -> Row {
    let sensor = g.lrf_beam(0.0, 0.0).origin;
    let range = ((pipe.a - sensor).norm() + (pipe.b - sensor).norm()) / 2.0;
    let modelled = (|| {
        let a = end_spot(head, g, pipe, pipe.a, pipe.b)?;
        let b = end_spot(head, g, pipe, pipe.b, pipe.a)?;
        let part = model_pipe(a, b, pipe.size, Schedule::Sch40, &ModelerConfig::default())?;
        part.length.ok_or(MeasureError::NoLength)
    })();
    Row {
        wallpaper: pipe.wallpaper,
        size: pipe.size,
        range,
        actual: pipe.length(),
        modelled,
        aimed: None,
    }
}

/// The length from spots aimed straight at the two ends' facing points (what an operator
/// does who puts the spot's centre on the end): half of each spot falls past the end.
pub fn measure_aimed(
    head: &mut impl Pointing,
    g: &HeadGeometry,
    pipe: &TestPipe,
) -> Result<f64, MeasureError> {
    let mut spots = Vec::new();
    for (end, other) in [(pipe.a, pipe.b), (pipe.b, pipe.a)] {
        let toward = g.aim_at(&end)?;
        let sensor = g.lrf_beam(toward.pan, toward.tilt).origin;
        let t = (end - other).normalize();
        let v = sensor - end;
        let facing = end + (v - t * v.dot(&t)).normalize() * pipe.radius();
        let aim = g.aim_at(&facing)?;
        let (pan, tilt) = head.point(aim.pan, aim.tilt)?;
        let range = mean_range(head, 3)?.ok_or(MeasureError::NoReturnAtEnd)?;
        let beam = g.lrf_beam(pan, tilt);
        spots.push(Spot {
            point: beam.at(range),
            sensor: beam.origin,
        });
    }
    let part = model_pipe(
        spots[0],
        spots[1],
        pipe.size,
        Schedule::Sch40,
        &ModelerConfig::default(),
    )?;
    part.length.ok_or(MeasureError::NoLength)
}

/// Table 4.3's columns, plus the size and distance (and, when measured, the length from
/// spots aimed straight at the ends), in markdown.
pub fn table(rows: &[Row]) -> String {
    let aimed = rows.iter().any(|r| r.aimed.is_some());
    let mut t = String::from(
        "| Wallpaper | Pipe | Distance (m) | Actual length (mm) | Modelled length (mm) | Absolute error (mm) | % error |",
    );
    t += if aimed {
        " Aimed at the ends: length (error) (mm) |\n|---|---|---|---|---|---|---|---|\n"
    } else {
        "\n|---|---|---|---|---|---|---|\n"
    };
    let mm = |m: f64| format!("{:.1}", m * 1e3);
    for r in rows {
        let (modelled, abs, pct) = match (&r.modelled, r.error()) {
            (Ok(m), Some(e)) => (mm(*m), mm(e), format!("{:.2}", 100.0 * e / r.actual)),
            (Err(why), _) => (format!("failed: {why}"), "–".into(), "–".into()),
            _ => unreachable!("an Ok row has an error"),
        };
        t += &format!(
            "| {} | NPS {} | {:.2} | {:.0} | {modelled} | {abs} | {pct} |",
            r.wallpaper.name(),
            r.size.inches(),
            r.range,
            r.actual * 1e3,
        );
        t += &match &r.aimed {
            _ if !aimed => "\n".to_string(),
            Some(Ok(l)) => format!(" {} ({}) |\n", mm(*l), mm((l - r.actual).abs())),
            Some(Err(why)) => format!(" failed: {why} |\n"),
            None => " – |\n".to_string(),
        };
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nominal() -> HeadGeometry {
        HeadGeometry::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/sensor-head.toml"
        ))
        .unwrap()
    }

    fn base() -> Scene {
        Scene::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/scene/mockup.toml"
        ))
        .unwrap()
    }

    #[test]
    fn the_seeds_table_is_consistent_but_its_text_misquotes_the_maximum() {
        for (actual, modelled, abs, pct) in SEED_TABLE_4_3 {
            assert!(
                ((actual - modelled).abs() - abs).abs() < 0.01,
                "{actual} {modelled}"
            );
            assert!(
                (100.0 * abs / actual - pct).abs() < 0.01,
                "{actual} {modelled}"
            );
        }
        let max = SEED_TABLE_4_3.iter().map(|r| r.2).fold(0.0, f64::max);
        assert_eq!(max, 12.69, "the table's worst");
        assert_ne!(max, 10.3871, "the text's \"maximum absolute error\"");
        // The text's maximum % error (9.175 %, 7.34 mm) is the table's.
        let worst_pct = SEED_TABLE_4_3.iter().map(|r| r.3).fold(0.0, f64::max);
        assert_eq!(worst_pct, 9.175);
    }

    #[test]
    fn the_scene_file_is_the_scene() {
        let pipes = seed_layout(&nominal());
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/scene/mockup.toml"
        ))
        .unwrap();
        let from_file = Scene::parse(&scene_file(&text, &pipes).unwrap(), "bench").unwrap();
        let built = scene(&base(), &pipes);
        assert_eq!(from_file.surfaces().len(), built.surfaces().len());
        for (a, b) in from_file.surfaces().iter().zip(built.surfaces()) {
            assert_eq!(a.name, b.name);
            if let (
                Shape::Cylinder {
                    a: a1,
                    b: b1,
                    radius: r1,
                },
                Shape::Cylinder {
                    a: a2,
                    b: b2,
                    radius: r2,
                },
            ) = (&a.shape, &b.shape)
            {
                assert!((a1 - a2).norm() < 1e-9 && (b1 - b2).norm() < 1e-9);
                assert!((r1 - r2).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn the_layout_is_the_seeds_and_every_end_can_be_walked() {
        let g = nominal();
        let pipes = seed_layout(&g);
        let lengths: Vec<f64> = pipes.iter().map(|p| (p.length() * 1e3).round()).collect();
        assert_eq!(
            lengths,
            [100.0, 80.0, 100.0, 80.0, 400.0, 240.0, 400.0, 240.0, 350.0, 360.0, 350.0, 360.0]
        );
        let scene = scene(&base(), &pipes);
        for (i, p) in pipes.iter().enumerate() {
            let name = format!("test-pipe-{}", i + 1);
            let (index, _) = scene.surface(&name).unwrap();
            for (end, other) in [(p.a, p.b), (p.b, p.a)] {
                let sensor = g.lrf_beam(0.0, 0.0).origin;
                let w = end_walk(p, end, other, &sensor);
                let first = |q: &Point3<f64>| {
                    let aim = g.aim_at(q).unwrap();
                    let b = g.lrf_beam(aim.pan, aim.tilt);
                    scene.ray_cast(&b.origin, &b.direction, 30.0)
                };
                for q in [w.deep, w.inside] {
                    let h = first(&q).unwrap();
                    assert_eq!(
                        h.surface, index,
                        "{name}: its walk starts on something else"
                    );
                    assert!((h.point - q).norm() < 2e-3, "{name}: {} vs {q}", h.point);
                }
                // Beyond the end: something farther, or nothing.
                if let Some(h) = first(&w.outside) {
                    assert_ne!(h.surface, index, "{name}");
                    assert!(
                        h.distance > (w.outside - sensor).norm() + 0.05,
                        "{name}: only {} m behind the end",
                        h.distance - (w.outside - sensor).norm()
                    );
                }
            }
            let d = (nalgebra::center(&p.a, &p.b) - g.lrf_beam(0.0, 0.0).origin).norm();
            match p.wallpaper {
                Wallpaper::GridPanel => assert!((d - 0.6).abs() < 0.05, "{name} at {d} m"),
                Wallpaper::Workspace => assert!(d > 2.0 && d < 2.5, "{name} at {d} m"),
            }
        }
    }
}
