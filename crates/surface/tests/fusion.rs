//! Fusion of rendered views of exact shapes: the merged surface against the true one.

mod common;

use common::{
    enclosed_volume, looking_at, render, rms_max, scene_of, views_around, Pinhole, Shape,
};
use hmctr_surface::{ply, FusionConfig, FusionError, Mesh, RangeImage, TsdfVolume, BLOCK_BYTES};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// 4 mm voxels, a 12 mm band: the brief's resolution.
fn config() -> FusionConfig {
    FusionConfig {
        voxel_m: 0.004,
        truncation_m: 0.012,
        max_bytes: 64 << 20,
    }
}

/// Fuses the views of `shape` from the corners of a cube `distance` away.
fn fuse(shape: &Shape, target: Point3<f64>, distance: f64) -> (TsdfVolume, Mesh) {
    let scene = scene_of(vec![shape.clone()]);
    let cam = Pinhole::bumblebee();
    let mut volume = TsdfVolume::new(config()).unwrap();
    for pose in views_around(target, distance) {
        let image = render(&scene, &cam, &pose);
        let stats = volume.integrate(&image, &pose).unwrap();
        assert_eq!(stats.points_integrated, image.valid());
        assert_eq!(stats.points_skipped, 640 * 480 - image.valid());
        assert!(!stats.memory_capped());
    }
    let mesh = volume.extract_mesh();
    (volume, mesh)
}

/// The surface error of every vertex (signed distance to the shape), RMS and worst, m.
fn surface_error(shape: &Shape, mesh: &Mesh) -> (f64, f64) {
    rms_max(mesh.vertices.iter().map(|p| shape.nearest(&p.cast()).0))
}

#[test]
fn eight_views_of_a_sphere_fuse_into_a_closed_sphere() {
    let r = 0.1;
    let sphere = Shape::sphere(Point3::new(0.2, -0.1, 1.0), r);
    let (volume, mesh) = fuse(&sphere, Point3::new(0.2, -0.1, 1.0), 0.7);
    let (rms, worst) = surface_error(&sphere, &mesh);
    // Exact range, so the error is the volume's: tangent-plane distances averaged per voxel
    // and interpolated linearly between voxel centres 4 mm apart, on a 100 mm radius
    // (measured 0.06 mm RMS, 0.13 mm worst). The brief asks for ~2 mm RMS; a quarter and
    // an eighth of a voxel bound them here.
    assert!(rms < 0.5e-3 && worst < 1e-3, "rms {rms} m, worst {worst} m");
    let t = mesh.topology();
    assert!(t.is_closed() && t.is_consistently_oriented(), "{t:?}");
    assert_eq!(t.euler_characteristic(), 2);
    // Facing out: the enclosed volume is the sphere's (within the 1 mm RMS: 3 %).
    let expected = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!((enclosed_volume(&mesh) / expected - 1.0).abs() < 0.03);
    // Gradient normals along the radius.
    let centre = Point3::new(0.2, -0.1, 1.0);
    let (rms, _) = rms_max(mesh.vertices.iter().zip(&mesh.normals).map(|(p, n)| {
        let radial = p.cast::<f64>() - centre;
        n.cast::<f64>().angle(&radial).to_degrees()
    }));
    assert!(rms < 2.0, "normals off by {rms}° RMS");
    assert!(volume.bytes() <= config().max_bytes);
    // What the Open3D comparison reads: the same mesh back from PLY.
    let mut file = Vec::new();
    ply::write_mesh(&mesh, &mut file).unwrap();
    assert_eq!(ply::read_mesh(&mut file.as_slice()).unwrap(), mesh);
}

#[test]
fn eight_views_of_a_pipe_fuse_into_a_closed_pipe() {
    // A 3-inch pipe stub (OD 88.9 mm, 300 mm long) on a skew axis: a capped cylinder.
    let pipe = Shape::cylinder(
        Point3::new(-0.1, 0.05, 0.9),
        Point3::new(0.15, -0.05, 1.05),
        0.04445,
    );
    let (_, mesh) = fuse(&pipe, Point3::new(0.025, 0.0, 0.975), 0.8);
    let (rms, worst) = surface_error(&pipe, &mesh);
    // As for the sphere, plus the cap rims, which the volume rounds off inside the corner
    // by about half a voxel (measured 0.26 mm RMS, 2.0 mm worst).
    assert!(rms < 0.5e-3 && worst < 3e-3, "rms {rms} m, worst {worst} m");
    // Normals: the true one turns by 90° at a rim, which the volume rounds over a few
    // voxels; compare them four voxels away.
    let (a, b) = (Point3::new(-0.1, 0.05, 0.9), Point3::new(0.15, -0.05, 1.05));
    let axis = (b - a).normalize();
    let (rms, worst) = rms_max(
        mesh.vertices
            .iter()
            .zip(&mesh.normals)
            .filter_map(|(p, n)| {
                let p = p.cast::<f64>();
                let s = (p - a).dot(&axis);
                let r = ((p - a) - axis * s).norm();
                let clear = s.min((b - a).norm() - s) > 0.016 || r < 0.04445 - 0.016;
                clear.then(|| n.cast::<f64>().angle(&pipe.nearest(&p).1).to_degrees())
            }),
    );
    assert!(
        rms < 2.0 && worst < 5.0,
        "normals off by {rms}° RMS, {worst}° worst"
    );
    let t = mesh.topology();
    assert!(t.is_closed() && t.is_consistently_oriented(), "{t:?}");
    assert_eq!(t.euler_characteristic(), 2);
    let expected = std::f64::consts::PI
        * 0.04445f64.powi(2)
        * (0.25f64.powi(2) + 0.1f64.powi(2) + 0.15f64.powi(2)).sqrt();
    assert!((enclosed_volume(&mesh) / expected - 1.0).abs() < 0.05);
}

#[test]
fn one_view_gives_an_open_sheet_facing_the_sensor() {
    let sphere = Shape::sphere(Point3::new(0.0, 0.0, -0.8), 0.1);
    let scene = scene_of(vec![sphere.clone()]);
    let mut volume = TsdfVolume::new(config()).unwrap();
    let pose = Isometry3::identity();
    volume
        .integrate(&render(&scene, &Pinhole::bumblebee(), &pose), &pose)
        .unwrap();
    let mesh = volume.extract_mesh();
    let t = mesh.topology();
    assert!(t.is_consistently_oriented() && t.non_manifold_edges == 0);
    // Open only towards the silhouette, where the sphere is slanted beyond ~55° to the view
    // (see the fusion module's limits); ragged there.
    let rim =
        |i: u32| mesh.vertices[i as usize].coords.xy().norm() > 0.1 * 50f32.to_radians().sin();
    assert!(t.boundary_edges > 0);
    let mut edges = std::collections::HashMap::new();
    for tri in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    assert!(edges
        .iter()
        .all(|(&(a, b), &n)| n == 2 || (rim(a) && rim(b))));
    // Only the near half was seen; its normals point out of the sphere, towards the camera
    // (at the origin) wherever the sphere is not seen edge-on.
    let centre = Vector3::new(0.0, 0.0, -0.8f32);
    assert!(mesh.vertices.iter().all(|p| p.z > centre.z + 0.004));
    for (i, (p, n)) in mesh.vertices.iter().zip(&mesh.normals).enumerate() {
        assert!(n.dot(&(p.coords - centre)) > 0.0);
        assert!(rim(i as u32) || n.dot(&-p.coords) > 0.0);
    }
    let (rms, _) = surface_error(&sphere, &mesh);
    assert!(rms < 0.5e-3, "{rms}");
}

#[test]
fn confidence_weights_the_average() {
    // Two frontal views of a wall from one place, 1 m and 1.004 m away, one with confidence
    // 1 and the other 0.25. Untapered, the fused wall would be at the weighted mean, 1/5 or
    // 4/5 of the way; the taper behind the surface moves the zero of the weighted sum of
    // distances Σ cᵢ (1 + min(dᵢ, 0) / truncation) dᵢ back by 0.04 or 0.17 mm (module notes).
    let cam = Pinhole::bumblebee();
    let pose = Isometry3::identity();
    let truncation = config().truncation_m as f64;
    for confidences in [[1.0, 0.25], [0.25, 1.0]] {
        let fused = |depth: f64| -> f64 {
            [1.0, 1.004]
                .iter()
                .zip(confidences)
                .map(|(z, c)| {
                    let d = z - depth;
                    c as f64 * (1.0 + d.min(0.0) / truncation) * d
                })
                .sum()
        };
        // Bisection: the sum falls from positive at 1 m to negative at 1.004 m.
        let (mut lo, mut hi) = (1.0, 1.004);
        for _ in 0..60 {
            let mid = (lo + hi) / 2.0;
            if fused(mid) > 0.0 {
                lo = mid
            } else {
                hi = mid
            }
        }
        let expected = lo;
        let mut volume = TsdfVolume::new(config()).unwrap();
        for (z, confidence) in [1.0, 1.004].into_iter().zip(confidences) {
            let wall = Shape::plane(Point3::new(0.0, 0.0, -z), Vector3::z());
            let mut image = render(&scene_of(vec![wall]), &cam, &pose);
            image.confidence.fill(confidence);
            volume.integrate(&image, &pose).unwrap();
        }
        let mesh = volume.extract_mesh();
        // Away from the edges of the view, where voxels are crossed by rays from one side
        // only. Rays cross each voxel off its centre, which leaves a ripple of ~0.05 mm RMS,
        // 0.15 mm worst; an unweighted mean would be 1.2 mm away, an untapered one 0.04 or
        // 0.17 mm.
        let inside = mesh
            .vertices
            .iter()
            .filter(|p| p.x.abs() < 0.3 && p.y.abs() < 0.2);
        let errors: Vec<f64> = inside.map(|p| p.z as f64 + expected).collect();
        assert!(errors.len() > 10_000);
        let (rms, worst) = rms_max(errors);
        assert!(
            rms < 0.1e-3 && worst < 0.25e-3,
            "rms {rms} m, worst {worst} m from {expected} m"
        );
    }
}

#[test]
fn the_memory_cap_bounds_the_blocks_and_counts_what_it_drops() {
    let sphere = Shape::sphere(Point3::new(0.0, 0.0, -0.7), 0.1);
    let image = render(
        &scene_of(vec![sphere]),
        &Pinhole::bumblebee(),
        &Isometry3::identity(),
    );
    let pose = Isometry3::identity();
    let mut free = TsdfVolume::new(config()).unwrap();
    let all = free.integrate(&image, &pose).unwrap();
    assert!(!all.memory_capped() && all.blocks_allocated == free.blocks());
    // Room for a quarter of the blocks.
    let cap = FusionConfig {
        max_bytes: free.blocks() / 4 * BLOCK_BYTES + BLOCK_BYTES / 2,
        ..config()
    };
    let mut capped = TsdfVolume::new(cap).unwrap();
    let stats = capped.integrate(&image, &pose).unwrap();
    assert!(stats.memory_capped());
    assert_eq!(capped.blocks(), free.blocks() / 4);
    assert!(capped.bytes() <= cap.max_bytes);
    assert_eq!(stats.points_integrated, all.points_integrated);
    assert!(stats.points_clipped > 0 && stats.points_clipped < all.points_integrated);
    assert!(stats.voxels_updated < all.voxels_updated);
    // A second view adds nothing beyond the cap.
    let again = capped.integrate(&image, &pose).unwrap();
    assert_eq!(
        (again.blocks_allocated, capped.blocks()),
        (0, free.blocks() / 4)
    );
    assert!(capped.extract_mesh().vertices.len() < free.extract_mesh().vertices.len());
    // No room at all: nothing is allocated, every point is clipped.
    let mut none = TsdfVolume::new(FusionConfig {
        max_bytes: 0,
        ..config()
    })
    .unwrap();
    let stats = none.integrate(&image, &pose).unwrap();
    assert_eq!(
        (none.blocks(), stats.points_clipped, stats.voxels_updated),
        (0, all.points_integrated, 0)
    );
    assert!(none.extract_mesh().is_empty());
}

#[test]
fn bad_poses_images_and_configs_are_refused() {
    let mut volume = TsdfVolume::new(config()).unwrap();
    let mut image = RangeImage::empty(2, 1);
    image.points[0] = Point3::new(0.0, 0.0, -1.0);
    image.confidence[0] = 1.0;
    let mut nan = Isometry3::identity();
    nan.translation = Translation3::new(f64::NAN, 0.0, 0.0);
    assert_eq!(volume.integrate(&image, &nan), Err(FusionError::Pose));
    let skewed = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0)),
    );
    assert_eq!(volume.integrate(&image, &skewed), Err(FusionError::Pose));
    let mut short = image.clone();
    short.confidence.pop();
    assert!(matches!(
        volume.integrate(&short, &Isometry3::identity()),
        Err(FusionError::RangeImage(_))
    ));
    assert_eq!(volume.blocks(), 0, "refused views change nothing");
    for bad in [
        FusionConfig {
            voxel_m: 0.0,
            ..config()
        },
        FusionConfig {
            voxel_m: f32::NAN,
            ..config()
        },
        FusionConfig {
            truncation_m: 0.001,
            ..config()
        },
        FusionConfig {
            truncation_m: 2.0,
            ..config()
        },
        FusionConfig {
            truncation_m: f32::INFINITY,
            ..config()
        },
    ] {
        assert!(matches!(TsdfVolume::new(bad), Err(FusionError::Config(_))));
    }
    // Points without range, confidence or direction are skipped, not integrated.
    image.points[1] = Point3::origin();
    image.confidence[1] = 1.0;
    let stats = volume.integrate(&image, &Isometry3::identity()).unwrap();
    assert_eq!((stats.points_integrated, stats.points_skipped), (1, 1));
    image.confidence[0] = f32::NAN;
    let stats = volume.integrate(&image, &Isometry3::identity()).unwrap();
    assert_eq!(stats.points_integrated, 0);
}

#[test]
fn the_pose_places_the_view_in_the_world() {
    let centre = Point3::new(0.3, 0.2, 0.1);
    let sphere = Shape::sphere(centre, 0.08);
    let eye = Point3::new(0.9, -0.4, 0.5);
    let pose = looking_at(eye, centre);
    let image = render(
        &scene_of(vec![sphere.clone()]),
        &Pinhole::bumblebee(),
        &pose,
    );
    let mut volume = TsdfVolume::new(config()).unwrap();
    volume.integrate(&image, &pose).unwrap();
    let mesh = volume.extract_mesh();
    assert!(mesh.vertices.len() > 1000);
    let (rms, _) = surface_error(&sphere, &mesh);
    assert!(rms < 0.5e-3, "{rms}");
    // The seen cap faces the eye, and its normals point out of the sphere.
    let eye = eye.cast::<f64>();
    let facing_eye = mesh
        .vertices
        .iter()
        .filter(|p| (eye - p.cast()).dot(&(p.cast() - centre)) > 0.0);
    assert_eq!(facing_eye.count(), mesh.vertices.len());
    assert!(mesh
        .vertices
        .iter()
        .zip(&mesh.normals)
        .all(|(p, n)| n.cast().dot(&(p.cast() - centre)) > 0.0));
}
