//! Range images of scenes with exact geometry: a pinhole camera ray-casting analytic shapes,
//! as the Bumblebee would see them with perfect stereo, and the shapes' exact distances to
//! judge the results by. (Our own few shapes rather than hmctr-scene's: this crate's tests
//! then stand alone.)
#![allow(dead_code)] // each test binary uses its own part of this

use hmctr_surface::{Mesh, RangeImage};
use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// Hits closer than this to a ray's origin are ignored.
const EPS: f64 = 1e-9;

/// Solids (a plane is a half-space; a panel is a thin plate seen from both sides).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// The solid lies behind `normal`.
    Plane {
        point: Point3<f64>,
        normal: Vector3<f64>,
    },
    /// A `width` × `height` rectangle facing `normal`, `up` its vertical.
    Panel {
        center: Point3<f64>,
        normal: Vector3<f64>,
        up: Vector3<f64>,
        half: [f64; 2],
    },
    Sphere {
        center: Point3<f64>,
        radius: f64,
    },
    /// A capped cylinder (a pipe seen as a solid rod) from `a` to `b`.
    Cylinder {
        a: Point3<f64>,
        b: Point3<f64>,
        radius: f64,
    },
    /// An axis-aligned box.
    Cuboid {
        min: Point3<f64>,
        max: Point3<f64>,
    },
}

impl Shape {
    pub fn plane(point: Point3<f64>, normal: Vector3<f64>) -> Self {
        Shape::Plane {
            point,
            normal: normal.normalize(),
        }
    }

    pub fn panel(
        center: Point3<f64>,
        normal: Vector3<f64>,
        up: Vector3<f64>,
        width: f64,
        height: f64,
    ) -> Self {
        let normal = normal.normalize();
        let up = (up - normal * up.dot(&normal)).normalize();
        Shape::Panel {
            center,
            normal,
            up,
            half: [width / 2.0, height / 2.0],
        }
    }

    pub fn sphere(center: Point3<f64>, radius: f64) -> Self {
        Shape::Sphere { center, radius }
    }

    pub fn cylinder(a: Point3<f64>, b: Point3<f64>, radius: f64) -> Self {
        Shape::Cylinder { a, b, radius }
    }

    pub fn cuboid(center: Point3<f64>, size: Vector3<f64>) -> Self {
        Shape::Cuboid {
            min: center - size / 2.0,
            max: center + size / 2.0,
        }
    }

    /// The distance along the unit ray `o + t d` to the first hit, if any.
    pub fn intersect(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let first = |ts: &mut dyn Iterator<Item = f64>| ts.filter(|&t| t > EPS).reduce(f64::min);
        let on_plane = |point: &Point3<f64>, normal: &Vector3<f64>| {
            let t = (point - o).dot(normal) / d.dot(normal);
            t.is_finite().then_some(t)
        };
        match self {
            Shape::Plane { point, normal } => on_plane(point, normal).filter(|&t| t > EPS),
            Shape::Panel {
                center,
                normal,
                up,
                half,
            } => on_plane(center, normal).filter(|&t| {
                let rel = o + d * t - center;
                let right = up.cross(normal);
                t > EPS && rel.dot(&right).abs() <= half[0] && rel.dot(up).abs() <= half[1]
            }),
            Shape::Sphere { center, radius } => {
                let oc = o - center;
                let (b, c) = (oc.dot(d), oc.norm_squared() - radius * radius);
                let disc = b * b - c;
                (disc >= 0.0)
                    .then(|| first(&mut [-b - disc.sqrt(), -b + disc.sqrt()].into_iter()))?
            }
            Shape::Cylinder { a, b, radius } => {
                let w = (b - a).normalize();
                let len = (b - a).norm();
                let rel = o - a;
                let (dp, rp) = (d - w * d.dot(&w), rel - w * rel.dot(&w));
                let qa = dp.norm_squared();
                let qb = 2.0 * rp.dot(&dp);
                let qc = rp.norm_squared() - radius * radius;
                let disc = qb * qb - 4.0 * qa * qc;
                let mut hits = Vec::new();
                if qa > 0.0 && disc >= 0.0 {
                    for t in [
                        (-qb - disc.sqrt()) / (2.0 * qa),
                        (-qb + disc.sqrt()) / (2.0 * qa),
                    ] {
                        let s = (rel + d * t).dot(&w);
                        if (0.0..=len).contains(&s) {
                            hits.push(t);
                        }
                    }
                }
                for s in [0.0, len] {
                    let t = (s - rel.dot(&w)) / d.dot(&w);
                    let q = rel + d * t;
                    if t.is_finite() && (q - w * q.dot(&w)).norm() <= *radius {
                        hits.push(t);
                    }
                }
                first(&mut hits.into_iter())
            }
            Shape::Cuboid { min, max } => {
                // Slabs: the latest entry and the earliest exit over the three axes.
                let (mut enter, mut exit) = (f64::NEG_INFINITY, f64::INFINITY);
                for i in 0..3 {
                    let (t0, t1) = ((min[i] - o[i]) / d[i], (max[i] - o[i]) / d[i]);
                    enter = enter.max(t0.min(t1));
                    exit = exit.min(t0.max(t1));
                }
                (enter <= exit).then(|| first(&mut [enter, exit].into_iter()))?
            }
        }
    }

    /// Signed distance from `p` to the surface (negative inside a solid) and the outward
    /// normal at the nearest surface point.
    pub fn nearest(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        match self {
            Shape::Plane { point, normal } => ((p - point).dot(normal), *normal),
            Shape::Sphere { center, radius } => {
                ((p - center).norm() - radius, (p - center).normalize())
            }
            Shape::Cylinder { a, b, radius } => {
                let (w, len) = ((b - a).normalize(), (b - a).norm());
                let s = (p - a).dot(&w);
                let radial = (p - a) - w * s;
                let e = radial.normalize();
                // How far outside the side and beyond the nearer cap (positive = outside).
                let side = radial.norm() - radius;
                let cap = (-s).max(s - len);
                let cap_normal = if s < len / 2.0 { -w } else { w };
                if side > 0.0 && cap > 0.0 {
                    let rim = a + w * s.clamp(0.0, len) + e * *radius;
                    ((p - rim).norm(), (p - rim).normalize())
                } else if side >= cap {
                    (side, e)
                } else {
                    (cap, cap_normal)
                }
            }
            Shape::Panel {
                center,
                normal,
                up,
                half,
            } => {
                let (right, rel) = (up.cross(normal), p - center);
                let q = center
                    + right * rel.dot(&right).clamp(-half[0], half[0])
                    + up * rel.dot(up).clamp(-half[1], half[1]);
                let side = if rel.dot(normal) < 0.0 {
                    -normal
                } else {
                    *normal
                };
                ((p - q).norm(), (p - q).try_normalize(0.0).unwrap_or(side))
            }
            Shape::Cuboid { min, max } => {
                let q = Point3::from(p.coords.zip_zip_map(
                    &min.coords,
                    &max.coords,
                    |v, lo, hi| v.clamp(lo, hi),
                ));
                if q != *p {
                    return ((p - q).norm(), (p - q).normalize());
                }
                // Inside: the nearest face.
                let gaps = [p - min, max - p];
                let (side, axis) = (0..2)
                    .flat_map(|s| (0..3).map(move |a| (s, a)))
                    .min_by(|x, y| gaps[x.0][x.1].total_cmp(&gaps[y.0][y.1]))
                    .unwrap_or((0, 0));
                let mut n = Vector3::zeros();
                n[axis] = if side == 0 { -1.0 } else { 1.0 };
                (-gaps[side][axis], n)
            }
        }
    }
}

/// Shapes seen together: a ray stops at the nearest.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene(pub Vec<Shape>);

impl Scene {
    /// The distance to the nearest hit within `max_distance`.
    pub fn ray_cast(&self, o: &Point3<f64>, d: &Vector3<f64>, max_distance: f64) -> Option<f64> {
        self.0
            .iter()
            .filter_map(|s| s.intersect(o, d))
            .filter(|&t| t <= max_distance)
            .reduce(f64::min)
    }
}

pub fn scene_of(shapes: Vec<Shape>) -> Scene {
    Scene(shapes)
}

/// Pinhole intrinsics; the camera frame has OpenGL axes (x right, y up, looking down −z),
/// as the stereo crate's.
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
}

impl Pinhole {
    /// The calibrated Bumblebee (seed 4.3.2): 640 × 480, 41.292° × 31.492°.
    pub fn bumblebee() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 320.0 / (41.292f64.to_radians() / 2.0).tan(),
            fy: 240.0 / (31.492f64.to_radians() / 2.0).tan(),
        }
    }

    /// The ray through the centre of pixel (`col`, `row`), camera frame.
    pub fn ray(&self, col: usize, row: usize) -> Unit<Vector3<f64>> {
        let u = (col as f64 + 0.5 - self.width as f64 / 2.0) / self.fx;
        let v = (row as f64 + 0.5 - self.height as f64 / 2.0) / self.fy;
        Unit::new_normalize(Vector3::new(u, -v, -1.0))
    }
}

/// A camera at `eye` looking at `target` (z up where possible): the camera → world pose.
pub fn looking_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let gaze = target - eye;
    let up = if gaze.cross(&Vector3::z()).norm() < 1e-6 * gaze.norm() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    Isometry3::look_at_rh(&eye, &target, &up).inverse()
}

/// Eight views of `target` from the corners of a cube around it, `distance` away: every
/// side of a convex object is seen.
pub fn views_around(target: Point3<f64>, distance: f64) -> Vec<Isometry3<f64>> {
    (0..8)
        .map(|c| {
            let corner = Vector3::new(
                if c & 1 == 1 { 1.0 } else { -1.0 },
                if c & 2 == 2 { 1.0 } else { -1.0 },
                if c & 4 == 4 { 1.0 } else { -1.0 },
            );
            looking_at(target + corner.normalize() * distance, target)
        })
        .collect()
}

/// What the camera at `pose` sees of `scene`: points in the camera frame, confidence 1.
pub fn render(scene: &Scene, camera: &Pinhole, pose: &Isometry3<f64>) -> RangeImage {
    let mut image = RangeImage::empty(camera.width, camera.height);
    let origin = Point3::from(pose.translation.vector);
    for row in 0..camera.height {
        for col in 0..camera.width {
            let ray = camera.ray(col, row);
            if let Some(t) = scene.ray_cast(&origin, &(pose.rotation * ray.into_inner()), 20.0) {
                let i = row * camera.width + col;
                image.points[i] = Point3::from(ray.into_inner() * t).cast();
                image.confidence[i] = 1.0;
            }
        }
    }
    image
}

/// Root mean square and largest of `values`.
pub fn rms_max(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for v in values {
        sum += v * v;
        max = max.max(v.abs());
        n += 1;
    }
    ((sum / n.max(1) as f64).sqrt(), max)
}

/// The angle between two directions, degrees.
pub fn degrees_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.angle(b).to_degrees()
}

/// A triangle's (unnormalised) face normal, from its winding.
pub fn face_normal(mesh: &Mesh, t: [u32; 3]) -> Vector3<f64> {
    let [a, b, c] = t.map(|i| mesh.vertices[i as usize].cast::<f64>());
    (b - a).cross(&(c - a))
}

/// The volume a closed mesh encloses (divergence theorem), positive when it faces out.
pub fn enclosed_volume(mesh: &Mesh) -> f64 {
    let v = |i: u32| mesh.vertices[i as usize].coords.cast::<f64>();
    mesh.triangles
        .iter()
        .map(|t| v(t[0]).dot(&v(t[1]).cross(&v(t[2]))))
        .sum::<f64>()
        / 6.0
}
