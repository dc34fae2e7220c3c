//! The calibration procedure (seed 4.3): the LRF's pan and tilt offsets and the head's mount,
//! from what the range finder itself finds out about known surfaces of the mock-up.
//!
//! # The chicken-and-egg, and what this procedure does about it
//!
//! The seed's observation is "the spot was on this known point": an operator jogs the unit
//! until the red spot sits on a grid corner. An uncalibrated head aimed at a corner misses it
//! (the seed's −2.0° tilt offset is 9 cm at the panel), and the range finder cannot see
//! where its spot is. What it *can* tell by itself:
//!
//! 1. **The spot is on the panel's face.** Aimed (with the current geometry) at grid corners
//!    well inside the panel, every spot lands somewhere on the face; its range says how far
//!    the face is along that beam: a point-to-plane sighting.
//! 2. **The beam crosses the panel's edge.** Along a pan/tilt path from a point inside an
//!    edge to one outside, the reading steps from the panel to the wall 0.2 m behind. The
//!    step is found by bisection to one PTU step (0.6 mm at 2.6 m): where half the spot is
//!    off the panel, the beam's centre is on the edge. An edge sighting fixes the geometry
//!    across the edge, in the panel's plane: what the face cannot tell.
//! 3. **Spots on the room's planes** (floor, back wall) over a wide spread of pan and tilt.
//!    The panel spans only ±10° from the head: over so little the LRF offsets and the
//!    mount's rotation differ only to second order and cannot be told apart
//!    (`hmctr-head-frames`' test `the_panel_alone_cannot_separate_offsets_from_the_mount`);
//!    the room can, notably shots tilted up at the back wall.
//!
//! All three go to [`hmctr_head_frames::calibrate_sightings`] (Levenberg–Marquardt on the
//! LRF offsets and the mount's six parameters). Each pointing is first checked against the
//! scene with the current geometry: the beam, turned ±2.5° each way, must still meet the
//! intended surface (so a pre-calibration miss of a few degrees cannot land the spot on
//! something else), and the measured range must agree with the predicted one within 10 %.
//! After the fit, sightings more than 5 σ off are dropped once and the fit repeated.

use hmctr_head_frames::{
    calibrate_sightings, AimError, Calibration, CalibrationError, GridPanel, HeadGeometry, Sighting,
};
use hmctr_scene::{Scene, Shape};
use nalgebra::{Isometry3, Point3, Rotation3, Unit, UnitQuaternion, Vector3};

use crate::config::CalibrationConfig;
use crate::head::{HeadError, Pointing};
use crate::procedure::{find_edge, mean_range, EdgeError};

/// How far the current geometry may be off, rad: each pointing must still meet its surface
/// with the beam turned this much each way.
const MARGIN: f64 = 2.5 * std::f64::consts::PI / 180.0;
/// How far inside / outside an edge its search starts, m (beyond the pre-calibration miss).
const EDGE_BRACKET: f64 = 0.15;
/// A measured range may differ from the predicted one by this fraction (plus 5 cm).
const RANGE_AGREEMENT: f64 = 0.1;
/// Farthest and most oblique room spots used.
const MAX_ROOM_RANGE: f64 = 8.0;
const MAX_INCIDENCE: f64 = 70.0 * std::f64::consts::PI / 180.0;
/// Readings averaged per spot.
const READINGS: usize = 3;

/// Why the calibration's targets are not in the scene (names as in the config).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetsError {
    #[error("calibration panel {0:?} is not in the scene")]
    NoPanel(String),
    #[error("calibration panel {0:?} is not a panel")]
    NotAPanel(String),
    #[error("calibration plane {0:?} is not in the scene")]
    NoPlane(String),
    #[error("calibration plane {0:?} is not a plane")]
    NotAPlane(String),
}

/// Why one sighting was left out of the calibration. Ranges in m.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SightingError {
    /// The current geometry cannot aim at the point.
    #[error(transparent)]
    Aim(#[from] AimError),
    #[error(transparent)]
    Head(#[from] HeadError),
    /// The edge search found no crossing.
    #[error(transparent)]
    Edge(#[from] EdgeError),
    /// The beam, turned by the margin, could meet another surface.
    #[error("too near another surface")]
    NearAnotherSurface,
    #[error("no return")]
    NoReturn,
    #[error("the commanded beam misses the surface")]
    Misses,
    #[error("read {range:.3} m where {predicted:.3} m was expected: not on the surface")]
    NotOnSurface { range: f64, predicted: f64 },
    #[error("something stands in front of the panel near it")]
    BeforePanel,
    #[error("its inside point is too near another surface")]
    InsideNearAnotherSurface,
    /// The range steps by only `step` at the edge.
    #[error("the step at the edge is only {:.0} mm", step * 1e3)]
    SmallStep { step: f64 },
    #[error("its inside point read {range:.3} m where the panel was expected at {predicted:.3} m")]
    InsideOffPanel { range: f64, predicted: f64 },
}

/// The known surfaces calibration aims at, from the scene.
#[derive(Debug, Clone)]
pub struct Targets {
    scene: Scene,
    panel_surface: usize,
    panel: GridPanel,
    /// The room's planes: scene index, a point, the normal.
    planes: Vec<(usize, Point3<f64>, Unit<Vector3<f64>>)>,
}

impl Targets {
    /// The panel and planes named in `cfg`; refused if the scene lacks them or they are not
    /// a panel and planes.
    pub fn from_scene(scene: Scene, cfg: &CalibrationConfig) -> Result<Self, TargetsError> {
        let (panel_surface, surface) = scene
            .surface(&cfg.panel)
            .ok_or_else(|| TargetsError::NoPanel(cfg.panel.clone()))?;
        let Shape::Panel {
            center,
            right,
            up,
            half_width,
            half_height,
        } = surface.shape
        else {
            return Err(TargetsError::NotAPanel(cfg.panel.clone()));
        };
        let normal = right.cross(&up);
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[
            right.into_inner(),
            up.into_inner(),
            normal,
        ]));
        let origin = center - right.into_inner() * half_width - up.into_inner() * half_height;
        let cells = |half: f64, cell: f64| (2.0 * half / cell).round() as usize;
        let panel = GridPanel {
            pose: Isometry3::from_parts(origin.coords.into(), rotation),
            columns: cells(half_width, hmctr_head_frames::CELL_WIDTH),
            rows: cells(half_height, hmctr_head_frames::CELL_HEIGHT),
        };
        let mut planes = Vec::new();
        for name in &cfg.planes {
            let (i, s) = scene
                .surface(name)
                .ok_or_else(|| TargetsError::NoPlane(name.clone()))?;
            let Shape::Plane { point, normal } = s.shape else {
                return Err(TargetsError::NotAPlane(name.clone()));
            };
            planes.push((i, point, normal));
        }
        Ok(Self {
            scene,
            panel_surface,
            panel,
            planes,
        })
    }

    pub fn panel(&self) -> &GridPanel {
        &self.panel
    }

    /// The panel's plane as a point and a normal.
    fn panel_plane(&self) -> (Point3<f64>, Unit<Vector3<f64>>) {
        (
            self.panel.corner(0, 0),
            Unit::new_normalize(self.panel.normal()),
        )
    }

    /// The surface the beam at (pan, tilt) meets first, and how far along it.
    fn hit(&self, g: &HeadGeometry, pan: f64, tilt: f64) -> Option<(usize, f64, f64)> {
        let b = g.lrf_beam(pan, tilt);
        self.scene
            .ray_cast(&b.origin, &b.direction, f64::INFINITY)
            .map(|h| (h.surface, h.distance, -h.normal.dot(&b.direction)))
    }

    /// Whether the beam at (pan, tilt), turned by up to the margin, meets `surface` first.
    fn robustly_on(&self, g: &HeadGeometry, pan: f64, tilt: f64, surface: usize) -> bool {
        [-MARGIN, 0.0, MARGIN].iter().all(|dp| {
            [-MARGIN, 0.0, MARGIN].iter().all(|dt| {
                self.hit(g, pan + dp, tilt + dt)
                    .is_some_and(|h| h.0 == surface)
            })
        })
    }

    /// Whether nothing stands in front of the panel's plane along the beam at (pan, tilt)
    /// turned by up to the margin (the panel itself or what is behind it may be met).
    fn nothing_before_panel(&self, g: &HeadGeometry, pan: f64, tilt: f64) -> bool {
        let (p0, n) = self.panel_plane();
        [-MARGIN, 0.0, MARGIN].iter().all(|dp| {
            [-MARGIN, 0.0, MARGIN].iter().all(|dt| {
                let b = g.lrf_beam(pan + dp, tilt + dt);
                let plane = n.dot(&(p0 - b.origin)) / n.dot(&b.direction);
                match self.scene.ray_cast(&b.origin, &b.direction, f64::INFINITY) {
                    Some(h) => h.surface == self.panel_surface || h.distance > plane + 1e-6,
                    None => true,
                }
            })
        })
    }

    /// Range along the beam at (pan, tilt) to the panel's plane.
    fn panel_range(&self, g: &HeadGeometry, pan: f64, tilt: f64) -> f64 {
        let (p0, n) = self.panel_plane();
        let b = g.lrf_beam(pan, tilt);
        n.dot(&(p0 - b.origin)) / n.dot(&b.direction)
    }

    /// Range along the beam at (pan, tilt) to what is behind the panel's plane.
    fn behind_range(&self, g: &HeadGeometry, pan: f64, tilt: f64) -> Option<f64> {
        let b = g.lrf_beam(pan, tilt);
        let s = self.panel_range(g, pan, tilt);
        let start = b.at(s + 1e-4);
        self.scene
            .ray_cast(&start, &b.direction, f64::INFINITY)
            .map(|h| s + 1e-4 + h.distance)
    }
}

/// What a calibration run found.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub calibration: Calibration,
    /// Sightings used in the final fit: panel face, panel edges, room planes.
    pub panel_spots: usize,
    pub edges: usize,
    pub room_spots: usize,
    /// Pointings left out, and why (planned but unsafe, refused, dropped as outliers).
    pub skipped: Vec<String>,
}

impl Outcome {
    /// One line for the operator (it fits a reply's message).
    pub fn summary(&self, before: &HeadGeometry) -> String {
        let c = &self.calibration;
        let moved = (c.mount.translation.vector - before.mount.translation.vector).norm();
        let turned = c.mount.rotation.angle_to(&before.mount.rotation);
        let (sp, st, rms) = c.fit.map_or((f64::NAN, f64::NAN, f64::NAN), |f| {
            (f.std.lrf_pan_offset, f.std.lrf_tilt_offset, f.rms)
        });
        format!(
            "calibrated: LRF pan {:.3}±{:.3}°, tilt {:.3}±{:.3}°; mount moved {:.1} mm, {:.3}°; \
             rms {:.2} mm",
            c.lrf_pan_offset.to_degrees(),
            sp.to_degrees(),
            c.lrf_tilt_offset.to_degrees(),
            st.to_degrees(),
            moved * 1e3,
            turned.to_degrees(),
            rms * 1e3,
        )
    }

    /// What was used and what was left out, one item a line.
    pub fn details(&self) -> String {
        let mut out = format!(
            "sightings: {} on the panel's face, {} panel edges, {} on the room's planes\n",
            self.panel_spots, self.edges, self.room_spots
        );
        if !self.skipped.is_empty() {
            out += &format!("left out ({}):\n", self.skipped.len());
            for s in &self.skipped {
                out += &format!("  {s}\n");
            }
        }
        out
    }
}

/// Runs the procedure with the head's current geometry `current` as the starting point.
pub fn run(
    head: &mut impl Pointing,
    current: &HeadGeometry,
    targets: &Targets,
) -> Result<Outcome, CalibrationError> {
    let mut skipped = Vec::new();
    let mut sightings: Vec<(Sighting, &'static str)> = Vec::new();
    let g = current;
    let (p0, normal) = targets.panel_plane();
    let panel = targets.panel();

    // 1. The panel's face: corners at least 4 cells from every edge.
    for j in (5..=panel.rows.saturating_sub(5)).step_by(5) {
        for i in (4..=panel.columns.saturating_sub(4)).step_by(3) {
            let corner = panel.corner(i, j);
            let what = format!("panel corner ({i}, {j})");
            match plane_spot(head, g, targets, &corner, targets.panel_surface, p0, normal) {
                Ok(s) => sightings.push((s, "panel")),
                Err(e) => skipped.push(format!("{what}: {e}")),
            }
        }
    }

    // 2. The panel's four edges, three places each.
    let (x, y) = (
        panel.pose.rotation * Vector3::x(),
        panel.pose.rotation * Vector3::y(),
    );
    let mut edges = Vec::new();
    for k in [1, 2, 3] {
        let j = panel.rows * k / 4;
        let i = panel.columns * k / 4;
        // (point on the edge, direction along it, inward across it)
        edges.push((panel.corner(0, j), y, x, format!("left edge at row {j}")));
        edges.push((
            panel.corner(panel.columns, j),
            y,
            -x,
            format!("right edge at row {j}"),
        ));
        edges.push((
            panel.corner(i, 0),
            x,
            y,
            format!("bottom edge at column {i}"),
        ));
        edges.push((
            panel.corner(i, panel.rows),
            x,
            -y,
            format!("top edge at column {i}"),
        ));
    }
    for (point, along, inward, what) in edges {
        match edge(head, g, targets, point, along, inward) {
            Ok(s) => sightings.push((s, "edge")),
            Err(e) => skipped.push(format!("{what}: {e}")),
        }
    }

    // 3. The room: low shots (mostly the floor) swept one way, then shots tilted up at the
    // back wall swept back. The up shots are what tell the LRF pan offset from a mount turn
    // about the vertical (they differ by the cosine of the tilt).
    let mut plan: Vec<(f64, f64)> = Vec::new();
    for (k, pan) in (-4..=4).map(|k| f64::from(k) * 35.0).enumerate() {
        let mut tilts = vec![-55.0, -35.0, -20.0];
        if k % 2 == 1 {
            tilts.reverse();
        }
        plan.extend(tilts.into_iter().map(|t| (pan, t)));
    }
    for (k, pan) in (0..=11)
        .rev()
        .map(|k| f64::from(k) * 15.0 - 120.0)
        .enumerate()
    {
        let mut tilts = vec![10.0, 20.0, 30.0];
        if k % 2 == 1 {
            tilts.reverse();
        }
        plan.extend(tilts.into_iter().map(|t| (pan, t)));
    }
    for (pan, tilt) in plan {
        let (pan, tilt) = (f64::to_radians(pan), f64::to_radians(tilt));
        let Some((surface, range, cos)) = targets.hit(g, pan, tilt) else {
            continue;
        };
        let Some(&(_, point, n)) = targets.planes.iter().find(|p| p.0 == surface) else {
            continue;
        };
        if range > MAX_ROOM_RANGE || cos < MAX_INCIDENCE.cos() {
            continue;
        }
        let what = format!(
            "room spot at pan {:.0} deg, tilt {:.0} deg",
            pan.to_degrees(),
            tilt.to_degrees()
        );
        if !targets.robustly_on(g, pan, tilt, surface) {
            skipped.push(format!("{what}: {}", SightingError::NearAnotherSurface));
            continue;
        }
        match measure_plane(head, g, targets, pan, tilt, surface, point, n) {
            Ok(s) => sightings.push((s, "room")),
            Err(e) => skipped.push(format!("{what}: {e}")),
        }
    }

    let all: Vec<Sighting> = sightings.iter().map(|s| s.0).collect();
    let first = calibrate_sightings(&all, g)?;
    // One pass of outlier rejection: a spot that met something unplanned.
    let fitted = g.calibrated(&first);
    let rms = first.fit.map_or(0.0, |f| f.rms);
    let limit = (5.0 * rms).max(5e-3);
    let mut kept = Vec::new();
    for (s, kind) in sightings {
        let miss = residual(&fitted, &s);
        if miss > limit {
            skipped.push(format!(
                "{kind} sighting {:.1} mm off the fit (limit {:.1} mm): dropped",
                miss * 1e3,
                limit * 1e3
            ));
        } else {
            kept.push((s, kind));
        }
    }
    let all: Vec<Sighting> = kept.iter().map(|s| s.0).collect();
    let calibration = if all.len() == sightings_len(&first) {
        first
    } else {
        calibrate_sightings(&all, g)?
    };
    let count = |k: &str| kept.iter().filter(|s| s.1 == k).count();
    Ok(Outcome {
        calibration,
        panel_spots: count("panel"),
        edges: count("edge"),
        room_spots: count("room"),
        skipped,
    })
}

fn sightings_len(c: &Calibration) -> usize {
    c.fit.map_or(0, |f| f.observations)
}

/// How far off a sighting is under `g`: its distance from its plane, or the beam's miss
/// across its edge.
fn residual(g: &HeadGeometry, s: &Sighting) -> f64 {
    match *s {
        Sighting::Point(o) => (g.spot(o.pan, o.tilt, o.range) - o.target).norm(),
        Sighting::Plane {
            pan,
            tilt,
            range,
            point,
            normal,
        } => normal.dot(&(g.spot(pan, tilt, range) - point)).abs(),
        Sighting::Edge {
            pan,
            tilt,
            line_point,
            line_direction,
            normal,
        } => {
            let b = g.lrf_beam(pan, tilt);
            let s = normal.dot(&(line_point - b.origin)) / normal.dot(&b.direction);
            let across = normal.cross(&line_direction).normalize();
            across.dot(&(b.at(s) - line_point)).abs()
        }
    }
}

/// A spot aimed at `target` on `surface` (a plane through `p0` with `normal`).
fn plane_spot(
    head: &mut impl Pointing,
    g: &HeadGeometry,
    targets: &Targets,
    target: &Point3<f64>,
    surface: usize,
    p0: Point3<f64>,
    normal: Unit<Vector3<f64>>,
) -> Result<Sighting, SightingError> {
    let aim = g.aim_at(target)?;
    if !targets.robustly_on(g, aim.pan, aim.tilt, surface) {
        return Err(SightingError::NearAnotherSurface);
    }
    measure_plane(head, g, targets, aim.pan, aim.tilt, surface, p0, normal)
}

#[allow(clippy::too_many_arguments)]
fn measure_plane(
    head: &mut impl Pointing,
    g: &HeadGeometry,
    targets: &Targets,
    pan: f64,
    tilt: f64,
    surface: usize,
    point: Point3<f64>,
    normal: Unit<Vector3<f64>>,
) -> Result<Sighting, SightingError> {
    let (pan, tilt) = head.point(pan, tilt)?;
    let range = mean_range(head, READINGS)?.ok_or(SightingError::NoReturn)?;
    let predicted = targets
        .hit(g, pan, tilt)
        .filter(|h| h.0 == surface)
        .map(|h| h.1)
        .ok_or(SightingError::Misses)?;
    if (range - predicted).abs() > 0.05 + RANGE_AGREEMENT * predicted {
        return Err(SightingError::NotOnSurface { range, predicted });
    }
    Ok(Sighting::Plane {
        pan,
        tilt,
        range,
        point,
        normal,
    })
}

/// An edge of the panel through `point` along `along`; `inward` points across it into the
/// panel.
fn edge(
    head: &mut impl Pointing,
    g: &HeadGeometry,
    targets: &Targets,
    point: Point3<f64>,
    along: Vector3<f64>,
    inward: Vector3<f64>,
) -> Result<Sighting, SightingError> {
    let a = g.aim_at(&(point + inward * EDGE_BRACKET))?;
    let b = g.aim_at(&(point - inward * EDGE_BRACKET))?;
    for s in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let (pan, tilt) = (a.pan + s * (b.pan - a.pan), a.tilt + s * (b.tilt - a.tilt));
        if !targets.nothing_before_panel(g, pan, tilt) {
            return Err(SightingError::BeforePanel);
        }
    }
    if !targets.robustly_on(g, a.pan, a.tilt, targets.panel_surface) {
        return Err(SightingError::InsideNearAnotherSurface);
    }
    // The predicted ranges along the path (panel plane, what is behind), shifted by what the
    // ends measured: the threshold is halfway between the two surfaces all along.
    let angles = |s: f64| (a.pan + s * (b.pan - a.pan), a.tilt + s * (b.tilt - a.tilt));
    let near = |s: f64| {
        let (p, t) = angles(s);
        targets.panel_range(g, p, t)
    };
    let far = |s: f64| {
        let (p, t) = angles(s);
        targets.behind_range(g, p, t)
    };
    let on = |s: f64, r: Option<f64>, ends: (Option<f64>, Option<f64>)| {
        let (Some(r), Some(r_in)) = (r, ends.0) else {
            return false;
        };
        let near_s = near(s) + (r_in - near(0.0));
        match (ends.1, far(s), far(1.0)) {
            (None, _, _) => true,
            (Some(r_out), Some(f_s), Some(f_1)) => r < 0.5 * (near_s + f_s + (r_out - f_1)),
            (Some(r_out), _, _) => r < 0.5 * (near_s + r_out),
        }
    };
    let c = find_edge(head, (a.pan, a.tilt), (b.pan, b.tilt), on)?;
    if let (Some(r_in), Some(r_out)) = c.ends {
        if r_out - r_in < 0.05 {
            return Err(SightingError::SmallStep { step: r_out - r_in });
        }
    }
    let predicted = near(0.0);
    if let Some(r_in) = c.ends.0 {
        if (r_in - predicted).abs() > 0.05 + RANGE_AGREEMENT * predicted {
            return Err(SightingError::InsideOffPanel {
                range: r_in,
                predicted,
            });
        }
    }
    Ok(Sighting::Edge {
        pan: c.pan,
        tilt: c.tilt,
        line_point: point,
        line_direction: Unit::new_normalize(along),
        normal: targets.panel_plane().1,
    })
}
