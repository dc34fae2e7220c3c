//! Where `find` spends its scene samples: on surface, not on stereo's noise sheets.

mod common;

use common::*;
use hmctr_spin_images::{
    diagnose, find, find_in, Diagnosis, LibraryConfig, MatchConfig, Scene, SpinConfig, SpinLibrary,
};
use nalgebra::{Unit, Vector3};

#[test]
fn samples_pass_over_points_whose_normals_disagree() {
    let model = tee(RESOLUTION);
    let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
    let truth = pose(Vector3::new(0.3, -0.2, 0.5), Vector3::new(0.0, 0.0, 0.3));
    let part = noisy(&transform(&model, &truth), 0.001, 3);
    // Beside it, a 0.6 m sheet of the kind stereo leaves at range: points on a plane with
    // normals pointing anywhere in the upper half-space.
    let mut sheet = transform(
        &plane(0.6, 0.6, RESOLUTION),
        &pose(Vector3::zeros(), Vector3::new(0.5, 0.0, 0.0)),
    );
    let mut rng = Rng::new(9);
    for n in &mut sheet.normals {
        let v = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian().abs());
        *n = Unit::new_normalize(v);
    }
    let scene = merge(&[part, sheet]);
    let config = |smooth| MatchConfig {
        scene_samples: 300,
        smooth_radius_m: smooth,
        ..MatchConfig::default()
    };
    let on = diagnose(&library, &model, &scene, &truth, &config(Some(0.01))).expect("runs");
    let off = diagnose(&library, &model, &scene, &truth, &config(None)).expect("runs");
    let share = |d: &Diagnosis| d.samples_on_part as f64 / d.samples as f64;
    // The sheet is most of the scene: uniform samples mostly miss the tee.
    assert!(share(&off) < 0.4, "uniform: {off:?}");
    assert!(share(&on) > 0.9, "smooth only: {on:?}");
    assert!(
        on.rough > on.scene_points / 2 && on.rough_on_part < on.on_part / 5,
        "{on:?}"
    );
}

/// One prepared scene serves libraries of different spin settings: each search sees the
/// images of its own settings, as a search of the bare mesh does.
#[test]
fn a_prepared_scene_gives_each_library_its_own_images() {
    let model = tee(RESOLUTION);
    let truth = pose(Vector3::new(-0.4, 0.1, 0.9), Vector3::new(0.1, 0.0, 0.2));
    let scene = merge(&[
        noisy(&transform(&model, &truth), 0.001, 5),
        clutter(RESOLUTION),
    ]);
    let config = MatchConfig {
        scene_samples: 600,
        ..MatchConfig::default()
    };
    let prepared = Scene::new(&scene, &config).expect("a scene");
    for bin in [None, Some(0.008)] {
        let library = SpinLibrary::build(
            &model,
            &LibraryConfig {
                spin: SpinConfig {
                    bin_size: bin,
                    ..SpinConfig::default()
                },
                ..LibraryConfig::default()
            },
        )
        .expect("a library");
        let shared = find_in(&library, &model, &prepared, &config).expect("runs");
        let alone = find(&library, &model, &scene, &config).expect("runs");
        assert_eq!(shared, alone, "bin {bin:?}");
        assert!(!alone.is_empty(), "bin {bin:?}: the tee is found");
    }
}
