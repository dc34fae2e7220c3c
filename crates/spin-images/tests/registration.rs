//! Registering two overlapping views of one scene, each in its own sensor frame.
//!
//! Bounds as in recognition: 1° and 2 mm of mean displacement of the source's points (0.4
//! of the mesh resolution); the errors measured are a tenth of that.

mod common;

use std::sync::OnceLock;

use common::*;
use hmctr_spin_images::{register, Match, MatchConfig};
use hmctr_surface::Mesh;
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;

/// Two views of a tee, a box and a ball, in the world frame: from the right and from the
/// left, each cut to its own side, so they share about two thirds of their points.
fn views() -> &'static (Mesh, Mesh) {
    static VIEWS: OnceLock<(Mesh, Mesh)> = OnceLock::new();
    VIEWS.get_or_init(|| {
        let world = merge(&[
            tee(RESOLUTION),
            transform(
                &cuboid(Vector3::new(0.12, 0.1, 0.08), RESOLUTION),
                &pose(Vector3::new(0.0, 0.0, 0.5), Vector3::new(0.1, 0.2, -0.05)),
            ),
            transform(
                &sphere(0.06, RESOLUTION),
                &pose(Vector3::zeros(), Vector3::new(-0.15, -0.2, 0.0)),
            ),
        ]);
        let right = crop(&view(&world, &Point3::new(0.3, -0.6, 0.6)), |p, _| {
            p.x < 0.12
        });
        let left = crop(&view(&world, &Point3::new(-0.3, -0.6, 0.5)), |p, _| {
            p.x > -0.08
        });
        (noisy(&right, 0.001, 1), noisy(&left, 0.001, 2))
    })
}

/// Mean distance between the source's points placed by the two poses, m.
fn add(source: &Mesh, truth: &Isometry3<f64>, estimate: &Isometry3<f64>) -> f64 {
    let sum: f64 = source
        .vertices
        .iter()
        .map(|p| (truth * p.cast::<f64>() - estimate * p.cast::<f64>()).norm())
        .sum();
    sum / source.vertices.len() as f64
}

fn assert_at(source: &Mesh, found: &Match, truth: &Isometry3<f64>) {
    let (rotation, _) = pose_error(&found.pose, truth);
    let add = add(source, truth, &found.pose);
    assert!(
        rotation.to_degrees() < 1.0 && add < 0.002,
        "{:.2}° ADD {:.2} mm rms {:.2} mm overlap {:.2}",
        rotation.to_degrees(),
        add * 1e3,
        found.rms_m * 1e3,
        found.overlap
    );
}

/// The left view moved into a sensor frame by `sensor`, and the pose that brings it back.
fn source_in(sensor: &Isometry3<f64>) -> (Mesh, Isometry3<f64>) {
    let (_, left) = views();
    (transform(left, sensor), sensor.inverse())
}

#[test]
fn views_register_from_a_rough_guess() {
    let (right, _) = views();
    let (source, truth) = source_in(&pose(
        Vector3::new(0.4, -1.0, 0.3),
        Vector3::new(0.2, 0.5, 1.4),
    ));
    // The head's frames are good to a few degrees and centimetres.
    let guess = truth
        * pose(
            Vector3::new(0.03, -0.02, 0.04),
            Vector3::new(0.01, -0.01, 0.015),
        );
    let found = register(&source, right, Some(guess), &MatchConfig::default())
        .expect("a search")
        .expect("a match");
    assert_at(&source, &found, &truth);
    assert_eq!(found.correspondences, 0);
    // Two thirds of the left view is in the right one.
    assert!(found.overlap > 0.5, "{}", found.overlap);
}

#[test]
fn a_guess_far_off_is_refused() {
    let (right, _) = views();
    let (source, truth) = source_in(&pose(
        Vector3::new(0.4, -1.0, 0.3),
        Vector3::new(0.2, 0.5, 1.4),
    ));
    // 40° and 30 cm off: ICP has nothing near to pull on and does not guess.
    let guess = truth * pose(Vector3::new(0.0, 0.7, 0.0), Vector3::new(0.3, 0.0, 0.0));
    let found = register(&source, right, Some(guess), &MatchConfig::default()).expect("a search");
    assert!(found.is_none(), "{found:?}");
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 4,
        failure_persistence: None,
        rng_seed: prop::test_runner::RngSeed::Fixed(51),
        ..ProptestConfig::default()
    })]

    /// With no guess at all, spin images find the pose, whatever the sensor frame.
    #[test]
    fn views_register_without_a_guess(
        axis_angle in prop::array::uniform3(-2.0f64..2.0),
        translation in prop::array::uniform3(-2.0f64..2.0),
    ) {
        let (right, _) = views();
        let (source, truth) = source_in(&pose(axis_angle.into(), translation.into()));
        let found = register(&source, right, None, &MatchConfig::default()).expect("a search");
        prop_assert!(found.is_some());
        if let Some(found) = found {
            assert_at(&source, &found, &truth);
            prop_assert!(found.correspondences >= 3);
        }
    }
}

#[test]
fn views_of_different_things_do_not_register() {
    let ball = noisy(
        &view(&sphere(0.06, RESOLUTION), &Point3::new(0.0, -1.0, 0.5)),
        0.001,
        3,
    );
    let cube = transform(
        &cuboid(Vector3::new(0.12, 0.1, 0.08), RESOLUTION),
        &pose(Vector3::new(0.0, 0.0, 0.5), Vector3::new(0.3, 0.0, 0.0)),
    );
    let others = merge(&[
        ball,
        noisy(&view(&cube, &Point3::new(0.0, -1.0, 0.5)), 0.001, 4),
    ]);
    let pipe = transform(
        &cylinder(RUN_RADIUS, 0.3, RESOLUTION),
        &pose(Vector3::new(1.5, 0.0, 0.0), Vector3::zeros()),
    );
    let pipe = noisy(&view(&pipe, &Point3::new(0.0, -1.0, 0.5)), 0.001, 5);
    let found = register(&others, &pipe, None, &MatchConfig::default()).expect("a search");
    assert!(found.is_none(), "{found:?}");
}
