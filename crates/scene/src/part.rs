//! Catalogue parts as scene shapes: the true surfaces of the piping the stereo autoscan is to
//! recognise (seed 4.2.3), drawn as the seed's viewer draws them (appendix D2) in the part
//! frame of [`hmctr_parts::Form`], placed by [`Part::pose`].

use std::ops::Range;

use hmctr_parts::{Form, Part};
use nalgebra::{Point3, Vector3};

use crate::{Shape, ShapeError};

/// A catalogue part in the scene, drawn by the surfaces `surfaces` of [`crate::Scene`],
/// named `<name>/<piece>`: a pipe's piece is `pipe`, a tee's `run` and `branch`, an
/// elbow's `bend`, a flange's `disc`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedPart {
    pub name: String,
    pub part: Part,
    /// Indices into [`crate::Scene::surfaces`]: a hit's `surface` in here is on this part.
    pub surfaces: Range<usize>,
}

/// The shapes that draw `part`, world frame, each with its piece name: a pipe is `pipe`
/// (a capped cylinder of the pipe OD), a tee `run` (length 2A) and `branch` (length A from
/// the run's axis), both of the band OD H, an elbow `bend` (a torus segment of tube radius
/// OD/2 and the catalogue's bend radius), a flange `disc` (the flange OD, its thickness).
pub(crate) fn pieces(part: &Part) -> Result<Vec<(&'static str, Shape)>, ShapeError> {
    let d = part.dimensions();
    let radius = d.outer_diameter / 2.0;
    let pose = part.pose();
    let at = |x: f64, y: f64, z: f64| pose * Point3::new(x, y, z);
    let rod = |from: Point3<f64>, to: Point3<f64>| Shape::cylinder(from, to, radius);
    Ok(match d.form {
        Form::Pipe => {
            let length = part.length.unwrap_or(0.0);
            vec![("pipe", rod(at(0.0, 0.0, 0.0), at(0.0, 0.0, length))?)]
        }
        Form::Tee {
            center_to_end: a, ..
        } => vec![
            ("run", rod(at(0.0, 0.0, 0.0), at(0.0, 0.0, 2.0 * a))?),
            ("branch", rod(at(0.0, 0.0, a), at(a, 0.0, a))?),
        ],
        Form::Elbow {
            angle, bend_radius, ..
        } => vec![(
            "bend",
            // Centre of curvature (0, 0, R); the centre line starts at the origin (−z from
            // the centre) heading +y.
            Shape::torus_segment(
                at(0.0, 0.0, bend_radius),
                pose * -Vector3::z(),
                pose * Vector3::y(),
                bend_radius,
                radius,
                angle,
            )?,
        )],
        Form::Flange { thickness } => {
            vec![("disc", rod(at(0.0, 0.0, 0.0), at(0.0, 0.0, thickness))?)]
        }
    })
}
