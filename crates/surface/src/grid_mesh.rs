//! One view's surface: the range image's pixel grid triangulated (seed 4.2.3: "range
//! autoscan converts the 3-D range file into a triangular surface mesh").
//!
//! Neighbouring pixels are joined unless the surface between them was not seen:
//!
//! * **Depth discontinuities.** An edge is cut when it is longer than `max_edge_ratio` times
//!   the footprint it would have on a surface facing the sensor: the distance between its two
//!   pixels' rays at its range, `|p̂ − q̂| · (|p| + |q|) / 2`. The footprint comes from the
//!   points themselves, so no camera model is needed, it scales with range (a fixed jump in
//!   metres would cut far surfaces everywhere and near ones nowhere) and it follows the
//!   subsampling `step`. A surface at incidence θ stretches an edge across the tilt by
//!   1 / cos θ, so the ratio also says how steep a surface may be: 5 keeps up to 78°.
//! * **Grazing triangles.** A triangle whose normal is more than `max_incidence_rad` from the
//!   line of sight is dropped: edge-on surfaces are where range is worst, and a triangle
//!   tilted along its diagonal passes the edge test at steeper angles than one tilted along
//!   an edge.
//!
//! Each 2 × 2 quad of valid pixels is split along its shorter 3-D diagonal; a quad with three
//! valid pixels gives their one triangle. Triangles wind counter-clockwise seen from the
//! sensor and vertex normals (area-weighted face normals) point towards it.

use nalgebra::{Point3, Unit, Vector3};

use crate::{Mesh, RangeImage, RangeImageError};

/// How a range image is triangulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridMeshConfig {
    /// Use every `step`-th pixel along rows and columns (1: all). Stereo range noise is
    /// large against a one-pixel footprint and small against a several-pixel one, so noisy
    /// views want a step of a few pixels (the seed's "sub-sampled surface mesh").
    pub step: usize,
    /// Longest edge, as a multiple of its pixel footprint at its range (`f32::INFINITY`
    /// keeps every edge).
    pub max_edge_ratio: f32,
    /// Largest angle between a triangle's normal and the line of sight to it, rad.
    pub max_incidence_rad: f32,
}

impl Default for GridMeshConfig {
    fn default() -> Self {
        Self {
            step: 1,
            max_edge_ratio: 5.0,
            max_incidence_rad: 80f32.to_radians(),
        }
    }
}

/// Why a range image cannot be meshed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error(transparent)]
    RangeImage(#[from] RangeImageError),
    #[error("grid mesh config: {0}")]
    Config(&'static str),
}

impl GridMeshConfig {
    fn check(&self) -> Result<(), MeshError> {
        if self.step == 0 {
            return Err(MeshError::Config("step must be at least 1"));
        }
        if self.max_edge_ratio.is_nan() || self.max_edge_ratio <= 0.0 {
            return Err(MeshError::Config("max_edge_ratio must be positive"));
        }
        if !(self.max_incidence_rad > 0.0 && self.max_incidence_rad <= std::f32::consts::FRAC_PI_2)
        {
            return Err(MeshError::Config("max_incidence_rad must be in (0, π/2]"));
        }
        Ok(())
    }
}

/// A valid pixel: its point and its direction from the sensor.
#[derive(Clone, Copy)]
struct Sample {
    p: Point3<f32>,
    range: f32,
    ray: Vector3<f32>,
}

impl Mesh {
    /// The surface of one view, in the range image's (sensor) frame. An image with no range
    /// gives an empty mesh; buffers that do not match the image's size are an error.
    pub fn from_range_image(
        image: &RangeImage,
        config: &GridMeshConfig,
    ) -> Result<Mesh, MeshError> {
        image.check()?;
        config.check()?;
        let step = config.step;
        let (cols, rows) = (image.width.div_ceil(step), image.height.div_ceil(step));
        let samples: Vec<Option<Sample>> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .map(|(c, r)| {
                let p = image.at(c * step, r * step)?;
                let range = p.coords.norm();
                // A point at the sensor has no direction; an overflowing one no length.
                (range > 0.0 && range.is_finite()).then(|| Sample {
                    p,
                    range,
                    ray: p.coords / range,
                })
            })
            .collect();
        let cos_max_incidence = config.max_incidence_rad.cos();
        let keep = |t: [usize; 3]| -> Option<[usize; 3]> {
            let [a, b, c] = t.map(|i| samples[i]);
            let (a, b, c) = (a?, b?, c?);
            let joined = |p: &Sample, q: &Sample| {
                let footprint = (p.ray - q.ray).norm() * (p.range + q.range) / 2.0;
                (p.p - q.p).norm() <= config.max_edge_ratio * footprint
            };
            if !(joined(&a, &b) && joined(&b, &c) && joined(&c, &a)) {
                return None;
            }
            let normal = (b.p - a.p).cross(&(c.p - a.p));
            let sight = a.p.coords + b.p.coords + c.p.coords;
            let facing = normal.dot(&sight);
            // |cos θ| ≥ cos θmax; false for a degenerate (zero or non-finite) triangle.
            let square_enough = facing.abs() >= cos_max_incidence * normal.norm() * sight.norm();
            if !square_enough || facing == 0.0 {
                return None;
            }
            // The normal must point back along the line of sight, towards the sensor.
            Some(if facing > 0.0 { [t[0], t[2], t[1]] } else { t })
        };
        let mut grid_triangles = Vec::new();
        for r in 1..rows {
            for c in 1..cols {
                // The quad's corners: (c−1, r−1), (c, r−1), (c−1, r), (c, r).
                let [q00, q10, q01, q11] = [
                    (r - 1) * cols + c - 1,
                    (r - 1) * cols + c,
                    r * cols + c - 1,
                    r * cols + c,
                ];
                let pair = match [q00, q10, q01, q11].map(|i| samples[i]) {
                    [Some(a), Some(b), Some(c), Some(d)] => {
                        if (a.p - d.p).norm() <= (b.p - c.p).norm() {
                            [Some([q00, q10, q11]), Some([q00, q11, q01])]
                        } else {
                            [Some([q00, q10, q01]), Some([q10, q11, q01])]
                        }
                    }
                    [None, _, _, _] => [Some([q10, q11, q01]), None],
                    [_, None, _, _] => [Some([q00, q11, q01]), None],
                    [_, _, None, _] => [Some([q00, q10, q11]), None],
                    [_, _, _, None] => [Some([q00, q10, q01]), None],
                };
                grid_triangles.extend(pair.into_iter().flatten().filter_map(keep));
            }
        }
        Ok(Self::from_grid_triangles(&samples, &grid_triangles))
    }

    /// Keeps the referenced samples (in pixel order) and gives them area-weighted normals.
    fn from_grid_triangles(samples: &[Option<Sample>], grid_triangles: &[[usize; 3]]) -> Mesh {
        let mut used = vec![false; samples.len()];
        for &i in grid_triangles.iter().flatten() {
            used[i] = true;
        }
        let mut mesh = Mesh::default();
        let mut vertex_of = vec![0u32; samples.len()];
        for (i, sample) in samples.iter().enumerate() {
            if let (true, Some(s)) = (used[i], sample) {
                vertex_of[i] = mesh.vertices.len() as u32;
                mesh.vertices.push(s.p);
            }
        }
        mesh.triangles = grid_triangles
            .iter()
            .map(|t| t.map(|i| vertex_of[i]))
            .collect();
        // The cross product's length is twice the area: summing it weights by area.
        let mut sums = vec![Vector3::zeros(); mesh.vertices.len()];
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
            let n = (b - a).cross(&(c - a));
            for &i in t {
                sums[i as usize] += n;
            }
        }
        mesh.normals = sums
            .iter()
            .zip(&mesh.vertices)
            .map(|(n, p)| {
                // Faces all face the sensor, so their sum does; flip only against rounding.
                let n = if n.dot(&p.coords) > 0.0 { -n } else { *n };
                Unit::try_new(n, 0.0).unwrap_or_else(|| Unit::new_normalize(-p.coords))
            })
            .collect();
        mesh
    }
}
