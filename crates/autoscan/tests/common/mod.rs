//! What the library's tests and benches render: a floor and a table with textures the stereo
//! matcher can hold on to.

use hmctr_scene::{Scene, Shape, Surface, Texture};
use nalgebra::{Point3, UnitQuaternion, Vector3};

/// Smooth value noise, 6 mm features: texture without a parametrisation.
pub fn noise(seed: u32) -> Texture {
    Texture::Noise {
        scale: 0.006,
        mean: 0.5,
        amplitude: 0.35,
        seed,
    }
}

/// A checkered floor and a table centred at (`x`, 0) with its top at `top`, `half` its half
/// extents in x and y.
pub fn floor_and_table(x: f64, top: f64, half: [f64; 2]) -> Scene {
    Scene::new(vec![
        Surface {
            name: "floor".into(),
            shape: Shape::plane(Point3::origin(), Vector3::z()).unwrap(),
            texture: Texture::Checker {
                cell: 0.25,
                dark: 0.25,
                light: 0.55,
            },
        },
        Surface {
            name: "table".into(),
            shape: Shape::cuboid(
                Point3::new(x, 0.0, top / 2.0),
                UnitQuaternion::identity(),
                Vector3::new(half[0], half[1], top / 2.0),
            )
            .unwrap(),
            texture: noise(3),
        },
    ])
}
