//! Scoring a disparity image against ground truth, the Middlebury way (Scharstein & Szeliski
//! 2002; the v3 SDK's "bad" and "invalid"): only pixels with ground truth count; a pixel is
//! bad if it has an estimate more than `threshold` px from the truth, and a hole if it has no
//! estimate. Middlebury v3 ranks by the two together, `bad + holes` ("bad-0.5 % + holes %"
//! for a 0.5 px threshold): a method cannot improve by leaving out the hard pixels.

use crate::{Disparity, StereoError};

/// How an estimate compares with ground truth. Fractions are of the pixels with ground
/// truth (0 if there are none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Pixels with ground truth.
    pub with_truth: usize,
    /// Of those, with an estimate more than the threshold away.
    pub bad: usize,
    /// Of those, without an estimate.
    pub holes: usize,
    pub bad_fraction: f64,
    pub holes_fraction: f64,
    /// Median |estimate − truth| over pixels with both, px (NaN if there are none).
    pub median_error: f64,
}

impl Evaluation {
    /// `bad_fraction + holes_fraction`: the Middlebury ranking figure.
    pub fn bad_or_hole_fraction(&self) -> f64 {
        self.bad_fraction + self.holes_fraction
    }
}

/// Scores `estimate` against `truth` (one disparity per pixel, same size; NaN or infinite
/// where there is no ground truth, as Middlebury's PFM files mark it).
pub fn bad_pixels(
    estimate: &Disparity,
    truth: &[f32],
    threshold_px: f32,
) -> Result<Evaluation, StereoError> {
    estimate.check()?;
    if truth.len() != estimate.values.len() {
        return Err(StereoError::Malformed {
            what: "ground truth",
            len: truth.len(),
            width: estimate.width,
            height: estimate.height,
        });
    }
    let (mut with_truth, mut bad, mut holes) = (0, 0, 0);
    let mut errors = Vec::new();
    for (&d, &t) in estimate.values.iter().zip(truth) {
        if !t.is_finite() {
            continue;
        }
        with_truth += 1;
        if d.is_finite() {
            let error = (d - t).abs();
            bad += usize::from(error > threshold_px);
            errors.push(error);
        } else {
            holes += 1;
        }
    }
    let fraction = |n: usize| {
        if with_truth == 0 {
            0.0
        } else {
            n as f64 / with_truth as f64
        }
    };
    let median_error = if errors.is_empty() {
        f64::NAN
    } else {
        let mid = errors.len() / 2;
        f64::from(*errors.select_nth_unstable_by(mid, f32::total_cmp).1)
    };
    Ok(Evaluation {
        with_truth,
        bad,
        holes,
        bad_fraction: fraction(bad),
        holes_fraction: fraction(holes),
        median_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_and_holes_are_counted_among_pixels_with_truth() {
        let mut d = Disparity::empty(5, 1);
        d.values = vec![10.0, 10.4, 12.0, f32::NAN, 3.0];
        let truth = [10.0, 10.0, 10.0, 10.0, f32::INFINITY];
        let e = bad_pixels(&d, &truth, 0.5).unwrap();
        assert_eq!((e.with_truth, e.bad, e.holes), (4, 1, 1));
        assert_eq!((e.bad_fraction, e.holes_fraction), (0.25, 0.25));
        assert_eq!(e.bad_or_hole_fraction(), 0.5);
        assert!((e.median_error - 0.4).abs() < 1e-6, "of 0, 0.4, 2");
        let none = bad_pixels(&d, &[f32::NAN; 5], 0.5).unwrap();
        assert_eq!((none.with_truth, none.bad_fraction), (0, 0.0));
        assert!(none.median_error.is_nan());
        assert!(bad_pixels(&d, &truth[..4], 0.5).is_err());
    }
}
