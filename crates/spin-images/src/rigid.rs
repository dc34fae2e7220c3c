//! The rigid transform that best maps one point set onto another in least squares
//! (Kabsch; Umeyama 1991 for the reflection case), and the small seeded generator that
//! drives the random choices of matching, so that every run on the same input is the same.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The isometry T minimising Σ |T·model_i − scene_i|²; `None` for fewer than three pairs
/// or points all on one line (the rotation about that line is then free), or non-finite
/// input. Coplanar points are fine: the SVD's reflection is turned back into a rotation.
pub(crate) fn fit(model: &[Point3<f64>], scene: &[Point3<f64>]) -> Option<Isometry3<f64>> {
    let n = model.len();
    if n < 3 || scene.len() != n {
        return None;
    }
    let centroid = |points: &[Point3<f64>]| {
        points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n as f64
    };
    let (cm, cs) = (centroid(model), centroid(scene));
    let h = model.iter().zip(scene).fold(Matrix3::zeros(), |h, (m, s)| {
        h + (m.coords - cm) * (s.coords - cs).transpose()
    });
    if !h.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let (s, v) = (svd.singular_values, v_t.transpose());
    let largest = s.max();
    // Rank 2 at least: the second singular value is not lost in rounding.
    let mut sorted = [s[0], s[1], s[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if !(largest > 0.0 && sorted[1] > largest * 1e-9) {
        return None;
    }
    let d = (v * u.transpose()).determinant().signum();
    // Flip the axis of the smallest singular value (the plane's normal for coplanar points).
    let smallest = (0..3).min_by(|&i, &j| s[i].total_cmp(&s[j])).unwrap_or(2);
    let mut flip = Vector3::repeat(1.0);
    flip[smallest] = d;
    let r = v * Matrix3::from_diagonal(&flip) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cs - rotation * cm;
    Some(Isometry3::from_parts(Translation3::from(t), rotation))
}

/// xorshift64* (Vigna 2016): small, fast, and good enough to pick samples (and for benches
/// that need a seeded sequence).
#[derive(Debug, Clone)]
pub struct XorShift(u64);

impl XorShift {
    pub fn new(seed: u64) -> Self {
        // SplitMix64 of the seed: any seed, 0 included, gives a non-zero, well-mixed state.
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Self((z ^ (z >> 31)) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in 0 … n − 1 (n > 0; the modulo bias is below 2⁻³² for any n here).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// `k` distinct indices of 0 … n − 1 (all of them if k ≥ n), by a partial shuffle.
    pub fn sample(&mut self, n: usize, k: usize) -> Vec<u32> {
        let mut all: Vec<u32> = (0..n as u32).collect();
        let k = k.min(n);
        for i in 0..k {
            let j = i + self.below(n - i);
            all.swap(i, j);
        }
        all.truncate(k);
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 200,
            failure_persistence: None,
            rng_seed: prop::test_runner::RngSeed::Fixed(12),
            ..ProptestConfig::default()
        })]

        /// Any rigid motion of any non-collinear points, coplanar ones included (the case
        /// where a plain SVD solution is a reflection), is recovered.
        #[test]
        fn recovers_the_motion(
            axis_angle in prop::array::uniform3(-3.0f64..3.0),
            translation in prop::array::uniform3(-2.0f64..2.0),
            points in prop::collection::vec(prop::array::uniform3(-0.5f64..0.5), 3..30),
            flat in any::<bool>(),
        ) {
            let truth = Isometry3::new(Vector3::from(translation), Vector3::from(axis_angle));
            let model: Vec<Point3<f64>> = points
                .iter()
                .map(|p| Point3::new(p[0], p[1], if flat { 0.0 } else { p[2] }))
                .collect();
            let centred: Vec<Vector3<f64>> = model.iter().map(|p| p.coords).collect();
            // Skip point sets that are (nearly) on a line: no rotation about it is fixed.
            let spread = centred.iter().flat_map(|a| centred.iter().map(move |b| a.cross(b).norm())).fold(0.0, f64::max);
            prop_assume!(spread > 1e-3);
            let scene: Vec<Point3<f64>> = model.iter().map(|p| truth * p).collect();
            let fit = fit(&model, &scene);
            prop_assert!(fit.is_some());
            let fit = fit.unwrap_or_else(Isometry3::identity);
            // Exact data: only rounding remains, far under a micrometre and a microradian.
            prop_assert!((fit.inverse() * truth).rotation.angle() < 1e-6);
            for p in &model {
                prop_assert!((fit * p - truth * p).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn collinear_or_too_few_points_give_no_pose() {
        let line: Vec<Point3<f64>> = (0..5).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(fit(&line, &line).is_none());
        assert!(fit(&line[..2], &line[..2]).is_none());
        let same = vec![Point3::new(1.0, 2.0, 3.0); 4];
        assert!(fit(&same, &same).is_none());
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 4];
        assert!(fit(&nan, &nan).is_none());
    }

    #[test]
    fn samples_are_distinct_and_in_range() {
        let mut rng = XorShift::new(0);
        for (n, k) in [(0, 3), (5, 5), (5, 9), (1000, 10)] {
            let mut s = rng.sample(n, k);
            assert_eq!(s.len(), k.min(n));
            assert!(s.iter().all(|&i| (i as usize) < n));
            s.sort_unstable();
            s.dedup();
            assert_eq!(s.len(), k.min(n));
        }
        // The same seed gives the same sequence; another seed another one.
        let draw = |seed| {
            let mut r = XorShift::new(seed);
            (0..4).map(|_| r.next_u64()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
    }
}
