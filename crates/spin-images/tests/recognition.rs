//! Finding the test tee, and a pipe, in scenes built with known poses.
//!
//! Error bounds: with 1 mm noise the pose errors measured are about 0.2° and 0.3 mm (mean
//! displacement of the model's points). The bounds, 1° and 2 mm (0.4 of the 5 mm mesh
//! resolution), are what a cutting plan tolerates; any wrong pose (a turn onto a symmetry,
//! a slide along a pipe) is off by centimetres or tens of degrees.

mod common;

use std::sync::OnceLock;

use common::*;
use hmctr_spin_images::{add_s, find, LibraryConfig, Match, MatchConfig, SpinLibrary};
use hmctr_surface::Mesh;
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;

const MAX_ROTATION_DEG: f64 = 1.0;
const MAX_ADD_M: f64 = 0.002;
const NOISE_M: f32 = 0.001;

fn tee_library() -> &'static (Mesh, SpinLibrary) {
    static LIBRARY: OnceLock<(Mesh, SpinLibrary)> = OnceLock::new();
    LIBRARY.get_or_init(|| {
        let model = tee(RESOLUTION);
        let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
        (model, library)
    })
}

/// Mean distance between the model's points placed by the two poses, m (ADD).
fn add(model: &Mesh, truth: &Isometry3<f64>, estimate: &Isometry3<f64>) -> f64 {
    let sum: f64 = model
        .vertices
        .iter()
        .map(|p| (truth * p.cast::<f64>() - estimate * p.cast::<f64>()).norm())
        .sum();
    sum / model.vertices.len() as f64
}

/// Whether `found` is the instance at `truth`, within the bounds.
fn is_at(model: &Mesh, found: &Match, truth: &Isometry3<f64>) -> bool {
    let (rotation, _) = pose_error(&found.pose, truth);
    rotation.to_degrees() < MAX_ROTATION_DEG && add(model, truth, &found.pose) < MAX_ADD_M
}

fn describe(model: &Mesh, found: &[Match], truth: &Isometry3<f64>) -> String {
    found
        .iter()
        .map(|m| {
            let (rotation, _) = pose_error(&m.pose, truth);
            format!(
                "[{:.2}° ADD {:.1} mm rms {:.2} mm overlap {:.2}]",
                rotation.to_degrees(),
                add(model, truth, &m.pose) * 1e3,
                m.rms_m * 1e3,
                m.overlap
            )
        })
        .collect()
}

/// The tee at `truth`, cut by a plane across `(0, ±cos θ, −sin θ)` in its own frame, θ in
/// [0, 45°], so that 60 % of it remains. Those planes run along the run's axis and keep
/// the branch's root: both run ends stay in view, and with the branch their unequal
/// lengths, which tell the tee from its turn about the branch. (Cut the branch away and
/// what remains is a pipe, whose pose no data can fix.)
fn partial_tee(truth: &Isometry3<f64>, theta: f32, side: f32, seed: u64) -> Mesh {
    let (model, _) = tee_library();
    let cut = Vector3::new(0.0, side * theta.cos(), -theta.sin());
    let part = keep_fraction(model, &cut, 0.6);
    noisy(&transform(&part, truth), NOISE_M, seed)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 8,
        failure_persistence: None,
        rng_seed: prop::test_runner::RngSeed::Fixed(41),
        ..ProptestConfig::default()
    })]

    /// Any rotation and translation, 1 mm of noise, 60 % of the tee in view: one match, at
    /// the true pose.
    #[test]
    fn the_tee_is_found_in_any_pose(
        axis in prop::array::uniform3(-1.0f64..1.0),
        angle in 0.0f64..std::f64::consts::PI,
        translation in prop::array::uniform3(-1.5f64..1.5),
        theta in 0.0f32..0.78,
        side in prop::sample::select(vec![-1.0f32, 1.0]),
        seed in any::<u64>(),
    ) {
        let axis = Vector3::from(axis);
        prop_assume!(axis.norm() > 0.1);
        let truth = pose(axis.normalize() * angle, translation.into());
        let (model, library) = tee_library();
        let scene = partial_tee(&truth, theta, side, seed);
        let found = find(library, model, &scene, &MatchConfig::default()).expect("a search");
        prop_assert_eq!(found.len(), 1, "{}", describe(model, &found, &truth));
        prop_assert!(is_at(model, &found[0], &truth), "{}", describe(model, &found, &truth));
        // About 60 % of the model's points are on the scene.
        prop_assert!((found[0].overlap - 0.6).abs() < 0.1, "{}", found[0].overlap);
    }
}

#[test]
fn the_tee_is_found_in_one_view() {
    let (model, library) = tee_library();
    // What one sensor sees: the side facing it, about half the surface.
    for (i, eye) in [Point3::new(1.5, 0.5, 1.0), Point3::new(-0.4, -1.2, 0.9)]
        .iter()
        .enumerate()
    {
        let truth = pose(Vector3::new(0.2, -0.4, 0.9), Vector3::new(0.1, -0.05, 0.2));
        let scene = noisy(&view(&transform(model, &truth), eye), NOISE_M, i as u64);
        let found = find(library, model, &scene, &MatchConfig::default()).expect("a search");
        assert_eq!(found.len(), 1, "{}", describe(model, &found, &truth));
        assert!(
            is_at(model, &found[0], &truth),
            "{}",
            describe(model, &found, &truth)
        );
    }
}

/// A floor, a box, a ball and a pipe of another size around the tee.
fn cluttered(instances: &[Mesh], seed: u64) -> Mesh {
    let mut parts = instances.to_vec();
    parts.push(noisy(&clutter(RESOLUTION), NOISE_M, seed));
    merge(&parts)
}

#[test]
fn the_tee_is_found_in_clutter_and_nothing_else_is() {
    // The scene is eighteen times the tee's points; 2000 of them are spun, some 110 on it.
    // Recognition is a search: we ask for at least 5 of these 6 scenes, and never a wrong
    // instance.
    let (model, library) = tee_library();
    let mut recognised = 0;
    for case in 0..6u64 {
        let angle = 0.9 * case as f64;
        let truth = pose(
            Vector3::new(angle.cos(), angle.sin(), 0.5).normalize() * (0.5 + 0.4 * case as f64),
            Vector3::new(0.03 * case as f64, -0.02, 0.01),
        );
        let scene = cluttered(&[partial_tee(&truth, 0.3, 1.0, case)], 100 + case);
        let found = find(library, model, &scene, &MatchConfig::default()).expect("a search");
        assert!(
            found.len() <= 1,
            "case {case}: {}",
            describe(model, &found, &truth)
        );
        if let Some(m) = found.first() {
            assert!(
                is_at(model, m, &truth),
                "case {case}: {}",
                describe(model, &found, &truth)
            );
            recognised += 1;
        }
    }
    assert!(recognised >= 5, "{recognised} of 6");
}

#[test]
fn no_tee_is_found_where_there_is_none() {
    let (model, library) = tee_library();
    // Clutter alone, with a pipe of the run's own radius among it.
    let pipe = transform(
        &cylinder(RUN_RADIUS, 0.3, RESOLUTION),
        &pose(Vector3::new(0.0, 1.2, 0.0), Vector3::new(-0.1, 0.0, 0.0)),
    );
    let scene = cluttered(&[noisy(&pipe, NOISE_M, 5)], 6);
    let found = find(library, model, &scene, &MatchConfig::default()).expect("a search");
    assert!(
        found.is_empty(),
        "{}",
        describe(model, &found, &Isometry3::identity())
    );
}

#[test]
fn two_tees_are_both_found() {
    let (model, library) = tee_library();
    let truths = [
        pose(Vector3::new(0.3, 0.2, -0.4), Vector3::new(-0.25, 0.1, 0.0)),
        pose(Vector3::new(-1.2, 0.8, 2.0), Vector3::new(0.3, 0.15, 0.1)),
    ];
    let scene = merge(&[
        partial_tee(&truths[0], 0.2, 1.0, 1),
        partial_tee(&truths[1], 0.5, -1.0, 2),
        noisy(
            &transform(
                &plane(1.2, 1.0, RESOLUTION * 1.5),
                &pose(Vector3::zeros(), Vector3::new(0.0, 0.0, -0.3)),
            ),
            NOISE_M,
            3,
        ),
    ]);
    let found = find(library, model, &scene, &MatchConfig::default()).expect("a search");
    assert_eq!(
        found.len(),
        2,
        "{} / {}",
        describe(model, &found, &truths[0]),
        describe(model, &found, &truths[1])
    );
    for truth in &truths {
        assert_eq!(
            found.iter().filter(|m| is_at(model, m, truth)).count(),
            1,
            "{}",
            describe(model, &found, truth)
        );
    }
    // Best first.
    assert!(found[0].score >= found[1].score);
}

#[test]
fn a_pipe_is_found_up_to_its_symmetry() {
    // A straight pipe turns about its axis onto itself: the rotation found may be any of
    // those, so the pose is judged by ADD-S, the mean distance of each placed model point
    // to the nearest point of the model at the true pose.
    let model = cylinder(RUN_RADIUS, 0.25, RESOLUTION);
    let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
    let truth = pose(Vector3::new(1.1, -0.3, 0.4), Vector3::new(0.2, 0.4, -0.1));
    let scene = noisy(
        &view(&transform(&model, &truth), &Point3::new(0.0, 1.0, 1.0)),
        NOISE_M,
        9,
    );
    let found = find(&library, &model, &scene, &MatchConfig::default()).expect("a search");
    assert_eq!(found.len(), 1);
    let add_s = add_s(&model, &truth, &found[0].pose).expect("a model");
    // Half the resolution of sampling offset, plus the pose error: 2 mm as above.
    assert!(add_s < MAX_ADD_M, "ADD-S {:.2} mm", add_s * 1e3);
}

#[test]
fn add_s_forgives_a_symmetry_and_nothing_else() {
    let pipe = cylinder(RUN_RADIUS, 0.25, RESOLUTION);
    let truth = pose(Vector3::new(0.3, 0.2, 0.1), Vector3::new(0.5, 0.0, 1.0));
    // A turn about the pipe's axis (z in its own frame) by a fraction of a sample step:
    // ADD-S is at most the offset between neighbouring samples; ADD is the whole arc.
    let turned = truth * pose(Vector3::new(0.0, 0.0, 0.5), Vector3::zeros());
    let offset = add_s(&pipe, &truth, &turned).expect("a model");
    assert!(offset < RESOLUTION as f64 / 2.0, "{offset}");
    assert!(add(&pipe, &truth, &turned) > 0.02);
    // A slide across the axis is an error either way.
    let moved = truth * pose(Vector3::zeros(), Vector3::new(0.01, 0.0, 0.0));
    let error = add_s(&pipe, &truth, &moved).expect("a model");
    assert!(error > 0.004, "{error}");
    assert_eq!(add_s(&Mesh::default(), &truth, &moved), None);
}

#[test]
fn the_same_input_gives_the_same_match_on_any_number_of_threads() {
    let (model, library) = tee_library();
    let truth = pose(Vector3::new(-0.5, 0.3, 0.2), Vector3::new(0.0, 0.1, -0.2));
    let scene = partial_tee(&truth, 0.4, -1.0, 8);
    let on = |threads| {
        let config = MatchConfig {
            threads,
            ..MatchConfig::default()
        };
        find(library, model, &scene, &config).expect("a search")
    };
    let one = on(1);
    assert_eq!(one.len(), 1);
    assert_eq!(one, on(3));
}
