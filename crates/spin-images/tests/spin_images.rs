//! Spin images against geometry known exactly, and their similarity.

mod common;

use common::*;
use hmctr_spin_images::{similarity, spin_images, MatchError, SpinConfig, SpinImage};
use hmctr_surface::Mesh;
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

const WIDTH: usize = 16;

fn config(bin: f32) -> SpinConfig {
    SpinConfig {
        width: WIDTH,
        bin_size: Some(bin),
        ..SpinConfig::default()
    }
}

/// The vertex nearest to `p`.
fn vertex_near(mesh: &Mesh, p: Point3<f32>) -> u32 {
    (0..mesh.vertices.len())
        .min_by(|&a, &b| {
            (mesh.vertices[a] - p)
                .norm()
                .total_cmp(&(mesh.vertices[b] - p).norm())
        })
        .map_or(0, |i| i as u32)
}

fn image(mesh: &Mesh, vertex: u32, config: &SpinConfig) -> SpinImage {
    let mut images = spin_images(mesh, &[vertex], config, 1).expect("spin images");
    images.pop().expect("one image")
}

fn total(image: &SpinImage) -> f32 {
    image.bins().iter().sum()
}

#[test]
fn a_plane_lies_on_the_middle_row_with_every_point_in_its_support() {
    let mesh = plane(0.3, 0.3, RESOLUTION);
    let centre = vertex_near(&mesh, Point3::origin());
    // Off the grid's spacing, so that no point lies on the support's edge.
    let bin = 0.00473;
    let image = image(&mesh, centre, &config(bin));
    // β = 0 for every point: row (W − 1)/2 = 7.5, split evenly over rows 7 and 8.
    for row in (0..WIDTH).filter(|r| !(7..=8).contains(r)) {
        for col in 0..WIDTH {
            assert_eq!(image.at(row, col), 0.0, "bin {row}, {col}");
        }
    }
    let p = mesh.vertices[centre as usize];
    let reach = (WIDTH - 1) as f32 * bin;
    let inside: Vec<f32> = mesh
        .vertices
        .iter()
        .map(|x| (x - p).norm())
        .filter(|&alpha| alpha < reach)
        .collect();
    // Each point in the support adds weight 1, and bilinear spreading keeps its mean
    // position: the column moment is Σ α / bin. f32 sums of ~700 weights: 1e-3 relative.
    let moment: f32 = (0..WIDTH)
        .map(|col| col as f32 * (image.at(7, col) + image.at(8, col)))
        .sum();
    let expected_moment: f32 = inside.iter().map(|a| a / bin).sum();
    assert!((total(&image) - inside.len() as f32).abs() < 1e-3 * inside.len() as f32);
    assert!((moment - expected_moment).abs() < 1e-3 * expected_moment);
    for col in 0..WIDTH {
        assert!((image.at(7, col) - image.at(8, col)).abs() < 1e-4);
    }
}

#[test]
fn a_convex_surface_falls_away_below_the_tangent_plane() {
    // On a cylinder or a sphere every other point has β < 0: no weight above row 7.
    for mesh in [cylinder(0.05, 0.3, RESOLUTION), sphere(0.08, RESOLUTION)] {
        let v = vertex_near(&mesh, Point3::new(0.05, 0.0, 0.15));
        let image = image(&mesh, v, &config(RESOLUTION));
        assert!(total(&image) > 50.0);
        for row in 0..7 {
            for col in 0..WIDTH {
                assert_eq!(image.at(row, col), 0.0, "bin {row}, {col}");
            }
        }
    }
}

#[test]
fn the_support_angle_leaves_out_surfaces_turned_away() {
    // A point on the top of a box, 2 cm from an edge: the side face below the edge has
    // normals 90° away from the point's.
    let size = Vector3::new(0.2, 0.2, 0.2);
    let cube = cuboid(size, RESOLUTION);
    let v = vertex_near(&cube, Point3::new(0.08, 0.0, 0.1));
    let top = crop(&cube, |p, n| n.z > 0.5 && p.z > 0.099);
    let v_top = vertex_near(&top, cube.vertices[v as usize]);
    let narrow = config(RESOLUTION);
    let on_cube = image(&cube, v, &narrow);
    let on_top = image(&top, v_top, &narrow);
    // The same points contribute (the edge's duplicated vertices included: their top-face
    // copies carry +z normals); only the order of summation differs.
    for (a, b) in on_cube.bins().iter().zip(on_top.bins()) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
    // With a support angle over 90° the side face counts: by as many points as it has in
    // the support (α < reach, |β| < reach / 2 about the point's normal +z).
    let wide = SpinConfig {
        support_angle_rad: 100f32.to_radians(),
        ..narrow
    };
    let p = cube.vertices[v as usize];
    let reach = (WIDTH - 1) as f32 * RESOLUTION;
    let side_points = cube
        .vertices
        .iter()
        .zip(&cube.normals)
        .filter(|(x, n)| {
            let d = *x - p;
            // The side face's top row (β = 0) included: the image counts it too.
            n.x > 0.5 && d.z.abs() < reach / 2.0 && d.x.hypot(d.y) < reach && d.z <= 1e-6
        })
        .count() as f32;
    let added = total(&image(&cube, v, &wide)) - total(&on_cube);
    // f32 sums of ~500 weights: 1e-2.
    assert!(
        (added - side_points).abs() < 1e-2,
        "{added} vs {side_points}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 16,
        failure_persistence: None,
        rng_seed: prop::test_runner::RngSeed::Fixed(21),
        ..ProptestConfig::default()
    })]

    /// A spin image describes shape, not pose: moving the whole mesh changes no image.
    #[test]
    fn images_do_not_change_with_the_pose(
        axis_angle in prop::array::uniform3(-3.0f64..3.0),
        translation in prop::array::uniform3(-1.0f64..1.0),
    ) {
        let model = tee(RESOLUTION);
        let moved = transform(&model, &pose(axis_angle.into(), translation.into()));
        // A bin size off the grid's spacing, so no point sits on a support boundary
        // where f32 rounding of the moved coordinates could drop it in or out.
        let config = config(0.00473);
        let vertices: Vec<u32> = (0..model.vertices.len() as u32).step_by(211).collect();
        let before = spin_images(&model, &vertices, &config, 2).expect("images");
        let after = spin_images(&moved, &vertices, &config, 2).expect("images");
        for (a, b) in before.iter().zip(&after) {
            // Moved coordinates round at ~1e-7 m, 2e-5 bins: a bin of ~10 points moves
            // by ~1e-4.
            for (x, y) in a.bins().iter().zip(b.bins()) {
                prop_assert!((x - y).abs() < 2e-3, "{x} vs {y}");
            }
        }
    }
}

#[test]
fn a_vertex_without_a_point_is_an_error() {
    let mut mesh = plane(0.1, 0.1, RESOLUTION);
    mesh.vertices[3] = Point3::new(f32::NAN, 0.0, 0.0);
    let config = SpinConfig::default();
    assert_eq!(
        spin_images(&mesh, &[3], &config, 1),
        Err(MatchError::Vertex(3))
    );
    assert_eq!(
        spin_images(&mesh, &[10_000], &config, 1),
        Err(MatchError::Vertex(10_000))
    );
    assert_eq!(spin_images(&mesh, &[4], &config, 1).map(|v| v.len()), Ok(1));
}

#[test]
fn images_of_the_same_shape_correlate_and_of_another_do_not() {
    let config = config(RESOLUTION);
    let pipe = cylinder(0.045, 0.3, RESOLUTION);
    let ball = sphere(0.045, RESOLUTION);
    let a = image(
        &pipe,
        vertex_near(&pipe, Point3::new(0.045, 0.0, 0.15)),
        &config,
    );
    // The same place on the pipe turned about its axis: the same image up to sampling.
    let b = image(
        &pipe,
        vertex_near(&pipe, Point3::new(0.0, 0.045, 0.15)),
        &config,
    );
    let c = image(
        &ball,
        vertex_near(&ball, Point3::new(0.045, 0.0, 0.0)),
        &config,
    );
    let same = similarity(&a, &b, 3.0).expect("overlap");
    let other = similarity(&a, &c, 3.0).expect("overlap");
    assert!(same.correlation > 0.99, "{same:?}");
    assert!(same.confidence > other.confidence, "{same:?} vs {other:?}");
    // With itself: R = 1, clamped so that C stays finite.
    let itself = similarity(&a, &a, 3.0).expect("overlap");
    assert!(itself.correlation > 0.999 && itself.confidence.is_finite());
    assert_eq!(
        itself.overlap,
        a.bins().iter().filter(|&&x| x != 0.0).count()
    );
    // Images of other widths do not compare.
    let wide = image(
        &pipe,
        0,
        &SpinConfig {
            width: 20,
            ..config
        },
    );
    assert!(similarity(&a, &wide, 3.0).is_none());
}
