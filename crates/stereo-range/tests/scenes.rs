//! The matcher on rendered scenes with exact ground truth (`truth::Truth`, ray casting from
//! the right lens): a fronto-parallel plane, a slanted one and the mock-up from the sensor
//! head. The simulator adds its sensor noise (sd 1 grey level), so the tolerances below
//! are for noisy images, not for exact ones.

use hmctr_scene::Scene;
use hmctr_stereo::{camera_looking_at, SimCamera, SimConfig, StereoRig};
use hmctr_stereo_range::truth::Truth;
use hmctr_stereo_range::{bad_pixels, range_image, Disparity, Matcher, Paths, SgmConfig};
use nalgebra::{Isometry3, Point3, Vector3};

/// A rendered pair with its truth.
struct View {
    left: Vec<u8>,
    right: Vec<u8>,
    truth: Truth,
}

fn render(scene: &Scene, pose: &Isometry3<f64>) -> View {
    let camera = SimCamera::new(scene.clone(), SimConfig::default());
    let rig = camera.config().rig;
    let n = rig.intrinsics.pixels();
    let (mut left, mut right) = (vec![0; n], vec![0; n]);
    camera.render(pose, 0, &mut left, &mut right).unwrap();
    let truth = Truth::render(scene, &rig, pose, camera.config().max_range);
    View { left, right, truth }
}

fn matcher(config: SgmConfig) -> Matcher {
    Matcher::new(config, 640, 480).unwrap()
}

/// Looking along world +x from 1 m up, world z up.
fn along_x() -> Isometry3<f64> {
    camera_looking_at(
        &Point3::new(0.0, 0.0, 1.0),
        &Point3::new(1.0, 0.0, 1.0),
        &Vector3::z(),
    )
}

/// A plane through (2 m, 0, 1 m) with `normal` (mm in the file), noise-textured like the
/// mock-up's walls.
fn plane(normal: [f64; 3]) -> Scene {
    let text = format!(
        "version = 1\n[[surface]]\nname = \"wall\"\nshape = \"plane\"\npoint = [2000, 0, 1000]\n\
         normal = {normal:?}\n\
         texture = {{ kind = \"noise\", scale = 8, mean = 0.5, amplitude = 0.35, seed = 2 }}\n"
    );
    Scene::parse(&text, "plane").unwrap()
}

fn mockup() -> Scene {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scene/mockup.toml"
    );
    Scene::load(path).unwrap()
}

/// The sensor head about 1.3 m up, looking at the table with the pipes about 2 m away.
fn head_pose() -> Isometry3<f64> {
    camera_looking_at(
        &Point3::new(-0.3, 0.0, 1.3),
        &Point3::new(1.55, 0.0, 1.0),
        &Vector3::z(),
    )
}

#[test]
fn a_fronto_parallel_plane_is_matched_to_hundredths_of_a_pixel() {
    let view = render(&plane([-1.0, 0.0, 0.0]), &along_x());
    let rig = StereoRig::bumblebee();
    let config = SgmConfig::for_depths(&rig, 1.0, 4.0).unwrap();
    let d = matcher(config)
        .compute(&view.left, &view.right)
        .unwrap()
        .clone();
    let truth = view.truth.non_occluded();
    let e = bad_pixels(&d, &truth, 1.0).unwrap();
    // Every seen pixel is 2 m away: 50.96 px.
    let expected = rig.disparity_at(1.0 * 2.0) as f32;
    assert!(truth
        .iter()
        .flatten_finite()
        .all(|t| (t - expected).abs() < 1e-3));
    // Noise of 1 grey level on a texture of tens of levels per pixel, 45 pixels in the
    // refinement window: the median error is about 0.01 px (three times that allowed).
    assert!(e.median_error < 0.03, "median error {} px", e.median_error);
    assert!(e.bad_fraction < 0.005, "bad-1 {}", e.bad_fraction);
    assert!(e.holes_fraction < 0.03, "holes {}", e.holes_fraction);
    // Without the refinement, the parabola on the census costs alone is still well under
    // a quarter pixel (about 0.05 px; twice that allowed).
    let parabola = SgmConfig {
        refine: false,
        ..config
    };
    let d = matcher(parabola)
        .compute(&view.left, &view.right)
        .unwrap()
        .clone();
    let coarse = bad_pixels(&d, &truth, 1.0).unwrap();
    assert!(coarse.median_error < 0.1, "{}", coarse.median_error);
    assert!(coarse.median_error > e.median_error, "the refinement helps");
}

#[test]
fn a_slanted_plane_is_matched_across_its_disparity_ramp() {
    // Turned 50° about the vertical: depth grows from the left edge to the right one
    // (disparities 69 … 28 px).
    let normal = [-50f64.to_radians().cos(), 50f64.to_radians().sin(), 0.0];
    let view = render(&plane(normal), &along_x());
    let truth = view.truth.non_occluded();
    let known: Vec<f32> = truth.iter().flatten_finite().collect();
    let (lo, hi) = known
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    assert!(lo < 30.0 && hi > 65.0, "a ramp: {lo} … {hi}");
    let d = matcher(SgmConfig::default())
        .compute(&view.left, &view.right)
        .unwrap()
        .clone();
    let e = bad_pixels(&d, &truth, 1.0).unwrap();
    // The texture is foreshortened up to 2.5 times across the ramp, and the window sees a
    // disparity gradient of 0.1 px per column: looser than the fronto-parallel plane.
    assert!(e.median_error < 0.15, "median error {} px", e.median_error);
    assert!(e.bad_fraction < 0.01, "bad-1 {}", e.bad_fraction);
    assert!(e.holes_fraction < 0.05, "holes {}", e.holes_fraction);
}

#[test]
fn the_mockup_from_the_sensor_head() {
    let view = render(&mockup(), &head_pose());
    let truth = view.truth.non_occluded();
    let mut m = matcher(SgmConfig::default());
    let d = m.compute(&view.left, &view.right).unwrap().clone();
    // Middlebury's non-occluded bad-1: pipes, table, walls and floor. The holes are mostly
    // the grid panel's blank paper and the floor's uniform checker squares, where there is
    // nothing to match.
    let e = bad_pixels(&d, &truth, 1.0).unwrap();
    assert!(e.bad_fraction < 0.03, "bad-1 {}", e.bad_fraction);
    assert!(e.holes_fraction < 0.3, "holes {}", e.holes_fraction);

    // Occlusion borders: right pixels whose point the left lens cannot see (behind the
    // pipes, the table edge), but inside its view. The left–right check rejects most
    // of what would be matched there; without it more than half get a (wrong) disparity.
    let rig = StereoRig::bumblebee();
    let occluded: Vec<usize> = (0..truth.len())
        .filter(|&i| {
            let t = view.truth.disparity[i];
            let col = (i % 640) as f32;
            !view.truth.seen_by_left[i] && t.is_finite() && col + t + 1.0 < 640.0
        })
        .collect();
    assert!(occluded.len() > 2000, "{} occluded pixels", occluded.len());
    let matched = |d: &Disparity| {
        let n = occluded
            .iter()
            .filter(|&&i| d.values[i].is_finite())
            .count();
        n as f64 / occluded.len() as f64
    };
    let unchecked = SgmConfig {
        max_lr_difference: None,
        speckle_size: 0,
        ..SgmConfig::default()
    };
    let without = matched(matcher(unchecked).compute(&view.left, &view.right).unwrap());
    let with = matched(&d);
    assert!(
        with < 0.25 && without > 0.5,
        "matched {with} with the check, {without} without"
    );

    // The range image: each matched point within the depth error of one pixel of
    // disparity, z²/(f·B), of the truth, for all but the bad-1 pixels.
    let points = range_image(&d, &rig).unwrap();
    let (mut near, mut total) = (0, 0);
    for (i, p) in points.points.iter().enumerate() {
        let t = f64::from(truth[i]);
        if !(p.z.is_finite() && t.is_finite()) {
            continue;
        }
        total += 1;
        let depth = rig.depth_at(t);
        let tolerance = depth * depth / (rig.intrinsics.fx * rig.baseline);
        near += usize::from((f64::from(-p.z) - depth).abs() <= tolerance);
        assert_eq!(points.confidence[i], d.confidence[i]);
    }
    assert!(total > 200_000, "{total} points");
    assert!(
        near as f64 > 0.97 * total as f64,
        "{near} of {total} within"
    );

    // Two threads cut the image into bands whose paths start above them: almost every
    // pixel is as on one thread.
    let two = SgmConfig {
        threads: 2,
        ..SgmConfig::default()
    };
    let banded = matcher(two)
        .compute(&view.left, &view.right)
        .unwrap()
        .clone();
    let same = d
        .values
        .iter()
        .zip(&banded.values)
        .filter(|(a, b)| (a.is_nan() && b.is_nan()) || (*a - *b).abs() < 1e-4)
        .count();
    assert!(
        same as f64 > 0.995 * d.values.len() as f64,
        "{same} the same"
    );
}

#[test]
fn five_and_eight_paths_match_the_mockup_too() {
    let view = render(&mockup(), &head_pose());
    let truth = view.truth.non_occluded();
    for paths in [Paths::Five, Paths::Eight] {
        let config = SgmConfig {
            paths,
            ..SgmConfig::default()
        };
        let d = matcher(config)
            .compute(&view.left, &view.right)
            .unwrap()
            .clone();
        let e = bad_pixels(&d, &truth, 1.0).unwrap();
        // The penalties are tuned for three paths; five sum more of them and smooth a
        // little more over the table's slope (2.7 % here, eight 1.3 %).
        assert!(e.bad_fraction < 0.04, "{paths:?}: bad-1 {}", e.bad_fraction);
        assert!(
            e.holes_fraction < 0.3,
            "{paths:?}: holes {}",
            e.holes_fraction
        );
    }
}

/// Finite values of a slice of f32.
trait FiniteValues {
    fn flatten_finite(self) -> impl Iterator<Item = f32>;
}

impl<'a, I: Iterator<Item = &'a f32>> FiniteValues for I {
    fn flatten_finite(self) -> impl Iterator<Item = f32> {
        self.copied().filter(|v| v.is_finite())
    }
}
