//! A catalogue part's surface as a scan would see it.
//!
//! The part alone in an empty scene, seen by a pinhole camera from 14 directions around it
//! (the six axes and the eight diagonals), the views fused at the scan's voxel size and the
//! surface extracted by marching cubes: the same pipeline, and so the same resolution and
//! smoothing, as the scene mesh the part is to be found in. Built in the part frame of
//! `hmctr_parts::Form`, so a match's pose is the part's pose.

use hmctr_parts::{Part, PartKind};
use hmctr_scene::{Scene, Texture};
use hmctr_stereo::{camera_looking_at, Intrinsics};
use hmctr_surface::{FusionConfig, Mesh, RangeImage, TsdfVolume};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::fusion::ScanError;

/// Length of the pipe piece a pipe's library is built from, m: long enough for the ends to
/// be told from the middle, short enough to fit in one view.
pub const MODEL_PIPE_LENGTH: f64 = 0.3;
/// Distance of the model views from the part's middle, m.
const VIEW_DISTANCE: f64 = 0.8;
/// The model camera: 320 × 240 over 45° × 34°, 1.6 mm per pixel at the view distance.
const VIEW_PIXELS: (usize, usize) = (320, 240);

/// The surface of `kind` (size and schedule of `template`, which also gives a pipe's
/// length; its pose is ignored) in its own part frame.
pub fn model_mesh(template: &Part, fusion: &FusionConfig) -> Result<Mesh, ScanError> {
    let part = Part {
        position: Point3::origin(),
        orientation: UnitQuaternion::identity(),
        length: (template.kind == PartKind::Pipe).then_some(MODEL_PIPE_LENGTH),
        ..*template
    };
    let name = format!("{} {}", part.size, part.kind);
    let mut scene = Scene::new(Vec::new());
    scene
        .place("model", part, Texture::Uniform(0.5))
        .map_err(|e| ScanError::Model(name.clone(), e.to_string()))?;
    let ends = part.ends();
    let middle =
        ends.iter().fold(Vector3::zeros(), |s, (p, _)| s + p.coords) / ends.len().max(1) as f64;
    let middle = Point3::from(middle);
    let k = Intrinsics::from_fov(
        VIEW_PIXELS.0,
        VIEW_PIXELS.1,
        45f64.to_radians(),
        34f64.to_radians(),
    );
    let mut volume = TsdfVolume::new(*fusion)?;
    for dir in view_directions() {
        let eye = middle + dir * VIEW_DISTANCE;
        // Any up not along the gaze.
        let up = if dir.z.abs() > 0.9 {
            Vector3::x()
        } else {
            Vector3::z()
        };
        let pose = camera_looking_at(&eye, &middle, &up);
        volume.integrate(&ray_cast(&scene, &k, &pose), &pose)?;
    }
    let mesh = volume.extract_mesh();
    if mesh.is_empty() {
        return Err(ScanError::Model(name, "no surface was seen".into()));
    }
    Ok(mesh)
}

/// The six axes and the eight cube diagonals, unit length.
fn view_directions() -> Vec<Vector3<f64>> {
    let mut d = Vec::with_capacity(14);
    for axis in 0..3 {
        for s in [-1.0, 1.0] {
            let mut v = Vector3::zeros();
            v[axis] = s;
            d.push(v);
        }
    }
    for x in [-1.0, 1.0] {
        for y in [-1.0, 1.0] {
            for z in [-1.0, 1.0] {
                d.push(Vector3::new(x, y, z).normalize());
            }
        }
    }
    d
}

/// The exact range image of `scene` from a camera at `pose` (points in the camera frame).
fn ray_cast(scene: &Scene, k: &Intrinsics, pose: &Isometry3<f64>) -> RangeImage {
    let mut image = RangeImage::empty(k.width, k.height);
    let origin = Point3::from(pose.translation.vector);
    for row in 0..k.height {
        for col in 0..k.width {
            let ray = k.ray(col as f64 + 0.5, row as f64 + 0.5);
            let world = nalgebra::Unit::new_normalize(pose.rotation * ray.into_inner());
            if let Some(hit) = scene.ray_cast(&origin, &world, 2.0 * VIEW_DISTANCE) {
                let i = row * k.width + col;
                let p = pose.inverse_transform_point(&hit.point);
                image.points[i] = p.cast();
                image.confidence[i] = 1.0;
            }
        }
    }
    image
}
