//! No input panics: random range images (any size, NaN, infinite and huge points, wrong
//! buffer lengths), configs and poses through every operation, and what comes out is a
//! well-formed mesh that survives a PLY round trip.

use hmctr_surface::{ply, FusionConfig, GridMeshConfig, Mesh, RangeImage, TsdfVolume};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use proptest::collection::vec;
use proptest::prelude::*;

fn coordinate() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -3.0f32..3.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(0.0),
        1 => prop_oneof![Just(1e30f32), Just(-1e30), Just(f32::MAX), Just(1e6), Just(1e-30)],
    ]
}

fn scalar() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.0f32..1.0,
        1 => prop_oneof![Just(f32::NAN), Just(-1.0f32), Just(5.0), Just(f32::INFINITY), Just(0.0)],
    ]
}

/// Images of 0 … 11 × 0 … 11 pixels, sometimes all NaN, sometimes with a buffer one short or
/// one long.
fn range_image() -> impl Strategy<Value = RangeImage> {
    (0usize..12, 0usize..12, -1i32..=1, any::<bool>()).prop_flat_map(|(w, h, skew, blank)| {
        let n = w * h;
        let len = |extra: i32| {
            if extra < 0 {
                n.saturating_sub(1)
            } else {
                n + extra as usize
            }
        };
        let point = (coordinate(), coordinate(), coordinate()).prop_map(move |(x, y, z)| {
            if blank {
                Point3::new(f32::NAN, f32::NAN, f32::NAN)
            } else {
                Point3::new(x, y, z)
            }
        });
        (vec(point, len(skew)), vec(scalar(), n)).prop_map(move |(points, confidence)| RangeImage {
            width: w,
            height: h,
            points,
            confidence,
        })
    })
}

/// A wall 1 m away seen by a 0.5 mm-per-pixel camera, with some pixels corrupted: meshes and
/// surfaces do come out of these.
fn corrupted_wall() -> impl Strategy<Value = RangeImage> {
    (2usize..12, 2usize..12).prop_flat_map(|(w, h)| {
        let corruption = prop_oneof![
            8 => Just(None),
            1 => (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, z)| Some(Point3::new(x, y, z))),
        ];
        (vec(corruption, w * h), vec(scalar(), w * h)).prop_map(move |(bad, confidence)| {
            let points = bad
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    let (c, r) = ((i % w) as f32, (i / w) as f32);
                    b.unwrap_or(Point3::new(0.0005 * c, -0.0005 * r, -1.0))
                })
                .collect();
            RangeImage { width: w, height: h, points, confidence }
        })
    })
}

fn any_image() -> impl Strategy<Value = RangeImage> {
    prop_oneof![range_image(), corrupted_wall()]
}

fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    let finite = (
        -2.0f64..2.0,
        -2.0f64..2.0,
        -2.0f64..2.0,
        -3.2f64..3.2,
        -1.6f64..1.6,
        -3.2f64..3.2,
    )
        .prop_map(|(x, y, z, r, p, w)| {
            Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(r, p, w),
            )
        });
    prop_oneof![
        6 => finite,
        1 => Just(Isometry3::from_parts(Translation3::new(f64::NAN, 0.0, 0.0), UnitQuaternion::identity())),
        1 => Just(Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::new_unchecked(Quaternion::new(f64::INFINITY, 0.0, 0.0, 0.0)),
        )),
        1 => Just(Isometry3::from_parts(Translation3::new(1e300, 0.0, 0.0), UnitQuaternion::identity())),
    ]
}

fn length() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.001f32..0.1,
        1 => prop_oneof![Just(0.0f32), Just(-0.01), Just(f32::NAN), Just(f32::INFINITY), Just(1e-30), Just(1e6)],
    ]
}

/// The invariants every mesh we make keeps: a unit normal per finite vertex, triangles of
/// three distinct existing vertices; and the PLY writer takes it back exactly.
fn assert_well_formed(mesh: &Mesh) {
    assert_eq!(mesh.normals.len(), mesh.vertices.len());
    assert!(mesh
        .vertices
        .iter()
        .all(|p| p.coords.iter().all(|c| c.is_finite())));
    assert!(mesh.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-4));
    let n = mesh.vertices.len() as u32;
    assert!(mesh
        .triangles
        .iter()
        .all(|t| t.iter().all(|&i| i < n) && t[0] != t[1] && t[1] != t[2] && t[2] != t[0]));
    let mut bytes = Vec::new();
    ply::write_mesh(mesh, &mut bytes).unwrap();
    assert_eq!(&ply::read_mesh(&mut bytes.as_slice()).unwrap(), mesh);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn meshing_any_image_never_panics(
        image in any_image(),
        step in 0usize..4,
        ratio in length().prop_map(|l| l * 100.0),
        incidence in prop_oneof![0.1f32..1.6, Just(f32::NAN), Just(0.0)],
    ) {
        let config = GridMeshConfig { step, max_edge_ratio: ratio, max_incidence_rad: incidence };
        if let Ok(mesh) = Mesh::from_range_image(&image, &config) {
            assert_well_formed(&mesh);
            prop_assert!(mesh.vertices.len() <= image.valid());
            for resolution in [0.01, 1e-30, 1e30, f32::NAN] {
                let d = mesh.decimated(resolution);
                prop_assert_eq!(d.normals.len(), d.vertices.len());
                let _ = (d.resolution(), d.topology());
            }
            let _ = (mesh.resolution(), mesh.topology());
        }
    }

    #[test]
    fn fusing_any_image_never_panics(
        images in vec(any_image(), 1..3),
        poses in vec(pose(), 2),
        voxel in prop_oneof![2 => 0.0005f32..0.002, 1 => length()],
        band in prop_oneof![1.0f32..4.0, Just(0.5f32), Just(300.0), Just(f32::NAN)],
        max_bytes in prop_oneof![1 => Just(0usize), 4 => 0usize..1 << 20],
    ) {
        let config = FusionConfig { voxel_m: voxel, truncation_m: voxel * band, max_bytes };
        if let Ok(mut volume) = TsdfVolume::new(config) {
            for (image, pose) in images.iter().zip(&poses) {
                if let Ok(stats) = volume.integrate(image, pose) {
                    prop_assert_eq!(stats.points_integrated + stats.points_skipped, image.points.len());
                }
                prop_assert!(volume.bytes() <= max_bytes);
            }
            let mesh = volume.extract_mesh();
            assert_well_formed(&mesh);
            let t = mesh.topology();
            prop_assert!(t.is_consistently_oriented() && t.non_manifold_edges == 0);
        }
    }

    #[test]
    fn any_mesh_can_be_moved_thinned_and_measured(
        vertices in vec((coordinate(), coordinate(), coordinate()), 0..20),
        triangles in vec((0u32..25, 0u32..25, 0u32..25), 0..30),
        normals_short in any::<bool>(),
        pose in pose(),
        resolution in length(),
    ) {
        let vertices: Vec<Point3<f32>> = vertices.into_iter().map(|(x, y, z)| Point3::new(x, y, z)).collect();
        let mut mesh = Mesh {
            normals: vec![nalgebra::Vector3::z_axis(); vertices.len()],
            vertices,
            triangles: triangles.into_iter().map(|(a, b, c)| [a, b, c]).collect(),
        };
        if normals_short {
            mesh.normals.pop();
        }
        let _ = (mesh.resolution(), mesh.topology(), mesh.transformed(&pose));
        let d = mesh.decimated(resolution);
        // A resolution that is not a positive number leaves the mesh, malformed or not, as it
        // is; any other cleans it up.
        if resolution > 0.0 && resolution.is_finite() {
            prop_assert_eq!(d.normals.len(), d.vertices.len());
            prop_assert!(d.triangles.iter().all(|t| t.iter().all(|&i| (i as usize) < d.vertices.len())));
        } else {
            // (Compared by parts: NaN vertices are not equal to themselves.)
            prop_assert_eq!((d.vertices.len(), &d.triangles), (mesh.vertices.len(), &mesh.triangles));
        }
        let mut merged = mesh.clone();
        merged.merge(&d);
        let _ = ply::write_mesh(&merged, &mut Vec::new());
    }
}
