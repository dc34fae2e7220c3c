//! One view's mesh against exact geometry: planes and a pipe seen by a perfect Bumblebee.

mod common;

use common::{degrees_between, face_normal, looking_at, render, rms_max, scene_of, Pinhole, Shape};
use hmctr_surface::{GridMeshConfig, Mesh, MeshError, RangeImage};
use nalgebra::{Isometry3, Point3, Vector3};

/// The camera at the world origin looking along −z (camera frame = world frame).
fn at_origin() -> Isometry3<f64> {
    Isometry3::identity()
}

/// A plane through (0, 0, −1.5) tilted 30° about x, seen head-on-ish.
fn tilted_plane() -> (Shape, Vector3<f64>) {
    let n = Vector3::new(0.0, 30f64.to_radians().sin(), 30f64.to_radians().cos());
    (Shape::plane(Point3::new(0.0, 0.0, -1.5), n), n)
}

#[test]
fn a_plane_gives_one_sheet_on_the_plane_facing_the_camera() {
    let (plane, n) = tilted_plane();
    let cam = Pinhole::bumblebee();
    let image = render(&scene_of(vec![plane]), &cam, &at_origin());
    assert_eq!(image.valid(), 640 * 480);
    let mesh = Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap();
    // Every pixel is used and every quad gives two triangles.
    assert_eq!(mesh.vertices.len(), 640 * 480);
    assert_eq!(mesh.triangles.len(), 2 * 639 * 479);
    let t = mesh.topology();
    assert!(t.is_consistently_oriented() && t.non_manifold_edges == 0);
    assert_eq!(t.euler_characteristic(), 1, "one disc");
    // The vertices are the f32 points: on the plane to f32 rounding at ~1.6 m (2e-7 m).
    let on = Point3::new(0.0, 0.0, -1.5);
    let (_, worst) = rms_max(mesh.vertices.iter().map(|p| (p.cast() - on).dot(&n)));
    assert!(worst < 1e-6, "{worst} m off the plane");
    // Normals of a flat sheet are exact up to f32 noise over a 2 mm pixel footprint
    // (2e-7 / 2e-3 rad ≈ 0.006°).
    let (_, worst) = rms_max(mesh.normals.iter().map(|m| degrees_between(&m.cast(), &n)));
    assert!(worst < 0.05, "normal off by {worst}°");
    // Triangles wind counter-clockwise seen from the camera: their normals face it.
    assert!(mesh
        .triangles
        .iter()
        .all(|&t| face_normal(&mesh, t).dot(&n) > 0.0));
}

#[test]
fn a_pipe_gives_vertices_on_it_with_radial_normals() {
    // A 3-inch pipe (OD 88.9 mm), axis vertical in the image, 1 m in front of the camera.
    let r = 0.04445;
    let pipe = Shape::cylinder(Point3::new(0.0, -0.3, -1.0), Point3::new(0.0, 0.3, -1.0), r);
    let cam = Pinhole::bumblebee();
    let image = render(&scene_of(vec![pipe]), &cam, &at_origin());
    let mesh = Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap();
    assert!(mesh.vertices.len() > 20_000);
    let radial = |p: &Point3<f32>| Vector3::new(p.x as f64, 0.0, p.z as f64 + 1.0);
    let (_, worst) = rms_max(mesh.vertices.iter().map(|p| radial(p).norm() - r));
    assert!(worst < 1e-6, "{worst} m off the pipe");
    // Area-weighted face normals of chords of the circle. Facing the camera, the chord
    // angle is the 1.2 mm footprint over the 44 mm radius, 1.5°, and a grid split along one
    // diagonal leaves the fan around a vertex lopsided by a fraction of that. Towards the
    // rims pixels stretch (1 / cos incidence, up to ~5 at the 78° the edge test allows)
    // and at the rim itself the fan is one-sided: half a stretched chord, ~3.5°.
    let errors: Vec<f64> = mesh
        .vertices
        .iter()
        .zip(&mesh.normals)
        .map(|(p, m)| degrees_between(&m.cast(), &radial(p)))
        .collect();
    let (rms, worst) = rms_max(errors.iter().copied());
    assert!(
        rms < 1.0 && worst < 3.5,
        "normal errors: rms {rms}°, worst {worst}°"
    );
    let seen_square_on = mesh
        .vertices
        .iter()
        .zip(&errors)
        .filter(|(p, _)| (p.x as f64).abs() < 0.7 * r && p.y.abs() < 0.25);
    let (_, worst) = rms_max(seen_square_on.map(|(_, e)| *e));
    assert!(
        worst < 0.5,
        "normal off by {worst}° where the pipe faces the camera"
    );
    // No triangle faces away from the camera.
    assert!(mesh
        .triangles
        .iter()
        .all(|&t| face_normal(&mesh, t).dot(&-mesh.vertices[t[0] as usize].coords.cast()) > 0.0));
}

#[test]
fn no_triangle_bridges_a_depth_jump() {
    // A 40 cm square panel 1 m away in front of a wall 1.05 m away: a 5 cm jump, 40 times
    // the 1.2 mm pixel footprint, all round the panel's edge.
    let panel = Shape::panel(
        Point3::new(0.05, 0.02, -1.0),
        Vector3::z(),
        Vector3::y(),
        0.4,
        0.4,
    );
    let wall = Shape::plane(Point3::new(0.0, 0.0, -1.05), Vector3::z());
    let cam = Pinhole::bumblebee();
    let image = render(&scene_of(vec![panel, wall]), &cam, &at_origin());
    let mesh = Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap();
    let on_panel = |i: u32| mesh.vertices[i as usize].z > -1.025;
    let bridging = mesh
        .triangles
        .iter()
        .filter(|t| t.iter().any(|&i| on_panel(i)) && !t.iter().all(|&i| on_panel(i)))
        .count();
    assert_eq!(bridging, 0);
    // Without the edge test the jump is bridged all round the panel.
    let unbroken = GridMeshConfig {
        max_edge_ratio: f32::INFINITY,
        max_incidence_rad: std::f32::consts::FRAC_PI_2,
        ..GridMeshConfig::default()
    };
    let bridged = Mesh::from_range_image(&image, &unbroken).unwrap();
    let bridging = bridged
        .triangles
        .iter()
        .filter(|t| {
            let near = t
                .iter()
                .filter(|&&i| bridged.vertices[i as usize].z > -1.025)
                .count();
            near == 1 || near == 2
        })
        .count();
    assert!(bridging > 1000, "{bridging}");
    // Both surfaces are there, each a sheet: the wall with one hole, the panel a disc,
    // and only their rims are open.
    let t = mesh.topology();
    assert!(t.is_consistently_oriented() && t.non_manifold_edges == 0);
    assert_eq!(t.euler_characteristic(), 1, "a disc plus an annulus: 1 + 0");
    // Every pixel is meshed: the jump cuts between pixels, it does not eat them.
    assert_eq!(mesh.vertices.len(), 640 * 480);
}

#[test]
fn grazing_surfaces_are_left_out() {
    // The floor 0.5 m below a camera looking level: incidence runs from ~74° at the bottom
    // of the image to 90° at the horizon.
    let floor = Shape::plane(Point3::new(0.0, -0.5, 0.0), Vector3::y());
    let cam = Pinhole::bumblebee();
    let image = render(&scene_of(vec![floor]), &cam, &at_origin());
    let config = GridMeshConfig::default();
    let mesh = Mesh::from_range_image(&image, &config).unwrap();
    assert!(!mesh.triangles.is_empty());
    // Incidence: the angle between the floor's normal and the line of sight back to the
    // camera. (Here the edge test, at 5 footprints, already stops at acos(1/5) = 78.5°.)
    let worst = mesh
        .triangles
        .iter()
        .map(|t| {
            let centroid: Vector3<f64> = t
                .iter()
                .map(|&i| mesh.vertices[i as usize].coords.cast())
                .sum();
            degrees_between(&-centroid, &Vector3::y())
        })
        .fold(0.0f64, f64::max);
    assert!(
        worst <= config.max_incidence_rad.to_degrees() as f64,
        "{worst}°"
    );
    // Allow everything and the rows down to the horizon come back.
    let all = GridMeshConfig {
        max_edge_ratio: f32::INFINITY,
        max_incidence_rad: std::f32::consts::FRAC_PI_2,
        ..config
    };
    let everything = Mesh::from_range_image(&image, &all).unwrap();
    assert!(everything.triangles.len() > mesh.triangles.len() * 2);
}

#[test]
fn subsampling_keeps_every_step_th_pixel() {
    let (plane, n) = tilted_plane();
    let cam = Pinhole::bumblebee();
    let image = render(&scene_of(vec![plane]), &cam, &at_origin());
    let full = Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap();
    let config = GridMeshConfig {
        step: 4,
        ..GridMeshConfig::default()
    };
    let mesh = Mesh::from_range_image(&image, &config).unwrap();
    assert_eq!(mesh.vertices.len(), 160 * 120);
    assert_eq!(mesh.triangles.len(), 2 * 159 * 119);
    assert_eq!(mesh.vertices[1], image.points[4]);
    // Four times the spacing, to the rounding of the median.
    let ratio = mesh.resolution() / full.resolution();
    assert!((ratio - 4.0).abs() < 0.05, "{ratio}");
    assert!(mesh
        .normals
        .iter()
        .all(|m| degrees_between(&m.cast(), &n) < 0.05));
}

#[test]
fn bad_images_and_configs_are_errors_and_empty_images_empty_meshes() {
    let config = GridMeshConfig::default();
    assert_eq!(
        Mesh::from_range_image(&RangeImage::empty(0, 0), &config),
        Ok(Mesh::default())
    );
    assert_eq!(
        Mesh::from_range_image(&RangeImage::empty(64, 48), &config),
        Ok(Mesh::default())
    );
    let mut short = RangeImage::empty(4, 4);
    short.points.pop();
    assert!(matches!(
        Mesh::from_range_image(&short, &config),
        Err(MeshError::RangeImage(_))
    ));
    for bad in [
        GridMeshConfig { step: 0, ..config },
        GridMeshConfig {
            max_edge_ratio: f32::NAN,
            ..config
        },
        GridMeshConfig {
            max_edge_ratio: 0.0,
            ..config
        },
        GridMeshConfig {
            max_incidence_rad: 2.0,
            ..config
        },
    ] {
        assert!(matches!(
            Mesh::from_range_image(&RangeImage::empty(4, 4), &bad),
            Err(MeshError::Config(_))
        ));
    }
    // Three valid pixels make one triangle; two make none.
    let mut three = RangeImage::empty(2, 2);
    let cam = Pinhole {
        width: 2,
        height: 2,
        fx: 2.0,
        fy: 2.0,
    };
    for (i, (c, r)) in [(0, 0), (1, 0), (0, 1)].into_iter().enumerate() {
        three.points[i] = Point3::from(cam.ray(c, r).into_inner().cast() * 2.0);
    }
    let mesh = Mesh::from_range_image(&three, &config).unwrap();
    assert_eq!((mesh.vertices.len(), mesh.triangles.len()), (3, 1));
    three.points[0] = Point3::new(f32::NAN, 0.0, 0.0);
    assert!(Mesh::from_range_image(&three, &config).unwrap().is_empty());
}

#[test]
fn a_wall_seen_from_afar_keeps_its_footprint_scale() {
    // The same wall at 1 m and at 4 m: the footprint test scales with range, so both are
    // whole (a fixed jump threshold would have to choose).
    let cam = Pinhole::bumblebee();
    for z in [1.0, 4.0] {
        let pose = looking_at(Point3::new(0.3, 0.2, z), Point3::new(0.0, 0.0, 0.0));
        let wall = Shape::plane(Point3::origin(), Vector3::z());
        let image = render(&scene_of(vec![wall]), &cam, &pose);
        let mesh = Mesh::from_range_image(&image, &GridMeshConfig::default()).unwrap();
        assert_eq!(mesh.triangles.len(), 2 * 639 * 479, "at {z} m");
    }
}
