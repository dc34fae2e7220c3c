//! Decimation and frames against exact geometry: a pipe seen by a perfect Bumblebee.

mod common;

use common::{degrees_between, face_normal, render, rms_max, scene_of, Pinhole, Shape};
use hmctr_surface::{GridMeshConfig, Mesh};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const R: f64 = 0.04445;

/// One view of a 3-inch pipe (OD 88.9 mm) 1 m in front of the camera, axis along y.
fn pipe_mesh() -> Mesh {
    let pipe = Shape::cylinder(Point3::new(0.0, -0.3, -1.0), Point3::new(0.0, 0.3, -1.0), R);
    let image = render(
        &scene_of(vec![pipe]),
        &Pinhole::bumblebee(),
        &Isometry3::identity(),
    );
    Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap()
}

/// From the pipe's axis to `p`, across it.
fn radial(p: &Point3<f32>) -> Vector3<f64> {
    Vector3::new(p.x as f64, 0.0, p.z as f64 + 1.0)
}

#[test]
fn decimation_keeps_the_pipe_within_half_a_cell_and_thins_it() {
    let mesh = pipe_mesh();
    for resolution in [0.004f32, 0.008, 0.016] {
        let d = mesh.decimated(resolution);
        // The vertex count falls with the square of the spacing (1.2 mm pixels to 4–16 mm
        // cells: 11× to 180× fewer, less for cells cut obliquely by the surface).
        let thinning = mesh.vertices.len() as f32 / d.vertices.len() as f32;
        assert!(
            thinning > (resolution / 0.0012).powi(2) / 3.0,
            "{resolution}: only {thinning}×"
        );
        // Cluster means lie inside the arc they average: at most the sagitta of a chord
        // across a cell's diagonal, 3 res² / (8 R) (0.13 … 2.2 mm), and within res / 2.
        let (_, worst) = rms_max(d.vertices.iter().map(|p| radial(p).norm() - R));
        let sag = 3.0 * (resolution as f64).powi(2) / (8.0 * R);
        assert!(
            worst <= sag.min(resolution as f64 / 2.0),
            "{resolution}: {worst} m off"
        );
        // Mean normals of an arc point across its middle: the members' spread is up to the
        // angle a cell diagonal subtends (√3 res / R: 9° … 36°), its mean's error a fraction.
        let (rms, _) = rms_max(
            d.vertices
                .iter()
                .zip(&d.normals)
                .map(|(p, n)| degrees_between(&n.cast(), &radial(p))),
        );
        assert!(rms < 2.0, "{resolution}: normals off by {rms}° RMS");
        // Neighbouring cells' means are about a cell apart.
        let spacing = d.resolution() / resolution;
        assert!(
            (0.7..1.5).contains(&spacing),
            "{resolution}: resolution {spacing} cells"
        );
        // Still one sheet facing the camera, with no degenerate or repeated triangles.
        let t = d.topology();
        assert_eq!((t.triangles, t.non_manifold_edges), (d.triangles.len(), 0));
        assert!(t.is_consistently_oriented());
        let facing = d.triangles.iter().filter(|&&tri| {
            face_normal(&d, tri).dot(&-d.vertices[tri[0] as usize].coords.cast()) > 0.0
        });
        assert_eq!(facing.count(), d.triangles.len(), "{resolution}");
    }
}

#[test]
fn a_moved_mesh_is_the_same_surface_in_the_new_frame() {
    let mesh = pipe_mesh();
    let pose = Isometry3::from_parts(
        Translation3::new(1.45, 0.2, 1.18),
        UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
    );
    let moved = mesh.transformed(&pose);
    let axis_point = pose * Point3::new(0.0, 0.0, -1.0);
    let axis = pose.rotation * Vector3::y();
    for (p, n) in moved.vertices.iter().zip(&moved.normals) {
        let rel = p.cast::<f64>() - axis_point;
        let across = rel - axis * rel.dot(&axis);
        // f32 vertices 1.5 m from the origin: 1e-7 rounding, 1e-6 allowed.
        assert!((across.norm() - R).abs() < 1e-6);
        assert!(n.cast::<f64>().dot(&across.normalize()) > 3f64.to_radians().cos());
    }
    // And back.
    let back = moved.transformed(&pose.inverse());
    let (_, worst) = rms_max(
        back.vertices
            .iter()
            .zip(&mesh.vertices)
            .map(|(a, b)| (a - b).norm() as f64),
    );
    assert!(worst < 1e-6);
    // Merging the mesh with its moved copy keeps both surfaces apart.
    let mut both = mesh.clone();
    both.merge(&moved);
    let t = both.topology();
    assert_eq!(
        t.euler_characteristic(),
        2 * mesh.topology().euler_characteristic()
    );
}
