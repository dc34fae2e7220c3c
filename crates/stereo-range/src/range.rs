//! The range image of a disparity image: every matched right pixel's point in the camera
//! frame (seed 4.1.1: the frame is on the right lens, so the right pixel's ray is the
//! point's direction and no transform is needed).

use hmctr_stereo::StereoRig;
use hmctr_surface::RangeImage;
use nalgebra::Point3;

use crate::{Disparity, StereoError};

/// The points of `disparity` (from the right image of `rig`) in the camera frame, NaN where
/// there is no disparity (or none above 0: a point at infinity), with the disparity's
/// confidence. The disparity must be of the rig's image size.
pub fn range_image(disparity: &Disparity, rig: &StereoRig) -> Result<RangeImage, StereoError> {
    disparity.check()?;
    let k = &rig.intrinsics;
    if (disparity.width, disparity.height) != (k.width, k.height) {
        return Err(StereoError::SizeMismatch {
            what: "disparity",
            width: disparity.width,
            height: disparity.height,
            expected_width: k.width,
            expected_height: k.height,
        });
    }
    let mut image = RangeImage::empty(disparity.width, disparity.height);
    let pixels = disparity.values.iter().zip(&disparity.confidence);
    let out = image.points.iter_mut().zip(image.confidence.iter_mut());
    for (i, ((&d, &c), (point, confidence))) in pixels.zip(out).enumerate() {
        if d.is_finite() && d > 0.0 {
            let (col, row) = (i % disparity.width, i / disparity.width);
            // Pixel centres: the camera's image coordinates are continuous (crate stereo).
            let p = rig.point_at(col as f64 + 0.5, row as f64 + 0.5, f64::from(d));
            *point = Point3::new(p.x as f32, p.y as f32, p.z as f32);
            *confidence = c;
        }
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disparity_becomes_the_point_on_the_pixel_ray() {
        let rig = StereoRig::bumblebee();
        let k = rig.intrinsics;
        let mut d = Disparity::empty(k.width, k.height);
        let (col, row) = (100, 400);
        d.values[row * k.width + col] = 50.0;
        d.confidence[row * k.width + col] = 0.7;
        d.values[1] = 0.0;
        let image = range_image(&d, &rig).unwrap();
        assert_eq!(image.valid(), 1, "one match; a zero disparity is no range");
        let p = image.at(col, row).unwrap();
        let depth = rig.depth_at(50.0);
        assert!((f64::from(-p.z) - depth).abs() < 1e-5);
        // It projects back onto the pixel centre.
        let (u, v) = k.project(&p.cast::<f64>()).unwrap();
        assert!(
            (u - 100.5).abs() < 1e-3 && (v - 400.5).abs() < 1e-3,
            "{u} {v}"
        );
        assert_eq!(image.confidence[row * k.width + col], 0.7);
        assert_eq!(image.confidence[1], 0.0);
    }

    #[test]
    fn a_disparity_of_another_size_or_malformed_is_an_error() {
        let rig = StereoRig::bumblebee();
        assert!(matches!(
            range_image(&Disparity::empty(320, 240), &rig),
            Err(StereoError::SizeMismatch { .. })
        ));
        let mut d = Disparity::empty(640, 480);
        d.confidence.pop();
        assert!(matches!(
            range_image(&d, &rig),
            Err(StereoError::Malformed { .. })
        ));
    }
}
