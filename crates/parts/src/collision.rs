//! Whether two parts occupy the same space: the master part list refuses a part that does
//! (an autoscan result accepted twice, a recognised part where one was already modelled).
//!
//! A part is a solid swept along its centre line with the outer radius the model draws: a
//! pipe's or a flange's axis, a tee's run and branch, an elbow's arc (as 16 chords, within
//! 0.2 % of the bend radius). Piping joins end to end — a pipe in a tee's end touches it all
//! around — so a joint is no collision, nor are parts lying side by side. Two parts collide
//! when a point of one's centre line, away from its open ends, lies within the other's solid
//! grown by half its own radius: they overlap by at least half a radius. A slip-on flange is
//! bored for its pipe: a part that fits the bore passes through it freely.

use nalgebra::Point3;

use crate::catalogue::Form;
use crate::part::Part;

/// Chords of an elbow's arc.
const ARC_CHORDS: usize = 16;
/// Centre-line samples per radius of the part sampled.
const SAMPLES_PER_RADIUS: f64 = 2.0;

/// A swept solid: `radius` around a polyline; beyond its first and last points it ends
/// (a flat end face), between them it is continuous. The parts' space, for the list's
/// collision test and for the planner's clearance of the arm and its tool.
#[derive(Debug, Clone, PartialEq)]
pub struct Solid {
    /// The centre line, world frame, m.
    pub line: Vec<Point3<f64>>,
    /// Outer radius, m.
    pub radius: f64,
    /// Radius of a bore along the line (a flange's), 0 for none.
    pub bore: f64,
}

/// The shortest distance between segments `a0–a1` and `b0–b1`, m (either may be a point).
pub fn segment_distance(
    a0: &Point3<f64>,
    a1: &Point3<f64>,
    b0: &Point3<f64>,
    b1: &Point3<f64>,
) -> f64 {
    let (u, v, w) = (a1 - a0, b1 - b0, a0 - b0);
    let (a, b, c, d, e) = (u.dot(&u), u.dot(&v), v.dot(&v), u.dot(&w), v.dot(&w));
    let tiny = 1e-18;
    // The closest points a0 + s·u and b0 + t·v; clamp s, recompute t, clamp t, recompute s.
    let (s, t) = if a <= tiny && c <= tiny {
        (0.0, 0.0)
    } else if a <= tiny {
        (0.0, (e / c).clamp(0.0, 1.0))
    } else if c <= tiny {
        ((-d / a).clamp(0.0, 1.0), 0.0)
    } else {
        let denom = a * c - b * b;
        let mut s = if denom > tiny * a * c {
            ((b * e - c * d) / denom).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let mut t = (b * s + e) / c;
        if t < 0.0 {
            t = 0.0;
            s = (-d / a).clamp(0.0, 1.0);
        } else if t > 1.0 {
            t = 1.0;
            s = ((b - d) / a).clamp(0.0, 1.0);
        }
        (s, t)
    };
    ((a0 + u * s) - (b0 + v * t)).norm()
}

impl Solid {
    /// How far a capsule (`radius` around the segment `a–b`) is from this solid's surface,
    /// m; negative when they overlap. The solid's ends are taken as rounded (a capsule's),
    /// which errs toward a collision by at most its radius beyond a flat end face; a bore is
    /// ignored (nothing but a pipe passes through a flange).
    pub fn clearance(&self, a: &Point3<f64>, b: &Point3<f64>, radius: f64) -> f64 {
        let d = match self.line.as_slice() {
            [p] => segment_distance(p, p, a, b),
            line => line
                .windows(2)
                .map(|w| segment_distance(&w[0], &w[1], a, b))
                .fold(f64::INFINITY, f64::min),
        };
        d - self.radius - radius
    }

    /// Whether the centre-line point `p` of a part of radius `probe` overlaps this solid:
    /// within `radius + probe / 2` of the polyline and not past its ends, and, for a part
    /// that fits the bore, outside it.
    fn overlaps(&self, p: &Point3<f64>, probe: f64) -> bool {
        let last = self.line.len().saturating_sub(2);
        self.line.windows(2).enumerate().any(|(i, w)| {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 {
                (p - a).dot(&ab) / len2
            } else {
                0.0
            };
            // Past the solid's own ends: outside. Past an inner joint: the next chord's.
            if (i == 0 && t < 0.0) || (i == last && t > 1.0) {
                return false;
            }
            let closest = a + ab * t.clamp(0.0, 1.0);
            let d = (p - closest).norm();
            let in_bore = probe <= self.bore * (1.0 + 1e-9) && d < self.bore;
            d < self.radius + probe / 2.0 && !in_bore
        })
    }
}

impl Part {
    /// The part's solids, world frame: the space it occupies.
    pub fn solids(&self) -> Vec<Solid> {
        let d = self.dimensions();
        let radius = d.outer_diameter / 2.0;
        let pose = self.pose();
        let at = |x: f64, y: f64, z: f64| pose * Point3::new(x, y, z);
        let lines = match d.form {
            Form::Pipe => vec![vec![
                at(0.0, 0.0, 0.0),
                at(0.0, 0.0, self.length.unwrap_or(0.0)),
            ]],
            Form::Flange { thickness } => vec![vec![at(0.0, 0.0, 0.0), at(0.0, 0.0, thickness)]],
            Form::Tee {
                center_to_end: a, ..
            } => vec![
                vec![at(0.0, 0.0, 0.0), at(0.0, 0.0, 2.0 * a)],
                vec![at(0.0, 0.0, a), at(a, 0.0, a)],
            ],
            Form::Elbow {
                angle,
                bend_radius: r,
                ..
            } => vec![(0..=ARC_CHORDS)
                .map(|k| {
                    let phi = angle * k as f64 / ARC_CHORDS as f64;
                    at(0.0, r * phi.sin(), r * (1.0 - phi.cos()))
                })
                .collect()],
        };
        let bore = match d.form {
            Form::Flange { .. } => d.pipe_outer_diameter / 2.0,
            _ => 0.0,
        };
        lines
            .into_iter()
            .map(|line| Solid { line, radius, bore })
            .collect()
    }

    /// Points of the centre line farther than the part's radius from its open ends (a part
    /// shorter than its diameter, a flange: the middle of its axis), and the radius.
    fn inner_centre_line(&self) -> (Vec<Point3<f64>>, f64) {
        let ends = self.ends();
        let sweeps = self.solids();
        let radius = sweeps.first().map_or(0.0, |s| s.radius);
        let step = radius / SAMPLES_PER_RADIUS;
        let mut points = Vec::new();
        for s in &sweeps {
            for w in s.line.windows(2) {
                let n = ((w[1] - w[0]).norm() / step).ceil().max(1.0) as usize;
                points.extend((0..=n).map(|k| w[0] + (w[1] - w[0]) * (k as f64 / n as f64)));
            }
        }
        let middle = sweeps
            .first()
            .map(|s| s.line[0] + (s.line[s.line.len() - 1] - s.line[0]) / 2.0);
        points.retain(|p| ends.iter().all(|(e, _)| (p - e).norm() > radius));
        if points.is_empty() {
            points.extend(middle);
        }
        (points, radius)
    }

    /// Whether this part and `other` occupy the same space (see the module notes); joined
    /// end to end, they do not.
    pub fn collides_with(&self, other: &Part) -> bool {
        let overlap = |(points, probe): (Vec<Point3<f64>>, f64), part: &Part| {
            let solids = part.solids();
            points
                .iter()
                .any(|p| solids.iter().any(|s| s.overlaps(p, probe)))
        };
        // A flange's own axis lies inside any part through its bore: only that part's centre
        // line says whether the two clash.
        let through_bore = |flange: &Part, through: &Part| {
            let bore = flange.solids().first().map_or(0.0, |s| s.bore);
            through.dimensions().outer_diameter / 2.0 <= bore * (1.0 + 1e-9)
        };
        (!through_bore(self, other) && overlap(self.inner_centre_line(), other))
            || (!through_bore(other, self) && overlap(other.inner_centre_line(), self))
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{UnitQuaternion, Vector3};

    use crate::catalogue::{Catalogue, NominalSize, PartKind, Schedule};
    use crate::part::Part;

    use super::*;

    fn pipe(at: [f64; 3], axis: Vector3<f64>, length: f64) -> Part {
        let q = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        Part::pipe(NominalSize::Nps3, Schedule::Sch40, at.into(), q, length).unwrap()
    }

    fn fitting(kind: PartKind, at: [f64; 3]) -> Part {
        Part::fitting(
            kind,
            NominalSize::Nps3,
            Schedule::Sch40,
            at.into(),
            UnitQuaternion::identity(),
        )
        .unwrap()
    }

    #[test]
    fn the_same_part_twice_collides_and_a_moved_copy_does_not() {
        for kind in PartKind::ALL {
            let a = match kind {
                PartKind::Pipe => pipe([1.0, 0.0, 1.0], Vector3::z(), 0.5),
                k => fitting(k, [1.0, 0.0, 1.0]),
            };
            assert!(a.collides_with(&a), "{kind:?}");
            // Found again 1 cm off: still the same part.
            let mut b = a;
            b.position.x += 0.01;
            assert!(a.collides_with(&b) && b.collides_with(&a), "{kind:?}");
            // A metre away: another part.
            b.position.x += 1.0;
            assert!(!a.collides_with(&b), "{kind:?}");
        }
    }

    #[test]
    fn parts_joined_end_to_end_or_side_by_side_do_not_collide() {
        let d = Catalogue::dimensions(PartKind::Tee, NominalSize::Nps3, Schedule::Sch40);
        let a = match d.form {
            Form::Tee { center_to_end, .. } => center_to_end,
            _ => unreachable!(),
        };
        let tee = fitting(PartKind::Tee, [0.0, 0.0, 0.0]);
        // A pipe on each of the tee's three ends, going away from it.
        let on_run_top = pipe([0.0, 0.0, 2.0 * a], Vector3::z(), 0.4);
        let on_run_base = pipe([0.0, 0.0, 0.0], -Vector3::z(), 0.4);
        let on_branch = pipe([a, 0.0, a], Vector3::x(), 0.4);
        for p in [on_run_top, on_run_base, on_branch] {
            assert!(!tee.collides_with(&p) && !p.collides_with(&tee), "{p:?}");
        }
        // Two pipes touching along their length (centre lines one OD apart).
        let od = Catalogue::dimensions(PartKind::Pipe, NominalSize::Nps3, Schedule::Sch40)
            .outer_diameter;
        let a = pipe([0.0, 0.0, 0.0], Vector3::x(), 1.0);
        let beside = pipe([0.0, od * 1.001, 0.0], Vector3::x(), 1.0);
        assert!(!a.collides_with(&beside));
        // Half an OD apart, they interpenetrate.
        let into = pipe([0.0, od / 2.0, 0.0], Vector3::x(), 1.0);
        assert!(a.collides_with(&into));
        // A short pipe crossing through the middle of a long one.
        let across = pipe([0.5, -0.2, 0.0], Vector3::y(), 0.4);
        assert!(a.collides_with(&across) && across.collides_with(&a));
        // A slip-on flange on its pipe, away from the pipe's ends: it is bored for it.
        let mut flange = fitting(PartKind::Flange, [0.3, 0.0, 0.0]);
        flange.orientation = a.orientation;
        assert!(!flange.collides_with(&a) && !a.collides_with(&flange));
        // A 4 in pipe does not fit a 3 in flange's bore.
        let big = Part {
            size: NominalSize::Nps4,
            ..a
        };
        assert!(flange.collides_with(&big));
    }

    #[test]
    fn an_elbow_meets_pipes_at_its_ends_and_refuses_one_through_its_bend() {
        let elbow = fitting(PartKind::Elbow90, [0.0, 0.0, 0.0]);
        let [(e0, d0), (e1, d1)] = elbow.ends()[..] else {
            panic!("an elbow has two ends")
        };
        let first = pipe(e0.into(), d0.into_inner(), 0.3);
        let second = pipe(e1.into(), d1.into_inner(), 0.3);
        assert!(!elbow.collides_with(&first) && !elbow.collides_with(&second));
        // Through the middle of the arc, across the bend plane.
        let r = match elbow.dimensions().form {
            Form::Elbow { bend_radius, .. } => bend_radius,
            _ => unreachable!(),
        };
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mid = Point3::new(0.0, r * s, r * (1.0 - s));
        let through = pipe([-0.2, mid.y, mid.z], Vector3::x(), 0.4);
        assert!(elbow.collides_with(&through));
    }

    #[test]
    fn segment_distance_covers_crossing_parallel_skew_and_point_cases() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        // Crossing at right angles 0.3 apart.
        let d = segment_distance(
            &p(-1., 0., 0.),
            &p(1., 0., 0.),
            &p(0., -1., 0.3),
            &p(0., 1., 0.3),
        );
        assert!((d - 0.3).abs() < 1e-12);
        // Parallel, overlapping: their gap; parallel end to end: the gap between the ends.
        let d = segment_distance(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(0.5, 0.2, 0.),
            &p(2., 0.2, 0.),
        );
        assert!((d - 0.2).abs() < 1e-12);
        let d = segment_distance(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(1.5, 0., 0.),
            &p(2., 0., 0.),
        );
        assert!((d - 0.5).abs() < 1e-12);
        // A point against a segment, beyond its end.
        let d = segment_distance(
            &p(3., 4., 0.),
            &p(3., 4., 0.),
            &p(-1., 0., 0.),
            &p(0., 0., 0.),
        );
        assert!((d - 5.0).abs() < 1e-12);
        // Skew lines whose closest points lie past one segment's end: clamped.
        let d = segment_distance(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(2., -1., 1.),
            &p(2., 1., 1.),
        );
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_capsule_clears_a_pipe_by_the_gap_between_their_surfaces() {
        let a = pipe([0.0, 0.0, 0.0], Vector3::x(), 1.0);
        let solid = &a.solids()[0];
        let r = solid.radius;
        // A 2 cm capsule across the pipe, 10 cm above its axis.
        let c = solid.clearance(
            &Point3::new(0.5, -1.0, 0.1),
            &Point3::new(0.5, 1.0, 0.1),
            0.02,
        );
        assert!((c - (0.1 - r - 0.02)).abs() < 1e-12, "{c}");
        // Through it: negative.
        let c = solid.clearance(
            &Point3::new(0.5, -1.0, 0.0),
            &Point3::new(0.5, 1.0, 0.0),
            0.02,
        );
        assert!(c < 0.0);
    }
}
