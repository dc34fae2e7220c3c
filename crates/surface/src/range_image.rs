//! An organised point cloud: one 3-D point (or none) per pixel of a camera's image.

use nalgebra::Point3;

/// Points in the sensor's frame, row-major, one per pixel; a pixel with no range has NaN
/// coordinates. `confidence` is in [0, 1] per pixel (0 where there is no range).
///
/// The sensor sits at the frame's origin: meshing orients normals towards it and fusion casts
/// its rays from it, so neither needs a camera model.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeImage {
    pub width: usize,
    pub height: usize,
    pub points: Vec<Point3<f32>>,
    pub confidence: Vec<f32>,
}

/// Why a range image cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RangeImageError {
    #[error("a {width} × {height} range image has too many pixels to address")]
    TooLarge { width: usize, height: usize },
    #[error(
        "a {width} × {height} range image needs {} points and confidences, has {points} and {confidence}",
        width * height
    )]
    BufferSize {
        width: usize,
        height: usize,
        points: usize,
        confidence: usize,
    },
}

impl RangeImage {
    /// An image with no range anywhere.
    pub fn empty(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            points: vec![Point3::new(f32::NAN, f32::NAN, f32::NAN); width * height],
            confidence: vec![0.0; width * height],
        }
    }

    /// Whether the buffers hold exactly one point and one confidence per pixel.
    pub fn check(&self) -> Result<(), RangeImageError> {
        let (width, height) = (self.width, self.height);
        let pixels = width
            .checked_mul(height)
            .ok_or(RangeImageError::TooLarge { width, height })?;
        if self.points.len() != pixels || self.confidence.len() != pixels {
            return Err(RangeImageError::BufferSize {
                width,
                height,
                points: self.points.len(),
                confidence: self.confidence.len(),
            });
        }
        Ok(())
    }

    /// The point at pixel (`col`, `row`), if it has a range (and the buffer has the pixel).
    pub fn at(&self, col: usize, row: usize) -> Option<Point3<f32>> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let p = *self.points.get(row * self.width + col)?;
        (p.x.is_finite() && p.y.is_finite() && p.z.is_finite()).then_some(p)
    }

    /// Pixels with a range.
    pub fn valid(&self) -> usize {
        self.points
            .iter()
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_names_the_buffer_that_does_not_fit() {
        assert_eq!(RangeImage::empty(4, 3).check(), Ok(()));
        assert_eq!(RangeImage::empty(0, 0).check(), Ok(()));
        let mut short = RangeImage::empty(4, 3);
        short.confidence.pop();
        assert_eq!(
            short.check(),
            Err(RangeImageError::BufferSize {
                width: 4,
                height: 3,
                points: 12,
                confidence: 11
            })
        );
        // A short buffer has no point at the missing pixel rather than a panic.
        short.points.truncate(5);
        assert_eq!(short.at(3, 2), None);
        let huge = RangeImage {
            width: usize::MAX,
            height: 2,
            points: vec![],
            confidence: vec![],
        };
        assert!(matches!(
            huge.check(),
            Err(RangeImageError::TooLarge { .. })
        ));
    }
}
