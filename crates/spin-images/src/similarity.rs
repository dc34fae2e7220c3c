//! Comparing spin images (Johnson & Hebert 1999). The linear correlation R of two
//! images is taken over their overlap only, the bins where both have data, so that clutter
//! in a scene image and occlusion in either do not count against a match. A correlation over
//! few bins is less trustworthy, so images are ranked by the confidence
//!
//!   C = atanh(R)² − λ / (N − 3),
//!
//! atanh(R) being about normal with variance 1/(N − 3) for N bins; λ weighs that variance
//! against the correlation.
//!
//! Which model points a scene point corresponds to is J&H's outlier test: among the
//! confidences of one scene image against every model image, the matches are the extreme
//! upper outliers, above the upper fourth plus three fourth-spreads.

use crate::spin::SpinImage;

/// How alike two spin images are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Linear correlation over the overlap, in [−1, 1].
    pub correlation: f32,
    /// Bins where both images have data.
    pub overlap: usize,
    /// C = atanh(R)² − λ / (N − 3); `f32::NEG_INFINITY` for R ≤ 0 (unlike shapes: atanh(R)²
    /// alone would rank a strong anti-correlation high).
    pub confidence: f32,
}

/// Correlations are clamped below 1 so that identical images keep a finite confidence
/// (atanh(1 − 1e-6)² ≈ 52, far above anything the outlier test meets).
const MAX_CORRELATION: f64 = 1.0 - 1e-6;

/// The similarity of `a` and `b`, `None` if they are of different sizes or overlap in fewer
/// than 4 bins or either is constant over the overlap (no correlation is defined).
pub fn similarity(a: &SpinImage, b: &SpinImage, lambda: f32) -> Option<Similarity> {
    if a.width() != b.width() {
        return None;
    }
    similarity_of(a.bins(), b.bins(), lambda)
}

pub(crate) fn similarity_of(a: &[f32], b: &[f32], lambda: f32) -> Option<Similarity> {
    over_pairs(a.iter().copied().zip(b.iter().copied()), lambda)
}

/// An image as its bins with data: most of a spin image is empty, and the overlap with
/// another image can only be among these.
pub(crate) struct Sparse {
    bins: Vec<(u16, f32)>,
}

impl Sparse {
    pub fn new(dense: &[f32]) -> Self {
        let bins = dense.iter().enumerate().filter(|(_, &x)| x != 0.0);
        Self {
            bins: bins.map(|(i, &x)| (i as u16, x)).collect(),
        }
    }

    /// The similarity of this image and `dense` (of the same width), as
    /// [`similarity_of`] gives it.
    pub fn similarity(&self, dense: &[f32], lambda: f32) -> Option<Similarity> {
        let pairs = self
            .bins
            .iter()
            .filter_map(|&(i, x)| dense.get(i as usize).map(|&y| (x, y)));
        over_pairs(pairs, lambda)
    }
}

/// Correlation and confidence over the pairs of bins where both have data.
fn over_pairs(pairs: impl Iterator<Item = (f32, f32)>, lambda: f32) -> Option<Similarity> {
    let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0usize, 0f64, 0f64, 0f64, 0f64, 0f64);
    for (x, y) in pairs {
        if x != 0.0 && y != 0.0 {
            let (x, y) = (x as f64, y as f64);
            n += 1;
            sa += x;
            sb += y;
            saa += x * x;
            sbb += y * y;
            sab += x * y;
        }
    }
    if n < 4 {
        return None;
    }
    let nf = n as f64;
    let var = (nf * saa - sa * sa) * (nf * sbb - sb * sb);
    if var.is_nan() || var <= 0.0 {
        return None;
    }
    let r = ((nf * sab - sa * sb) / var.sqrt()).clamp(-1.0, MAX_CORRELATION);
    let confidence = if r > 0.0 {
        r.atanh().powi(2) - lambda as f64 / (nf - 3.0)
    } else {
        f64::NEG_INFINITY
    };
    Some(Similarity {
        correlation: r as f32,
        overlap: n,
        confidence: confidence as f32,
    })
}

/// Values from which fourths are estimated at most: a fourth of a few thousand similarities
/// is known to a few percent of the spread from 1024 of them, at a quarter of the cost.
const FOURTHS_SAMPLE: usize = 1024;

/// The lower and upper fourths (quartiles) of the finite `values`, from an evenly strided
/// subset of at most 1024 of them; `None` for fewer than 4.
pub(crate) fn fourths(values: &[f32]) -> Option<(f32, f32)> {
    let stride = values.len().div_ceil(FOURTHS_SAMPLE).max(1);
    let mut finite: Vec<f32> = values
        .iter()
        .step_by(stride)
        .copied()
        .filter(|c| c.is_finite())
        .collect();
    if finite.len() < 4 {
        return None;
    }
    let at = |q: f32| ((finite.len() - 1) as f32 * q).round() as usize;
    let (low, high) = (at(0.25), at(0.75));
    let (_, &mut lower, above) = finite.select_nth_unstable_by(low, f32::total_cmp);
    // The upper fourth is among the values above the lower one: select only there.
    let upper = if high > low {
        *above
            .select_nth_unstable_by(high - low - 1, f32::total_cmp)
            .1
    } else {
        lower
    };
    Some((lower, upper))
}

/// J&H's bound for an extreme upper outlier: the upper fourth plus three fourth-spreads.
pub(crate) fn outlier_bound(lower: f32, upper: f32) -> f32 {
    upper + 3.0 * (upper - lower)
}

/// The indices of the extreme upper outliers of `confidences` (J&H's test), best first, at
/// most `k` of them. Non-finite confidences take no part.
pub(crate) fn upper_outliers(confidences: &[f32], k: usize) -> Vec<usize> {
    let Some((lower, upper)) = fourths(confidences) else {
        return Vec::new();
    };
    let bound = outlier_bound(lower, upper);
    let mut outliers: Vec<usize> = (0..confidences.len())
        .filter(|&i| confidences[i] > bound)
        .collect();
    outliers.sort_unstable_by(|&i, &j| confidences[j].total_cmp(&confidences[i]));
    outliers.truncate(k);
    outliers
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pearson's correlation the plain way, over the bins where both have data.
    fn pearson(a: &[f32], b: &[f32]) -> f64 {
        let pairs: Vec<(f64, f64)> = a
            .iter()
            .zip(b)
            .filter(|(x, y)| **x != 0.0 && **y != 0.0)
            .map(|(&x, &y)| (x as f64, y as f64))
            .collect();
        let n = pairs.len() as f64;
        let (ma, mb) = pairs
            .iter()
            .fold((0.0, 0.0), |s, p| (s.0 + p.0 / n, s.1 + p.1 / n));
        let cov: f64 = pairs.iter().map(|p| (p.0 - ma) * (p.1 - mb)).sum();
        let va: f64 = pairs.iter().map(|p| (p.0 - ma).powi(2)).sum();
        let vb: f64 = pairs.iter().map(|p| (p.1 - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn correlation_over_the_overlap_and_its_confidence() {
        // Bins empty in either image (clutter, occlusion) take no part.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 0.0, 9.0, 0.0];
        let b = [2.0, 4.5, 5.5, 8.0, 9.0, 7.0, 0.0, 0.0];
        let s = similarity_of(&a, &b, 3.0).expect("5 bins overlap");
        assert_eq!(s.overlap, 5);
        let r = pearson(&a, &b);
        assert!((s.correlation as f64 - r).abs() < 1e-6);
        let c = r.atanh().powi(2) - 3.0 / (5.0 - 3.0);
        assert!((s.confidence as f64 - c).abs() < 1e-5);
        assert_eq!(Sparse::new(&a).similarity(&b, 3.0), Some(s));
        // Scale does not matter; anti-correlation is no likeness at all.
        let scaled: Vec<f32> = a.iter().map(|x| 3.0 * x).collect();
        assert!(
            similarity_of(&a, &scaled, 3.0)
                .expect("overlap")
                .correlation
                > 0.99999
        );
        let reversed = [5.0, 4.0, 3.0, 2.0, 1.0, 0.0, 0.0, 0.0];
        let s = similarity_of(&a, &reversed, 3.0).expect("overlap");
        assert!(s.correlation < -0.9999 && s.confidence == f32::NEG_INFINITY);
        // Fewer than 4 bins in common, or a constant image: no correlation defined.
        assert!(similarity_of(&a, &[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3.0).is_none());
        assert!(similarity_of(&a, &[2.0; 8], 3.0).is_none());
    }

    #[test]
    fn extreme_outliers_only() {
        // Fourths 1 and 2 (spread 1): the bound is 2 + 3·1 = 5.
        let mut values = vec![1.0; 10];
        values.extend([2.0; 10]);
        values.extend([30.0, 4.9, 50.0, 10.0, f32::NEG_INFINITY, f32::NAN]);
        assert_eq!(upper_outliers(&values, 5), vec![22, 20, 23]);
        assert_eq!(upper_outliers(&values, 1), vec![22]);
        assert!(upper_outliers(&[1.0, 2.0, 50.0], 5).is_empty());
    }
}
