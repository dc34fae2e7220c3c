//! Parts placed in the world and the master part list (seed 4.2.2).

use std::fmt;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
#[cfg(feature = "ipc")]
use shared_types::Part as PartSample;

use crate::catalogue::{
    Catalogue, CatalogueError, Dimensions, Form, NominalSize, PartKind, Schedule,
};

/// One part of the model: a catalogue entry placed in the world.
///
/// `position` and `orientation` place the part frame of its [`Form`] (the frame the seed's
/// viewer draws the kind in) in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    pub kind: PartKind,
    pub size: NominalSize,
    pub schedule: Schedule,
    /// Origin of the part frame (a pipe's or tee's base end, an elbow's first end), m.
    pub position: Point3<f64>,
    /// Part frame in the world frame.
    pub orientation: UnitQuaternion<f64>,
    /// Pipes only: length along the axis, m. Fittings have the catalogue's fixed size.
    pub length: Option<f64>,
}

/// A part or list operation refused.
#[derive(Debug, Clone, PartialEq)]
pub enum PartError {
    /// A coordinate, quaternion component or length is NaN or infinite.
    NotFinite(&'static str),
    /// A pipe without a length, or with a length ≤ 0.
    BadLength(Option<f64>),
    /// A length given for a fitting, whose size is fixed by the catalogue.
    LengthOnFitting(PartKind),
    /// A quaternion that is not (close to) unit length.
    NotUnit(f64),
    /// The part would occupy the space of part `index` of the list.
    Collides {
        index: usize,
        kind: PartKind,
    },
    /// No part at this index.
    NoSuchPart {
        index: usize,
        len: usize,
    },
    Catalogue(CatalogueError),
}

impl fmt::Display for PartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PartError::NotFinite(field) => write!(f, "{field} is not a finite number"),
            PartError::BadLength(None) => write!(f, "a pipe needs a length"),
            PartError::BadLength(Some(l)) => {
                write!(f, "pipe length {} mm is not positive", l * 1e3)
            }
            PartError::LengthOnFitting(k) => {
                write!(f, "a {k} has the catalogue's size, it takes no length")
            }
            PartError::NotUnit(n) => {
                write!(f, "orientation is not a unit quaternion (norm {n})")
            }
            PartError::NoSuchPart { index, len } => {
                write!(f, "no part {index}: the list has {len} parts")
            }
            PartError::Collides { index, kind } => {
                write!(
                    f,
                    "it would occupy the space of part {index} (a {kind}) of the list"
                )
            }
            PartError::Catalogue(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for PartError {}

impl From<CatalogueError> for PartError {
    fn from(e: CatalogueError) -> Self {
        PartError::Catalogue(e)
    }
}

/// Quaternions within this distance of unit norm are accepted (and normalised): a human
/// writing four decimals is ~1e-4 off.
const UNIT_TOLERANCE: f64 = 1e-3;

/// A unit quaternion from `[x, y, z, w]` that is close to unit; exactly-unit input (what
/// this crate writes) is kept bit for bit, so a save → load round trip is exact.
pub(crate) fn unit_quaternion(xyzw: [f64; 4]) -> Result<UnitQuaternion<f64>, PartError> {
    if xyzw.iter().any(|c| !c.is_finite()) {
        return Err(PartError::NotFinite("orientation"));
    }
    let q = Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
    let norm = q.norm();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        return Err(PartError::NotUnit(norm));
    }
    if (norm * norm - 1.0).abs() <= 4.0 * f64::EPSILON {
        Ok(UnitQuaternion::new_unchecked(q))
    } else {
        Ok(UnitQuaternion::new_normalize(q))
    }
}

impl Part {
    /// A pipe of `length` m whose base end is at `position`, axis along the frame's +z.
    pub fn pipe(
        size: NominalSize,
        schedule: Schedule,
        position: Point3<f64>,
        orientation: UnitQuaternion<f64>,
        length: f64,
    ) -> Result<Self, PartError> {
        let part = Part {
            kind: PartKind::Pipe,
            size,
            schedule,
            position,
            orientation,
            length: Some(length),
        };
        part.check()?;
        Ok(part)
    }

    /// A fitting (any kind but a pipe) of the catalogue's size.
    pub fn fitting(
        kind: PartKind,
        size: NominalSize,
        schedule: Schedule,
        position: Point3<f64>,
        orientation: UnitQuaternion<f64>,
    ) -> Result<Self, PartError> {
        let part = Part {
            kind,
            size,
            schedule,
            position,
            orientation,
            length: None,
        };
        part.check()?;
        Ok(part)
    }

    /// Checks what the types do not: finite numbers, and a positive length on pipes only.
    pub fn check(&self) -> Result<(), PartError> {
        if self.position.iter().any(|c| !c.is_finite()) {
            return Err(PartError::NotFinite("position"));
        }
        if self.orientation.coords.iter().any(|c| !c.is_finite()) {
            return Err(PartError::NotFinite("orientation"));
        }
        match (self.kind, self.length) {
            (PartKind::Pipe, Some(l)) if l.is_finite() && l > 0.0 => Ok(()),
            (PartKind::Pipe, Some(l)) if !l.is_finite() => Err(PartError::NotFinite("length")),
            (PartKind::Pipe, l) => Err(PartError::BadLength(l)),
            (_, None) => Ok(()),
            (k, Some(_)) => Err(PartError::LengthOnFitting(k)),
        }
    }

    /// The catalogue dimensions of this part.
    pub fn dimensions(&self) -> Dimensions {
        Catalogue::dimensions(self.kind, self.size, self.schedule)
    }

    /// The part frame in the world frame.
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position.coords), self.orientation)
    }

    /// Where the part's open ends are: centre of each end face and the outward axis
    /// direction, world frame. Pipe, flange: base then top; tee: run base, run top, branch;
    /// elbow: base end, other end.
    pub fn ends(&self) -> Vec<(Point3<f64>, Unit<Vector3<f64>>)> {
        let local: Vec<([f64; 3], [f64; 3])> = match self.dimensions().form {
            Form::Pipe => {
                let l = self.length.unwrap_or(0.0);
                vec![
                    ([0.0; 3], [0.0, 0.0, -1.0]),
                    ([0.0, 0.0, l], [0.0, 0.0, 1.0]),
                ]
            }
            Form::Flange { thickness } => vec![
                ([0.0; 3], [0.0, 0.0, -1.0]),
                ([0.0, 0.0, thickness], [0.0, 0.0, 1.0]),
            ],
            Form::Tee {
                center_to_end: a, ..
            } => vec![
                ([0.0; 3], [0.0, 0.0, -1.0]),
                ([0.0, 0.0, 2.0 * a], [0.0, 0.0, 1.0]),
                ([a, 0.0, a], [1.0, 0.0, 0.0]),
            ],
            Form::Elbow {
                angle,
                bend_radius: r,
                ..
            } => vec![
                ([0.0; 3], [0.0, -1.0, 0.0]),
                (
                    [0.0, r * angle.sin(), r * (1.0 - angle.cos())],
                    [0.0, angle.cos(), angle.sin()],
                ),
            ],
        };
        let pose = self.pose();
        local
            .into_iter()
            .map(|(p, d)| {
                (
                    pose * Point3::from(p),
                    Unit::new_normalize(pose * Vector3::from(d)),
                )
            })
            .collect()
    }
}

/// The IPC form of a part (feature `ipc`: the only use of `shared_types` here).
#[cfg(feature = "ipc")]
impl Part {
    /// The compact IPC form. `size` = [outer diameter, axial length, wall], m, where the
    /// axial length is a pipe's length, a tee's run (2·A), an elbow's centre-to-end or a
    /// flange's thickness; `kind` is the [`Catalogue::index`]. `score`: 1 for a part the
    /// operator placed, the match score for a recognised one.
    pub fn to_sample(&self, score: f64) -> PartSample {
        let d = self.dimensions();
        let axial = match d.form {
            Form::Pipe => self.length.unwrap_or(0.0),
            Form::Tee { center_to_end, .. } => 2.0 * center_to_end,
            Form::Elbow { center_to_end, .. } => center_to_end,
            Form::Flange { thickness } => thickness,
        };
        let q = self.orientation.quaternion();
        PartSample {
            size: [d.outer_diameter, axial, d.wall],
            position: self.position.coords.into(),
            orientation: [q.i, q.j, q.k, q.w],
            score,
            kind: Catalogue::index(self.kind, self.size, self.schedule),
            _pad: [0; 4],
        }
    }

    /// A part from its IPC form (a recognised part the operator accepts into the list). The
    /// catalogue index names the entry; only a pipe's length is read from `size`.
    pub fn from_sample(s: &PartSample) -> Result<Self, PartError> {
        let (kind, size, schedule) = Catalogue::entry(s.kind)?;
        let part = Part {
            kind,
            size,
            schedule,
            position: Point3::from(s.position),
            orientation: unit_quaternion(s.orientation)?,
            length: (kind == PartKind::Pipe).then_some(s.size[1]),
        };
        part.check()?;
        Ok(part)
    }
}

/// As an operator reads it: "3 in schedule 40 tee at (1450.0, -20.0, 1180.0) mm" (a pipe
/// adds its length).
impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.position * 1e3;
        write!(
            f,
            "{} schedule {} {} at ({:.1}, {:.1}, {:.1}) mm",
            self.size,
            self.schedule.number(),
            self.kind,
            p.x,
            p.y,
            p.z
        )?;
        match self.length {
            Some(l) => write!(f, ", length {:.1} mm", l * 1e3),
            None => Ok(()),
        }
    }
}

/// The master part list: the model, in the order parts were added.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PartList {
    parts: Vec<Part>,
}

impl PartList {
    pub fn new() -> Self {
        Self::default()
    }

    /// A list of these parts, each checked.
    pub fn from_parts(parts: Vec<Part>) -> Result<Self, PartError> {
        parts.iter().try_for_each(Part::check)?;
        Ok(Self { parts })
    }

    /// Appends a checked part; returns its index.
    pub fn add(&mut self, part: Part) -> Result<usize, PartError> {
        part.check()?;
        self.parts.push(part);
        Ok(self.parts.len() - 1)
    }

    /// Appends a checked part unless it collides with a part already in the list
    /// ([`Part::collides_with`]); returns its index.
    pub fn add_clear(&mut self, part: Part) -> Result<usize, PartError> {
        part.check()?;
        if let Some(index) = self.parts.iter().position(|p| p.collides_with(&part)) {
            return Err(PartError::Collides {
                index,
                kind: self.parts[index].kind,
            });
        }
        self.add(part)
    }

    /// Removes and returns part `index`; later parts move down by one.
    pub fn remove(&mut self, index: usize) -> Result<Part, PartError> {
        if index >= self.parts.len() {
            return Err(PartError::NoSuchPart {
                index,
                len: self.parts.len(),
            });
        }
        Ok(self.parts.remove(index))
    }

    /// The parts, in list order.
    pub fn parts(&self) -> &[Part] {
        &self.parts
    }

    /// Erases the list and puts `other` in its place (the seed's model retrieve).
    pub fn replace_all(&mut self, other: PartList) {
        *self = other;
    }

    pub fn len(&self) -> usize {
        self.parts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tee() -> Part {
        Part::fitting(
            PartKind::Tee,
            NominalSize::Nps3,
            Schedule::Sch40,
            Point3::new(1.2, -0.3, 0.8),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 2.0),
        )
        .unwrap()
    }

    #[test]
    fn checks_what_the_types_cannot() {
        let q = UnitQuaternion::identity();
        let p = Point3::origin();
        let (s, sch) = (NominalSize::Nps2, Schedule::Sch40);
        assert_eq!(
            Part::pipe(s, sch, p, q, 0.0),
            Err(PartError::BadLength(Some(0.0)))
        );
        assert_eq!(
            Part::pipe(s, sch, p, q, f64::NAN),
            Err(PartError::NotFinite("length"))
        );
        assert_eq!(
            Part::pipe(s, sch, Point3::new(0.0, f64::INFINITY, 0.0), q, 1.0),
            Err(PartError::NotFinite("position"))
        );
        assert_eq!(
            Part::fitting(PartKind::Pipe, s, sch, p, q),
            Err(PartError::BadLength(None))
        );
        let mut t = tee();
        t.length = Some(0.5);
        assert_eq!(t.check(), Err(PartError::LengthOnFitting(PartKind::Tee)));
        let mut list = PartList::new();
        assert!(list.add(t).is_err());
        assert!(list.is_empty());
    }

    #[test]
    fn list_add_remove_replace() {
        let mut list = PartList::new();
        let pipe = Part::pipe(
            NominalSize::Nps1,
            Schedule::Sch80,
            Point3::new(0.0, 0.0, 1.0),
            UnitQuaternion::identity(),
            0.6,
        )
        .unwrap();
        assert_eq!(list.add(pipe), Ok(0));
        assert_eq!(list.add(tee()), Ok(1));
        assert_eq!(list.parts(), &[pipe, tee()]);
        assert_eq!(
            list.remove(2),
            Err(PartError::NoSuchPart { index: 2, len: 2 })
        );
        assert_eq!(list.remove(0), Ok(pipe));
        assert_eq!(list.parts(), &[tee()]);
        list.replace_all(PartList::from_parts(vec![pipe, pipe]).unwrap());
        assert_eq!(list.len(), 2);
        assert_eq!(list.parts()[1], pipe);
    }

    #[test]
    fn ends_follow_the_seed_frames() {
        // Tee: run 2A along the frame's z, branch A along x from the middle.
        let t = tee();
        let Form::Tee {
            center_to_end: a, ..
        } = t.dimensions().form
        else {
            panic!()
        };
        let ends = t.ends();
        assert_eq!(ends.len(), 3);
        assert!(((ends[1].0 - ends[0].0).norm() - 2.0 * a).abs() < 1e-12);
        let middle = Point3::from((ends[0].0.coords + ends[1].0.coords) / 2.0);
        assert!(((ends[2].0 - middle).norm() - a).abs() < 1e-12);
        assert!(ends[2].1.dot(&ends[0].1).abs() < 1e-12);
        // 90° elbow: ends A from the corner where their axes meet, axes perpendicular.
        let e = Part::fitting(
            PartKind::Elbow90,
            NominalSize::Nps2,
            Schedule::Sch40,
            Point3::new(0.3, 0.2, 0.1),
            UnitQuaternion::from_euler_angles(1.0, 0.5, -0.2),
        )
        .unwrap();
        let Form::Elbow { center_to_end, .. } = e.dimensions().form else {
            panic!()
        };
        let [(p1, d1), (p2, d2)] = e.ends()[..] else {
            panic!()
        };
        assert!(d1.dot(&d2).abs() < 1e-12);
        let corner = p1 + d1.into_inner() * -center_to_end;
        assert!((corner - (p2 - d2.into_inner() * center_to_end)).norm() < 1e-12);
    }

    #[cfg(feature = "ipc")]
    #[test]
    fn ipc_sample_round_trip() {
        let pipe = Part::pipe(
            NominalSize::Nps4,
            Schedule::Sch80,
            Point3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
            1.25,
        )
        .unwrap();
        for part in [pipe, tee()] {
            let s = part.to_sample(1.0);
            assert_eq!(
                s.kind,
                Catalogue::index(part.kind, part.size, part.schedule)
            );
            assert_eq!(s.size[0], part.dimensions().outer_diameter);
            assert_eq!(Part::from_sample(&s), Ok(part));
        }
        assert_eq!(pipe.to_sample(1.0).size[1], 1.25);
        let mut bad = tee().to_sample(0.9);
        bad.kind = Catalogue::LEN;
        assert!(matches!(
            Part::from_sample(&bad),
            Err(PartError::Catalogue(CatalogueError::UnknownIndex(_)))
        ));
        let mut bad = tee().to_sample(0.9);
        bad.orientation = [0.0, 0.0, 0.0, 0.5];
        assert_eq!(Part::from_sample(&bad), Err(PartError::NotUnit(0.5)));
        let mut bad = pipe.to_sample(1.0);
        bad.size[1] = -1.0;
        assert_eq!(
            Part::from_sample(&bad),
            Err(PartError::BadLength(Some(-1.0)))
        );
    }
}
