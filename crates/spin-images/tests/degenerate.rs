//! Bad and degenerate input: a typed error or no match, never a panic.

mod common;

use common::*;
use hmctr_spin_images::{
    find, register, spin_images, LibraryConfig, MatchConfig, MatchError, SpinConfig, SpinLibrary,
};
use hmctr_surface::Mesh;
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use proptest::prelude::*;

fn small_config() -> MatchConfig {
    MatchConfig {
        scene_samples: 50,
        source_samples: 50,
        ransac_iterations: 50,
        ..MatchConfig::default()
    }
}

#[test]
fn empty_meshes_give_no_match() {
    let empty = Mesh::default();
    let model = plane(0.1, 0.1, RESOLUTION);
    let config = small_config();
    assert_eq!(register(&empty, &model, None, &config), Ok(None));
    assert_eq!(
        register(&model, &empty, Some(Isometry3::identity()), &config),
        Ok(None)
    );
    assert_eq!(
        SpinLibrary::build(&empty, &LibraryConfig::default()),
        Err(MatchError::EmptyModel)
    );
    let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
    assert_eq!(find(&library, &model, &empty, &config), Ok(Vec::new()));
}

#[test]
fn coincident_points_are_no_surface() {
    // Every vertex in one place: nothing to take a shape or a pose from.
    let mut heap = plane(0.05, 0.05, RESOLUTION);
    heap.vertices
        .iter_mut()
        .for_each(|p| *p = Point3::new(0.1, 0.2, 0.3));
    let config = small_config();
    assert_eq!(register(&heap, &heap, None, &config), Ok(None));
    assert_eq!(
        register(&heap, &heap, Some(Isometry3::identity()), &config),
        Ok(None)
    );
    assert_eq!(
        SpinLibrary::build(&heap, &LibraryConfig::default()),
        Err(MatchError::EmptyModel)
    );
    let model = plane(0.1, 0.1, RESOLUTION);
    let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
    assert_eq!(find(&library, &model, &heap, &config), Ok(Vec::new()));
}

#[test]
fn a_mesh_without_edges_needs_a_bin_size() {
    // Points but no triangles: no resolution to size bins from, unless given.
    let cloud = Mesh {
        triangles: Vec::new(),
        ..cylinder(0.05, 0.1, RESOLUTION)
    };
    let config = small_config();
    assert_eq!(
        register(&cloud, &cloud, None, &config),
        Err(MatchError::NoResolution)
    );
    assert_eq!(
        SpinLibrary::build(&cloud, &LibraryConfig::default()),
        Err(MatchError::NoResolution)
    );
    let spin = SpinConfig {
        bin_size: Some(RESOLUTION),
        ..SpinConfig::default()
    };
    let library = SpinLibrary::build(
        &cloud,
        &LibraryConfig {
            spin,
            ..LibraryConfig::default()
        },
    );
    assert_eq!(library.map(|l| l.bin_size()), Ok(RESOLUTION));
}

#[test]
fn missing_normals_and_stray_triangles_are_errors() {
    let good = plane(0.05, 0.05, RESOLUTION);
    let config = small_config();
    let no_normals = Mesh {
        normals: Vec::new(),
        ..good.clone()
    };
    let error = MatchError::Normals {
        vertices: good.vertices.len(),
        normals: 0,
    };
    assert_eq!(
        register(&no_normals, &good, None, &config),
        Err(error.clone())
    );
    assert_eq!(
        SpinLibrary::build(&no_normals, &LibraryConfig::default()),
        Err(error)
    );
    let mut stray = good.clone();
    stray.triangles.push([0, 1, 9999]);
    let n = good.vertices.len();
    let error = MatchError::Triangle {
        triangle: stray.triangles.len() - 1,
        vertex: 9999,
        vertices: n,
    };
    assert_eq!(register(&good, &stray, None, &config), Err(error.clone()));
    let library = SpinLibrary::build(&good, &LibraryConfig::default()).expect("a library");
    assert_eq!(find(&library, &good, &stray, &config), Err(error));
}

#[test]
fn non_finite_vertices_are_left_out() {
    let mut holes = plane(0.2, 0.2, RESOLUTION);
    for i in (0..holes.vertices.len()).step_by(7) {
        holes.vertices[i] = Point3::new(f32::NAN, 0.0, f32::INFINITY);
    }
    let all_nan = Mesh {
        vertices: vec![Point3::new(f32::NAN, f32::NAN, f32::NAN); 5],
        normals: vec![Unit::new_unchecked(Vector3::new(f32::NAN, 0.0, 0.0)); 5],
        triangles: vec![[0, 1, 2]],
    };
    let config = small_config();
    assert_eq!(register(&all_nan, &holes, None, &config), Ok(None));
    let library = SpinLibrary::build(&holes, &LibraryConfig::default()).expect("a library");
    assert!(library.len() < holes.vertices.len());
    assert_eq!(find(&library, &holes, &all_nan, &config), Ok(Vec::new()));
    // A plane moved onto itself: one of its many equally good poses, or none, but no panic.
    assert!(find(&library, &holes, &holes, &config).is_ok());
}

#[test]
fn configurations_out_of_range_are_errors() {
    let model = plane(0.05, 0.05, RESOLUTION);
    for spin in [
        SpinConfig {
            width: 1,
            ..SpinConfig::default()
        },
        SpinConfig {
            bin_size: Some(-1.0),
            ..SpinConfig::default()
        },
        SpinConfig {
            support_angle_rad: f32::NAN,
            ..SpinConfig::default()
        },
    ] {
        let library = SpinLibrary::build(
            &model,
            &LibraryConfig {
                spin,
                ..LibraryConfig::default()
            },
        );
        assert!(matches!(library, Err(MatchError::Config(_))), "{spin:?}");
        assert!(matches!(
            spin_images(&model, &[0], &spin, 1),
            Err(MatchError::Config(_))
        ));
    }
    let library = SpinLibrary::build(
        &model,
        &LibraryConfig {
            variance_kept: 0.0,
            ..LibraryConfig::default()
        },
    );
    assert!(matches!(library, Err(MatchError::Config(_))));
    for config in [
        MatchConfig {
            min_overlap: 2.0,
            ..small_config()
        },
        MatchConfig {
            max_rms_m: 0.0,
            ..small_config()
        },
        MatchConfig {
            scene_samples: 0,
            ..small_config()
        },
        MatchConfig {
            inlier_distance_m: f32::NAN,
            ..small_config()
        },
    ] {
        assert!(matches!(
            register(&model, &model, None, &config),
            Err(MatchError::Config(_))
        ));
    }
}

/// Small meshes of anything: finite or not, normals of any length or none, triangles in
/// range or not.
fn any_mesh() -> impl Strategy<Value = Mesh> {
    let coordinate = prop_oneof![
        8 => -0.2f32..0.2,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(1e30f32),
        1 => Just(0.0f32),
    ];
    let point = prop::array::uniform3(coordinate.clone());
    (
        prop::collection::vec((point.clone(), point), 0..40),
        prop::collection::vec(prop::array::uniform3(0u32..44), 0..60),
        0usize..3,
    )
        .prop_map(|(vertices, triangles, normals)| {
            let (vertices, normals_full): (Vec<_>, Vec<_>) = vertices
                .into_iter()
                .map(|(p, n)| (Point3::from(p), Unit::new_unchecked(Vector3::from(n))))
                .unzip();
            // Mostly one normal per vertex; sometimes one short, or none.
            let keep = match normals {
                0 => normals_full.len(),
                1 => normals_full.len().saturating_sub(1),
                _ => 0,
            };
            Mesh {
                vertices,
                normals: normals_full[..keep].to_vec(),
                triangles,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        failure_persistence: None,
        rng_seed: prop::test_runner::RngSeed::Fixed(61),
        ..ProptestConfig::default()
    })]

    #[test]
    fn no_panic_on_any_mesh(a in any_mesh(), b in any_mesh(), bin in prop::option::of(0.001f32..0.05)) {
        let spin = SpinConfig { bin_size: bin, ..SpinConfig::default() };
        let config = MatchConfig { spin, ..small_config() };
        let _ = register(&a, &b, None, &config);
        let _ = register(&a, &b, Some(Isometry3::identity()), &config);
        let _ = spin_images(&a, &[0, 1, 2], &spin, 2);
        if let Ok(library) = SpinLibrary::build(&a, &LibraryConfig { spin, ..LibraryConfig::default() }) {
            let _ = find(&library, &a, &b, &config);
            let _ = find(&library, &a, &a, &config);
            prop_assert!(SpinLibrary::from_bytes(&library.to_bytes()).is_ok());
        }
    }
}
