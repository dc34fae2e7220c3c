//! Exact disparities of a rendered scene, for tests and the bench: the ray through each right
//! pixel centre (the one [`hmctr_stereo::SimCamera`] shades the pixel from) is cast into the
//! scene, and the depth of what it meets gives `fx · B / depth`. The point is *seen by the
//! left lens* if it projects into the left image and the ray from the left lens to it meets
//! nothing before it; elsewhere (occlusions, beyond the left view) no matcher can find it,
//! and Middlebury's "non-occluded" scores leave such pixels out.

use hmctr_scene::Scene;
use hmctr_stereo::StereoRig;
use nalgebra::{Isometry3, Unit};

/// Hits this much (m) closer than the point along the left lens's ray are occluders; the
/// point's own surface, met again at a slightly different distance by rounding, is not.
const OCCLUSION_TOLERANCE: f64 = 1e-6;

/// Ground truth for the right image of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub width: usize,
    pub height: usize,
    /// Disparity per right pixel, px; NaN where the ray meets nothing within range.
    pub disparity: Vec<f32>,
    /// Whether the left lens sees the pixel's point.
    pub seen_by_left: Vec<bool>,
}

impl Truth {
    /// The truth for `rig` at `camera_pose` (camera frame in the world) in `scene`, surfaces
    /// up to `max_range` m along the ray.
    pub fn render(
        scene: &Scene,
        rig: &StereoRig,
        camera_pose: &Isometry3<f64>,
        max_range: f64,
    ) -> Self {
        let k = &rig.intrinsics;
        let (width, height) = (k.width, k.height);
        let right = camera_pose * rig.right_lens();
        let left = camera_pose * rig.left_lens();
        let right_origin = right.translation.vector.into();
        let left_origin: nalgebra::Point3<f64> = left.translation.vector.into();
        let mut disparity = vec![f32::NAN; width * height];
        let mut seen_by_left = vec![false; width * height];
        for (i, (d, seen)) in disparity.iter_mut().zip(&mut seen_by_left).enumerate() {
            let (u, v) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
            let ray = k.ray(u, v);
            let Some(hit) = scene.ray_cast(&right_origin, &(right.rotation * ray), max_range)
            else {
                continue;
            };
            let depth = hit.distance * -ray.z;
            *d = rig.disparity_at(depth) as f32;
            if k.project(&(left.inverse() * hit.point)).is_none() {
                continue;
            }
            let to_point = hit.point - left_origin;
            let distance = to_point.norm();
            let Some(direction) = Unit::try_new(to_point, 1e-12) else {
                continue;
            };
            *seen = scene
                .ray_cast(&left_origin, &direction, distance - OCCLUSION_TOLERANCE)
                .is_none();
        }
        Self {
            width,
            height,
            disparity,
            seen_by_left,
        }
    }

    /// The disparities the left lens sees, NaN elsewhere: Middlebury's non-occluded truth.
    pub fn non_occluded(&self) -> Vec<f32> {
        let pixels = self.disparity.iter().zip(&self.seen_by_left);
        pixels
            .map(|(&d, &seen)| if seen { d } else { f32::NAN })
            .collect()
    }
}
