//! The mock-up scene: the surfaces of the work site that the simulators see and touch.
//!
//! One description (`config/scene/*.toml`) serves every simulated sensor, so they agree about
//! the world: the laser range finder ray-casts its beam ([`Scene::ray_cast`]), the stereo
//! camera renders textured images ([`Scene::ray_cast`] + [`Scene::brightness`]), and the Titan II
//! simulator's contact model presses the tool against it ([`Scene::contact`]).
//!
//! Shapes are the few the mock-up needs: infinite planes (floor, walls), rectangular panels
//! (the seed's test grid panel, 4.3.1), capped cylinders (pipes), boxes, spheres and capped
//! torus segments (elbows). Textures are procedural, so a camera has something to match and
//! a grid has cells to calibrate on.
//!
//! Piping parts of the catalogue (`hmctr_parts`) are placed whole ([`Scene::place`], or a
//! `part` surface in the file): they expand into the shapes that draw them, surfaces named
//! `<part>/<piece>`, and the scene keeps each [`PlacedPart`] as ground truth for the stereo
//! autoscan's recognition (seed 4.2.3).
//!
//! Units: SI inside; the file is in millimetres and degrees (see [`file`]).

mod file;
mod part;
mod shape;
mod texture;
mod torus;

pub use file::{SceneError, SceneProblem, SurfaceError, TextureError};
pub use part::PlacedPart;
pub use shape::{Shape, ShapeError};
pub use texture::Texture;

use hmctr_parts::Part;
use nalgebra::{Point3, Unit, Vector3};

/// One named surface of the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    pub name: String,
    pub shape: Shape,
    pub texture: Texture,
}

/// Where a ray met the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray, m.
    pub distance: f64,
    /// The hit point, world frame.
    pub point: Point3<f64>,
    /// Outward surface normal at the hit (facing the ray's origin).
    pub normal: Unit<Vector3<f64>>,
    /// Index into [`Scene::surfaces`].
    pub surface: usize,
}

/// A sphere (the tool tip) pressed into a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// How far the sphere reaches into the surface, m (> 0).
    pub depth: f64,
    /// Direction that pushes the sphere out of the surface.
    pub normal: Unit<Vector3<f64>>,
    /// The nearest surface point, world frame.
    pub point: Point3<f64>,
    /// Index into [`Scene::surfaces`].
    pub surface: usize,
}

/// The work site.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    surfaces: Vec<Surface>,
    parts: Vec<PlacedPart>,
}

impl Scene {
    /// A scene of these surfaces (shapes are assumed valid: build them with [`Shape`]'s
    /// checked constructors).
    pub fn new(surfaces: Vec<Surface>) -> Self {
        Self {
            surfaces,
            parts: Vec::new(),
        }
    }

    /// Reads a scene file (format in [`file`]).
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, SceneError> {
        file::load(path.as_ref())
    }

    /// Parses scene text; `name` is used in error messages.
    pub fn parse(text: &str, name: &str) -> Result<Self, SceneError> {
        file::parse(text, name)
    }

    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// The surface called `name`, if any.
    pub fn surface(&self, name: &str) -> Option<(usize, &Surface)> {
        self.surfaces
            .iter()
            .enumerate()
            .find(|(_, s)| s.name == name)
    }

    /// Adds a surface; returns its index.
    pub fn push(&mut self, surface: Surface) -> usize {
        self.surfaces.push(surface);
        self.surfaces.len() - 1
    }

    /// The catalogue parts placed, in the order placed.
    pub fn parts(&self) -> &[PlacedPart] {
        &self.parts
    }

    /// The part called `name`, if any.
    pub fn part(&self, name: &str) -> Option<&PlacedPart> {
        self.parts.iter().find(|p| p.name == name)
    }

    /// Places a catalogue part, drawn by surfaces `<name>/<piece>` of `texture` (pieces in
    /// [`PlacedPart`]); returns its index in [`Self::parts`]. Refused, leaving the scene as
    /// it was: a part that fails [`Part::check`], or a name (or piece name) already used by
    /// a surface or part.
    pub fn place(
        &mut self,
        name: &str,
        part: Part,
        texture: Texture,
    ) -> Result<usize, SurfaceError> {
        part.check().map_err(SurfaceError::Part)?;
        let pieces = part::pieces(&part)?;
        let named: Vec<_> = pieces
            .into_iter()
            .map(|(piece, shape)| (format!("{name}/{piece}"), shape))
            .collect();
        if self.name_taken(name) || named.iter().any(|(n, _)| self.name_taken(n)) {
            return Err(SurfaceError::NameTwice);
        }
        let first = self.surfaces.len();
        self.surfaces
            .extend(named.into_iter().map(|(name, shape)| Surface {
                name,
                shape,
                texture: texture.clone(),
            }));
        self.parts.push(PlacedPart {
            name: name.into(),
            part,
            surfaces: first..self.surfaces.len(),
        });
        Ok(self.parts.len() - 1)
    }

    /// Whether a surface or a part is called `name`.
    pub(crate) fn name_taken(&self, name: &str) -> bool {
        self.surface(name).is_some() || self.part(name).is_some()
    }

    /// The nearest surface along the ray within `max_distance`, if any.
    pub fn ray_cast(
        &self,
        origin: &Point3<f64>,
        direction: &Unit<Vector3<f64>>,
        max_distance: f64,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, s) in self.surfaces.iter().enumerate() {
            let limit = best.map_or(max_distance, |b| b.distance);
            if let Some((t, n)) = s.shape.intersect(origin, direction, limit) {
                best = Some(Hit {
                    distance: t,
                    point: origin + direction.into_inner() * t,
                    normal: n,
                    surface: i,
                });
            }
        }
        best
    }

    /// Reflectance 0 … 1 of the surface at a hit (its texture there).
    pub fn brightness(&self, hit: &Hit) -> f64 {
        let s = &self.surfaces[hit.surface];
        s.texture
            .at(s.shape.texture_coordinates(&hit.point), &hit.point)
    }

    /// The deepest penetration of a sphere of `radius` at `center` into any surface.
    pub fn contact(&self, center: &Point3<f64>, radius: f64) -> Option<Contact> {
        let mut best: Option<Contact> = None;
        for (i, s) in self.surfaces.iter().enumerate() {
            let (distance, point, normal) = s.shape.nearest(center);
            let depth = radius - distance;
            if depth > 0.0 && best.is_none_or(|b| depth > b.depth) {
                best = Some(Contact {
                    depth,
                    normal,
                    point,
                    surface: i,
                });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_walls() -> Scene {
        Scene::new(vec![
            Surface {
                name: "near".into(),
                shape: Shape::plane(Point3::new(1.0, 0.0, 0.0), Vector3::new(-1.0, 0.0, 0.0))
                    .unwrap(),
                texture: Texture::Uniform(0.2),
            },
            Surface {
                name: "far".into(),
                shape: Shape::plane(Point3::new(3.0, 0.0, 0.0), Vector3::new(-1.0, 0.0, 0.0))
                    .unwrap(),
                texture: Texture::Uniform(0.8),
            },
        ])
    }

    #[test]
    fn ray_cast_finds_the_nearest_surface_within_range() {
        let scene = two_walls();
        let o = Point3::origin();
        let hit = scene.ray_cast(&o, &Vector3::x_axis(), 10.0).unwrap();
        assert_eq!(hit.surface, 0);
        assert!((hit.distance - 1.0).abs() < 1e-12);
        assert!((scene.brightness(&hit) - 0.2).abs() < 1e-12);
        // Out of range, or looking away: nothing.
        assert!(scene.ray_cast(&o, &Vector3::x_axis(), 0.5).is_none());
        assert!(scene.ray_cast(&o, &-Vector3::x_axis(), 10.0).is_none());
        // From between the walls, looking at the far one.
        let hit = scene
            .ray_cast(&Point3::new(2.0, 0.0, 0.0), &Vector3::x_axis(), 10.0)
            .unwrap();
        assert_eq!(scene.surfaces()[hit.surface].name, "far");
    }

    #[test]
    fn contact_reports_the_deepest_penetration() {
        let scene = two_walls();
        assert!(scene.contact(&Point3::new(0.5, 0.0, 0.0), 0.1).is_none());
        let c = scene.contact(&Point3::new(0.95, 0.0, 0.0), 0.1).unwrap();
        assert!((c.depth - 0.05).abs() < 1e-12);
        // The push-out direction is toward the sphere's side of the wall.
        assert!((c.normal.into_inner() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    }
}
