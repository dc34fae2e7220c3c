//! Test surfaces with exact geometry: analytic shapes triangulated on a grid, unions of
//! them, rigid motions, views, noise and clutter. Shared by the tests and the bench.
#![allow(dead_code)] // each test binary uses its own part of this

use hmctr_surface::Mesh;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// Mesh resolution of the test parts, m: about what stereo at 1–2 m gives after decimation.
pub const RESOLUTION: f32 = 0.005;

/// A grid of `nu` × `nv` samples of `f(u, v) = (point, outward normal)` for u, v in [0, 1]
/// (u wraps around when `wrap`), two triangles per cell, counter-clockwise seen from outside.
pub fn grid(
    nu: usize,
    nv: usize,
    wrap: bool,
    f: impl Fn(f32, f32) -> (Point3<f32>, Vector3<f32>),
) -> Mesh {
    let mut mesh = Mesh::default();
    let su = if wrap { nu } else { nu - 1 } as f32;
    for j in 0..nv {
        for i in 0..nu {
            let (p, n) = f(i as f32 / su, j as f32 / (nv - 1) as f32);
            mesh.vertices.push(p);
            mesh.normals.push(Unit::new_normalize(n));
        }
    }
    let cells_u = if wrap { nu } else { nu - 1 };
    for j in 0..nv - 1 {
        for i in 0..cells_u {
            let i1 = (i + 1) % nu;
            let at = |i: usize, j: usize| (j * nu + i) as u32;
            mesh.triangles.push([at(i, j), at(i1, j), at(i1, j + 1)]);
            mesh.triangles.push([at(i, j), at(i1, j + 1), at(i, j + 1)]);
        }
    }
    mesh
}

fn steps(length: f32, resolution: f32) -> usize {
    ((length / resolution).round() as usize).max(1) + 1
}

/// An open cylinder of `radius` about the z axis from z = 0 to `length`, normals outward.
pub fn cylinder(radius: f32, length: f32, resolution: f32) -> Mesh {
    let around = ((std::f32::consts::TAU * radius / resolution).round() as usize).max(3);
    grid(around, steps(length, resolution), true, |u, v| {
        let a = u * std::f32::consts::TAU;
        let n = Vector3::new(a.cos(), a.sin(), 0.0);
        (Point3::new(radius * n.x, radius * n.y, v * length), n)
    })
}

/// A rectangle `sx` × `sy` centred on the origin in the xy plane, normal +z.
pub fn plane(sx: f32, sy: f32, resolution: f32) -> Mesh {
    grid(
        steps(sx, resolution),
        steps(sy, resolution),
        false,
        |u, v| {
            (
                Point3::new((u - 0.5) * sx, (v - 0.5) * sy, 0.0),
                Vector3::z(),
            )
        },
    )
}

/// A sphere of `radius` about the origin (latitude–longitude grid, poles left open).
pub fn sphere(radius: f32, resolution: f32) -> Mesh {
    let around = ((std::f32::consts::TAU * radius / resolution).round() as usize).max(3);
    let rows = steps(std::f32::consts::PI * radius * 0.9, resolution);
    grid(around, rows, true, |u, v| {
        let (a, b) = (
            u * std::f32::consts::TAU,
            (v - 0.5) * std::f32::consts::PI * 0.9,
        );
        let n = Vector3::new(b.cos() * a.cos(), b.cos() * a.sin(), b.sin());
        (Point3::from(n * radius), n)
    })
}

/// The closed surface of a box of `size` centred on the origin.
pub fn cuboid(size: Vector3<f32>, resolution: f32) -> Mesh {
    let h = size / 2.0;
    let faces = [
        (
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            size.y,
            size.z,
            h.x,
        ),
        (
            -Vector3::x(),
            Vector3::z(),
            Vector3::y(),
            size.z,
            size.y,
            h.x,
        ),
        (
            Vector3::y(),
            Vector3::z(),
            Vector3::x(),
            size.z,
            size.x,
            h.y,
        ),
        (
            -Vector3::y(),
            Vector3::x(),
            Vector3::z(),
            size.x,
            size.z,
            h.y,
        ),
        (
            Vector3::z(),
            Vector3::x(),
            Vector3::y(),
            size.x,
            size.y,
            h.z,
        ),
        (
            -Vector3::z(),
            Vector3::y(),
            Vector3::x(),
            size.y,
            size.x,
            h.z,
        ),
    ];
    merge(&faces.map(|(n, u, v, su, sv, d)| {
        grid(
            steps(su, resolution),
            steps(sv, resolution),
            false,
            |a, b| {
                (
                    Point3::from(n * d + u * (a - 0.5) * su + v * (b - 0.5) * sv),
                    n,
                )
            },
        )
    }))
}

/// All the meshes as one.
pub fn merge(meshes: &[Mesh]) -> Mesh {
    let mut out = Mesh::default();
    for m in meshes {
        let base = out.vertices.len() as u32;
        out.vertices.extend(&m.vertices);
        out.normals.extend(&m.normals);
        out.triangles
            .extend(m.triangles.iter().map(|t| t.map(|v| v + base)));
    }
    out
}

/// The vertices for which `keep` holds, and the triangles among them.
pub fn crop(mesh: &Mesh, keep: impl Fn(&Point3<f32>, &Vector3<f32>) -> bool) -> Mesh {
    mesh.keeping(|i| keep(&mesh.vertices[i], &mesh.normals[i]))
}

pub fn transform(mesh: &Mesh, pose: &Isometry3<f64>) -> Mesh {
    let pose: Isometry3<f32> = pose.cast();
    Mesh {
        vertices: mesh.vertices.iter().map(|p| pose * p).collect(),
        normals: mesh.normals.iter().map(|n| pose.rotation * *n).collect(),
        triangles: mesh.triangles.clone(),
    }
}

/// Whether `p` is inside the solid cylinder of `radius` about the z axis, 0 ≤ z ≤ `length`,
/// placed by `pose`, by more than a tenth of a millimetre.
fn in_cylinder(p: &Point3<f32>, pose: &Isometry3<f32>, radius: f32, length: f32) -> bool {
    let q = pose.inverse_transform_point(p);
    q.x.hypot(q.y) < radius - 1e-4 && q.z > 1e-4 && q.z < length - 1e-4
}

/// Run and branch radii and lengths of the test tee, m: a 3 × 2 inch reducing tee with an
/// unequal run, so that no rotation maps it onto itself.
pub const RUN_RADIUS: f32 = 0.0445;
pub const BRANCH_RADIUS: f32 = 0.0302;
pub const RUN_LEFT: f32 = 0.10;
pub const RUN_RIGHT: f32 = 0.18;
pub const BRANCH_LENGTH: f32 = 0.13;

/// The tee: a run along x from −RUN_LEFT to RUN_RIGHT, a branch up +z from the run's axis,
/// each pipe's surface where it is outside the other.
pub fn tee(resolution: f32) -> Mesh {
    let run_pose = Isometry3::from_parts(
        Translation3::new(-RUN_LEFT, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f32::consts::FRAC_PI_2),
    );
    let branch_pose = Isometry3::identity();
    let run_length = RUN_LEFT + RUN_RIGHT;
    let run = cylinder(RUN_RADIUS, run_length, resolution);
    let branch = cylinder(BRANCH_RADIUS, BRANCH_LENGTH, resolution);
    let run = crop(&transform(&run, &run_pose.cast()), |p, _| {
        !in_cylinder(p, &branch_pose, BRANCH_RADIUS, BRANCH_LENGTH)
    });
    let branch = crop(&branch, |p, _| {
        !in_cylinder(p, &run_pose, RUN_RADIUS, run_length)
    });
    merge(&[run, branch])
}

/// Area-weighted vertex normals from the triangles (as a mesher computes them), keeping
/// the old normal's side; vertices without triangles keep theirs.
pub fn renormal(mesh: &Mesh) -> Mesh {
    let mut sums = vec![Vector3::<f32>::zeros(); mesh.vertices.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| mesh.vertices[v as usize]);
        let n = (b - a).cross(&(c - a));
        for v in t {
            sums[*v as usize] += n;
        }
    }
    let normals = sums
        .iter()
        .zip(&mesh.normals)
        .map(|(s, old)| match Unit::try_new(*s, 1e-12) {
            Some(n) if n.dot(old) >= 0.0 => n,
            Some(n) => -n,
            None => *old,
        })
        .collect();
    Mesh {
        normals,
        ..mesh.clone()
    }
}

/// xorshift64* for test data (the crate's own generator is private).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_f32(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Standard normal (Box–Muller).
    pub fn gaussian(&mut self) -> f32 {
        let u = self.next_f32().max(1e-7);
        let v = self.next_f32();
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }
}

/// Every vertex moved by isotropic Gaussian noise of `sigma`, m, and the normals taken
/// again from the moved triangles.
pub fn noisy(mesh: &Mesh, sigma: f32, seed: u64) -> Mesh {
    let mut rng = Rng::new(seed);
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| p + Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * sigma)
        .collect();
    renormal(&Mesh {
        vertices,
        ..mesh.clone()
    })
}

/// What a sensor at `eye` sees: the vertices facing it (no occlusion test; the test scenes
/// keep their objects apart).
pub fn view(mesh: &Mesh, eye: &Point3<f32>) -> Mesh {
    crop(mesh, |p, n| n.dot(&(eye - p)) > 0.0)
}

/// The part of `mesh` on the low side of a plane across `direction`, placed so that
/// `fraction` of the vertices remain.
pub fn keep_fraction(mesh: &Mesh, direction: &Vector3<f32>, fraction: f32) -> Mesh {
    let mut heights: Vec<f32> = mesh
        .vertices
        .iter()
        .map(|p| p.coords.dot(direction))
        .collect();
    heights.sort_by(f32::total_cmp);
    let cut = heights[((heights.len() as f32 * fraction) as usize).min(heights.len() - 1)];
    crop(mesh, |p, _| p.coords.dot(direction) < cut)
}

/// A rigid motion: rotation `axis_angle` (axis × angle, rad) then translation.
pub fn pose(axis_angle: Vector3<f64>, translation: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::new(translation, axis_angle)
}

/// Angle of the rotation between two poses, rad, and the distance between their origins, m.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        d.rotation.angle(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}

/// Clutter around a scene: a floor at z = −0.3, a box, a ball and a straight pipe of
/// another size, none within `clear` of the origin.
pub fn clutter(resolution: f32) -> Mesh {
    let floor = transform(
        &plane(1.2, 1.2, resolution * 1.5),
        &pose(Vector3::zeros(), Vector3::new(0.0, 0.0, -0.3)),
    );
    let cube = transform(
        &cuboid(Vector3::new(0.15, 0.1, 0.12), resolution),
        &pose(Vector3::new(0.0, 0.0, 0.4), Vector3::new(0.35, 0.3, -0.2)),
    );
    let ball = transform(
        &sphere(0.07, resolution),
        &pose(Vector3::zeros(), Vector3::new(-0.35, 0.3, -0.15)),
    );
    let pipe = transform(
        &cylinder(0.06, 0.4, resolution),
        &pose(
            Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            Vector3::new(0.1, -0.35, -0.2),
        ),
    );
    merge(&[floor, cube, ball, pipe])
}
