//! Shapes: ray intersection, nearest point (signed distance) and texture coordinates.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};

use crate::torus::Bend;

/// Hits closer than this to the ray's origin are ignored (a ray leaving a surface must not
/// find the surface it leaves).
pub(crate) const EPS: f64 = 1e-9;

/// A surface's geometry. Solids (plane = half-space, cylinder, cuboid, sphere, torus segment)
/// have an inside; a panel is a thin plate, seen from both sides.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Infinite plane; the solid lies behind `normal`.
    Plane {
        point: Point3<f64>,
        normal: Unit<Vector3<f64>>,
    },
    /// Rectangle centred at `center`, spanned by `right` × `up` (orthonormal), half sizes in m.
    Panel {
        center: Point3<f64>,
        right: Unit<Vector3<f64>>,
        up: Unit<Vector3<f64>>,
        half_width: f64,
        half_height: f64,
    },
    /// Capped cylinder (a pipe seen as a solid rod) from `a` to `b`.
    Cylinder {
        a: Point3<f64>,
        b: Point3<f64>,
        radius: f64,
    },
    /// Box with half extents along its own axes.
    Cuboid {
        center: Point3<f64>,
        rotation: UnitQuaternion<f64>,
        half: Vector3<f64>,
    },
    Sphere {
        center: Point3<f64>,
        radius: f64,
    },
    /// Part of a torus, capped by a disc at each end (an elbow seen as a solid bent rod): the
    /// tube of `tube_radius` round the arc of `bend_radius` about `center` that starts at
    /// `center + bend_radius · start`, heads `toward` (⊥ `start`) and turns through `sweep`
    /// rad in their plane. Ray hits are on the surface to rounding (see `torus`).
    TorusSegment {
        center: Point3<f64>,
        start: Unit<Vector3<f64>>,
        toward: Unit<Vector3<f64>>,
        bend_radius: f64,
        tube_radius: f64,
        sweep: f64,
    },
}

/// Why a shape cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A point of the shape (`point`, `center`, `end point`) has a NaN or infinite coordinate.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    #[error("normal has zero length")]
    ZeroNormal,
    #[error("up is zero or parallel to the normal")]
    UpAlongNormal,
    #[error("the two ends coincide")]
    EndsCoincide,
    /// A radius that is not a positive number (m).
    #[error("radius {0} must be positive")]
    Radius(f64),
    /// A size with a part that is not a positive number (m).
    #[error("size {} must be positive", join_sizes(.0))]
    Size(Vec<f64>),
    #[error("the bend plane's axes are zero or parallel")]
    BendPlane,
    /// A torus whose tube would cross its axis (m).
    #[error("tube radius {tube} must be less than the bend radius {bend}")]
    TubeRadius { tube: f64, bend: f64 },
    /// A sweep angle, rad, outside (0, 2π).
    #[error("sweep {0} rad must be in (0, 2π)")]
    Sweep(f64),
}

/// `a × b × c`.
fn join_sizes(sizes: &[f64]) -> String {
    sizes
        .iter()
        .map(f64::to_string)
        .collect::<Vec<_>>()
        .join(" × ")
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Shape {
    pub fn plane(point: Point3<f64>, normal: Vector3<f64>) -> Result<Self, ShapeError> {
        if !finite(point.coords.as_slice()) {
            return Err(ShapeError::NotFinite("point"));
        }
        if !finite(normal.as_slice()) {
            return Err(ShapeError::NotFinite("normal"));
        }
        let normal = Unit::try_new(normal, 1e-12).ok_or(ShapeError::ZeroNormal)?;
        Ok(Shape::Plane { point, normal })
    }

    /// A panel facing `normal` with `up` as its vertical (made orthogonal to the normal).
    pub fn panel(
        center: Point3<f64>,
        normal: Vector3<f64>,
        up: Vector3<f64>,
        width: f64,
        height: f64,
    ) -> Result<Self, ShapeError> {
        if !finite(center.coords.as_slice()) {
            return Err(ShapeError::NotFinite("center"));
        }
        if !(width > 0.0 && height > 0.0 && width.is_finite() && height.is_finite()) {
            return Err(ShapeError::Size(vec![width, height]));
        }
        if !finite(normal.as_slice()) || !finite(up.as_slice()) {
            return Err(ShapeError::NotFinite("normal or up"));
        }
        let n = Unit::try_new(normal, 1e-12).ok_or(ShapeError::ZeroNormal)?;
        let up = Unit::try_new(up - n.into_inner() * up.dot(&n), 1e-9)
            .ok_or(ShapeError::UpAlongNormal)?;
        let right = Unit::new_normalize(up.cross(&n));
        Ok(Shape::Panel {
            center,
            right,
            up,
            half_width: width / 2.0,
            half_height: height / 2.0,
        })
    }

    pub fn cylinder(a: Point3<f64>, b: Point3<f64>, radius: f64) -> Result<Self, ShapeError> {
        if !finite(a.coords.as_slice()) || !finite(b.coords.as_slice()) {
            return Err(ShapeError::NotFinite("end point"));
        }
        if (b - a).norm() < 1e-9 {
            return Err(ShapeError::EndsCoincide);
        }
        if !(radius > 0.0 && radius.is_finite()) {
            return Err(ShapeError::Radius(radius));
        }
        Ok(Shape::Cylinder { a, b, radius })
    }

    pub fn cuboid(
        center: Point3<f64>,
        rotation: UnitQuaternion<f64>,
        size: Vector3<f64>,
    ) -> Result<Self, ShapeError> {
        if !finite(center.coords.as_slice()) {
            return Err(ShapeError::NotFinite("center"));
        }
        if !size.iter().all(|s| *s > 0.0 && s.is_finite()) {
            return Err(ShapeError::Size(size.as_slice().to_vec()));
        }
        Ok(Shape::Cuboid {
            center,
            rotation,
            half: size / 2.0,
        })
    }

    pub fn sphere(center: Point3<f64>, radius: f64) -> Result<Self, ShapeError> {
        if !finite(center.coords.as_slice()) {
            return Err(ShapeError::NotFinite("center"));
        }
        if !(radius > 0.0 && radius.is_finite()) {
            return Err(ShapeError::Radius(radius));
        }
        Ok(Shape::Sphere { center, radius })
    }

    /// A torus segment about `center` starting towards `start` and turning towards `toward`
    /// (made orthogonal to `start`) by `sweep` rad; radii in m, `tube_radius < bend_radius`.
    pub fn torus_segment(
        center: Point3<f64>,
        start: Vector3<f64>,
        toward: Vector3<f64>,
        bend_radius: f64,
        tube_radius: f64,
        sweep: f64,
    ) -> Result<Self, ShapeError> {
        if !finite(center.coords.as_slice()) {
            return Err(ShapeError::NotFinite("center"));
        }
        if !finite(start.as_slice()) || !finite(toward.as_slice()) {
            return Err(ShapeError::NotFinite("bend plane axis"));
        }
        for r in [bend_radius, tube_radius] {
            if !(r > 0.0 && r.is_finite()) {
                return Err(ShapeError::Radius(r));
            }
        }
        if tube_radius >= bend_radius {
            return Err(ShapeError::TubeRadius {
                tube: tube_radius,
                bend: bend_radius,
            });
        }
        if !(sweep > 0.0 && sweep < std::f64::consts::TAU) {
            return Err(ShapeError::Sweep(sweep));
        }
        let start = Unit::try_new(start, 1e-12).ok_or(ShapeError::BendPlane)?;
        let toward = Unit::try_new(toward - start.into_inner() * toward.dot(&start), 1e-9)
            .ok_or(ShapeError::BendPlane)?;
        Ok(Shape::TorusSegment {
            center,
            start,
            toward,
            bend_radius,
            tube_radius,
            sweep,
        })
    }

    /// The first intersection at distance in (EPS, limit), with the normal facing the ray.
    pub fn intersect(
        &self,
        o: &Point3<f64>,
        d: &Unit<Vector3<f64>>,
        limit: f64,
    ) -> Option<(f64, Unit<Vector3<f64>>)> {
        let d = d.into_inner();
        let facing = |n: Vector3<f64>| {
            let n = if n.dot(&d) > 0.0 { -n } else { n };
            Unit::new_normalize(n)
        };
        let in_range = |t: f64| t > EPS && t < limit;
        match self {
            Shape::Plane { point, normal } => {
                let den = normal.dot(&d);
                if den.abs() < 1e-15 {
                    return None;
                }
                let t = (point - o).dot(normal) / den;
                in_range(t).then(|| (t, facing(normal.into_inner())))
            }
            Shape::Panel {
                center,
                right,
                up,
                half_width,
                half_height,
            } => {
                let n = right.cross(up);
                let den = n.dot(&d);
                if den.abs() < 1e-15 {
                    return None;
                }
                let t = (center - o).dot(&n) / den;
                if !in_range(t) {
                    return None;
                }
                let rel = o + d * t - center;
                (rel.dot(right).abs() <= *half_width && rel.dot(up).abs() <= *half_height)
                    .then(|| (t, facing(n)))
            }
            Shape::Sphere { center, radius } => {
                let oc = o - center;
                let b = oc.dot(&d);
                let c = oc.norm_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                [-b - s, -b + s]
                    .into_iter()
                    .find(|t| in_range(*t))
                    .map(|t| (t, facing(o + d * t - center)))
            }
            Shape::Cylinder { a, b, radius } => {
                cylinder_hit(a, b, *radius, o, &d, limit).map(|(t, n)| (t, facing(n)))
            }
            Shape::Cuboid {
                center,
                rotation,
                half,
            } => {
                // Slabs in the box's own frame.
                let lo = rotation.inverse_transform_vector(&(o - center));
                let ld = rotation.inverse_transform_vector(&d);
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                let (mut n0, mut n1) = (0usize, 0usize);
                for k in 0..3 {
                    if ld[k].abs() < 1e-15 {
                        if lo[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let mut a = (-half[k] - lo[k]) / ld[k];
                    let mut b = (half[k] - lo[k]) / ld[k];
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    if a > t0 {
                        t0 = a;
                        n0 = k;
                    }
                    if b < t1 {
                        t1 = b;
                        n1 = k;
                    }
                }
                if t0 > t1 {
                    return None;
                }
                let (t, k) = if in_range(t0) { (t0, n0) } else { (t1, n1) };
                if !in_range(t) {
                    return None;
                }
                let mut n = Vector3::zeros();
                n[k] = 1.0;
                Some((t, facing(rotation * n)))
            }
            Shape::TorusSegment {
                center,
                start,
                toward,
                bend_radius,
                tube_radius,
                sweep,
            } => Bend::new(center, start, toward, *bend_radius, *tube_radius, *sweep)
                .hit(o, &d, limit)
                .map(|(t, n)| (t, facing(n))),
        }
    }

    /// Signed distance from `p` to the surface (negative inside a solid), the nearest surface
    /// point, and the outward normal there.
    pub fn nearest(&self, p: &Point3<f64>) -> (f64, Point3<f64>, Unit<Vector3<f64>>) {
        match self {
            Shape::Plane { point, normal } => {
                let s = (p - point).dot(normal);
                (s, p - normal.into_inner() * s, *normal)
            }
            Shape::Panel {
                center,
                right,
                up,
                half_width,
                half_height,
            } => {
                let rel = p - center;
                let u = rel.dot(right).clamp(-half_width, *half_width);
                let v = rel.dot(up).clamp(-half_height, *half_height);
                let q = center + right.into_inner() * u + up.into_inner() * v;
                let n = right.cross(up);
                let away = p - q;
                let dist = away.norm();
                let normal = Unit::try_new(away, 1e-12)
                    .unwrap_or_else(|| Unit::new_normalize(if rel.dot(&n) < 0.0 { -n } else { n }));
                (dist, q, normal)
            }
            Shape::Sphere { center, radius } => {
                let rel = p - center;
                let r = rel.norm();
                let n = Unit::try_new(rel, 1e-12).unwrap_or(Vector3::z_axis());
                (r - radius, center + n.into_inner() * *radius, n)
            }
            Shape::Cylinder { a, b, radius } => {
                let axis = b - a;
                let len = axis.norm();
                let w = axis / len;
                let rel = p - a;
                let s = rel.dot(&w);
                let radial = rel - w * s;
                let r = radial.norm();
                let e = Unit::try_new(radial, 1e-12).unwrap_or_else(|| any_perpendicular(&w));
                // Distances outside the side and beyond the caps (positive = outside).
                let side = r - radius;
                let cap = (-s).max(s - len);
                if side > 0.0 && cap > 0.0 {
                    // Nearest the rim.
                    let sc = s.clamp(0.0, len);
                    let q = a + w * sc + e.into_inner() * *radius;
                    let away = p - q;
                    return (away.norm(), q, Unit::new_normalize(away));
                }
                if side >= cap {
                    let q = a + w * s + e.into_inner() * *radius;
                    (side, q, e)
                } else {
                    let (sc, n) = if s < len / 2.0 { (0.0, -w) } else { (len, w) };
                    let q = a + w * sc + radial;
                    (cap, q, Unit::new_unchecked(n))
                }
            }
            Shape::Cuboid {
                center,
                rotation,
                half,
            } => {
                let l = rotation.inverse_transform_vector(&(p - center));
                let outside = Vector3::new(
                    (l.x.abs() - half.x).max(0.0),
                    (l.y.abs() - half.y).max(0.0),
                    (l.z.abs() - half.z).max(0.0),
                );
                if outside.norm() > 0.0 {
                    let q = Vector3::new(
                        l.x.clamp(-half.x, half.x),
                        l.y.clamp(-half.y, half.y),
                        l.z.clamp(-half.z, half.z),
                    );
                    let qw = center + rotation * q;
                    let away = p - qw;
                    return (away.norm(), qw, Unit::new_normalize(away));
                }
                // Inside: the nearest face.
                let gaps = half - l.abs();
                let k = gaps.imin();
                let mut n = Vector3::zeros();
                n[k] = l[k].signum();
                let mut q = l;
                q[k] = half[k] * l[k].signum();
                (
                    -gaps[k],
                    center + rotation * q,
                    Unit::new_normalize(rotation * n),
                )
            }
            Shape::TorusSegment {
                center,
                start,
                toward,
                bend_radius,
                tube_radius,
                sweep,
            } => Bend::new(center, start, toward, *bend_radius, *tube_radius, *sweep).nearest(p),
        }
    }

    /// 2-D coordinates on the surface, m, for textures that need them (grid, checker).
    pub fn texture_coordinates(&self, p: &Point3<f64>) -> [f64; 2] {
        match self {
            Shape::Plane { point, normal } => {
                let e1 = any_perpendicular(normal);
                let e2 = normal.cross(&e1);
                let rel = p - point;
                [rel.dot(&e1), rel.dot(&e2)]
            }
            // From the lower-left corner, so a grid's cells start at an edge.
            Shape::Panel {
                center,
                right,
                up,
                half_width,
                half_height,
            } => {
                let rel = p - center;
                [rel.dot(right) + half_width, rel.dot(up) + half_height]
            }
            Shape::Cylinder { a, b, radius } => {
                let w = (b - a).normalize();
                let e1 = any_perpendicular(&w);
                let e2 = w.cross(&e1);
                let rel = p - a;
                let s = rel.dot(&w);
                let radial = rel - w * s;
                [s, radial.dot(&e2).atan2(radial.dot(&e1)) * radius]
            }
            Shape::Sphere { center, radius } => {
                let rel = (p - center) / *radius;
                [
                    rel.y.atan2(rel.x) * radius,
                    rel.z.clamp(-1.0, 1.0).asin() * radius,
                ]
            }
            Shape::Cuboid {
                center,
                rotation,
                half,
            } => {
                let l = rotation.inverse_transform_vector(&(p - center));
                let k = (l.abs() - half).imax();
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                [l[i] + half[i], l[j] + half[j]]
            }
            Shape::TorusSegment {
                center,
                start,
                toward,
                bend_radius,
                tube_radius,
                sweep,
            } => Bend::new(center, start, toward, *bend_radius, *tube_radius, *sweep)
                .texture_coordinates(p),
        }
    }
}

/// A unit vector perpendicular to `w`.
fn any_perpendicular(w: &Vector3<f64>) -> Unit<Vector3<f64>> {
    let helper = if w.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    Unit::new_normalize(w.cross(&helper))
}

/// Ray against a capped cylinder: side (quadratic) and both caps; the nearest in range.
fn cylinder_hit(
    a: &Point3<f64>,
    b: &Point3<f64>,
    radius: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
    limit: f64,
) -> Option<(f64, Vector3<f64>)> {
    let axis = b - a;
    let len = axis.norm();
    let w = axis / len;
    let rel = o - a;
    let dp = d - w * d.dot(&w);
    let rp = rel - w * rel.dot(&w);
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut consider = |t: f64, n: Vector3<f64>| {
        if t > EPS && t < limit && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, n));
        }
    };
    let qa = dp.norm_squared();
    if qa > 1e-15 {
        let qb = 2.0 * dp.dot(&rp);
        let qc = rp.norm_squared() - radius * radius;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)] {
                let along = (rel + d * t).dot(&w);
                if (0.0..=len).contains(&along) {
                    consider(t, rp + dp * t);
                }
            }
        }
    }
    let dw = d.dot(&w);
    if dw.abs() > 1e-15 {
        for (s, n) in [(0.0, -w), (len, w)] {
            let t = (s - rel.dot(&w)) / dw;
            let hit = rel + d * t;
            if (hit - w * hit.dot(&w)).norm_squared() <= radius * radius {
                consider(t, n);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pipe() -> Shape {
        Shape::cylinder(Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0), 0.03).unwrap()
    }

    #[test]
    fn cylinder_side_cap_and_miss() {
        let p = pipe();
        // Side: from +x toward the axis.
        let (t, n) = p
            .intersect(&Point3::new(1.0, 0.5, 0.0), &-Vector3::x_axis(), 10.0)
            .unwrap();
        assert!((t - 0.97).abs() < 1e-12, "{t}");
        assert!((n.into_inner() - Vector3::x()).norm() < 1e-12);
        // Cap: looking down the axis from beyond b.
        let (t, n) = p
            .intersect(&Point3::new(0.01, 2.0, 0.0), &-Vector3::y_axis(), 10.0)
            .unwrap();
        assert!((t - 1.0).abs() < 1e-12);
        assert!((n.into_inner() - Vector3::y()).norm() < 1e-12);
        // Past the end: miss.
        assert!(p
            .intersect(&Point3::new(1.0, 1.2, 0.0), &-Vector3::x_axis(), 10.0)
            .is_none());
    }

    #[test]
    fn panel_is_bounded_and_seen_from_both_sides() {
        let panel = Shape::panel(
            Point3::new(0.0, 2.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::z(),
            1.0,
            0.8,
        )
        .unwrap();
        let front = panel.intersect(&Point3::origin(), &Vector3::y_axis(), 10.0);
        assert!((front.unwrap().0 - 2.0).abs() < 1e-12);
        let back = panel.intersect(&Point3::new(0.0, 4.0, 0.0), &-Vector3::y_axis(), 10.0);
        assert!((back.unwrap().0 - 2.0).abs() < 1e-12);
        let beside = panel.intersect(&Point3::new(0.6, 0.0, 0.0), &Vector3::y_axis(), 10.0);
        assert!(beside.is_none());
        // Texture coordinates start at the lower-left corner, seen from the front.
        let [u, v] = panel.texture_coordinates(&Point3::new(-0.5, 2.0, -0.4));
        assert!(u.abs() < 1e-12 && v.abs() < 1e-12, "{u} {v}");
    }

    #[test]
    fn bad_shapes_are_refused() {
        assert!(Shape::plane(Point3::origin(), Vector3::zeros()).is_err());
        assert!(Shape::cylinder(Point3::origin(), Point3::origin(), 0.1).is_err());
        assert!(Shape::cylinder(Point3::origin(), Point3::new(1.0, 0.0, 0.0), f64::NAN).is_err());
        assert!(Shape::panel(Point3::origin(), Vector3::z(), Vector3::z(), 1.0, 1.0).is_err());
        assert!(Shape::sphere(Point3::new(f64::NAN, 0.0, 0.0), 1.0).is_err());
        assert_eq!(
            Shape::plane(Point3::origin(), Vector3::new(f64::NAN, 0.0, 1.0)),
            Err(ShapeError::NotFinite("normal"))
        );
        let torus =
            |start: Vector3<f64>, toward: Vector3<f64>, big: f64, small: f64, sweep: f64| {
                Shape::torus_segment(Point3::origin(), start, toward, big, small, sweep)
            };
        let (x, y) = (Vector3::x(), Vector3::y());
        assert!(torus(x, y, 0.2, 0.05, 1.0).is_ok());
        assert_eq!(
            torus(x, x * 2.0, 0.2, 0.05, 1.0),
            Err(ShapeError::BendPlane)
        );
        assert_eq!(
            torus(Vector3::zeros(), y, 0.2, 0.05, 1.0),
            Err(ShapeError::BendPlane)
        );
        assert_eq!(
            torus(x, y * f64::INFINITY, 0.2, 0.05, 1.0),
            Err(ShapeError::NotFinite("bend plane axis"))
        );
        assert_eq!(
            torus(x, y, 0.2, 0.2, 1.0),
            Err(ShapeError::TubeRadius {
                tube: 0.2,
                bend: 0.2
            })
        );
        assert_eq!(torus(x, y, 0.2, -0.1, 1.0), Err(ShapeError::Radius(-0.1)));
        for sweep in [0.0, -1.0, std::f64::consts::TAU, f64::NAN] {
            assert!(matches!(
                torus(x, y, 0.2, 0.05, sweep),
                Err(ShapeError::Sweep(_))
            ));
        }
        // `toward` need only span the plane with `start`.
        let Ok(Shape::TorusSegment { toward, .. }) =
            torus(x, Vector3::new(1.0, 1.0, 0.0), 0.2, 0.05, 1.0)
        else {
            panic!()
        };
        assert!((toward.into_inner() - y).norm() < 1e-12);
    }

    fn shapes() -> Vec<Shape> {
        vec![
            pipe(),
            Shape::sphere(Point3::new(0.2, 0.1, -0.1), 0.25).unwrap(),
            Shape::cuboid(
                Point3::new(0.1, 0.0, 0.2),
                UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
                Vector3::new(0.4, 0.2, 0.3),
            )
            .unwrap(),
            Shape::plane(Point3::new(0.0, 0.0, -0.5), Vector3::new(0.1, 0.2, 1.0)).unwrap(),
            // A 3-inch 90° elbow's proportions (R = 78 mm, r = 44 mm), tilted.
            Shape::torus_segment(
                Point3::new(-0.1, 0.2, 0.1),
                Vector3::new(1.0, 0.3, -0.2),
                Vector3::new(0.0, 1.0, 0.4),
                0.078,
                0.044,
                std::f64::consts::FRAC_PI_2,
            )
            .unwrap(),
            // A long thin sweep, nearly closed.
            Shape::torus_segment(
                Point3::new(0.3, -0.2, 0.0),
                Vector3::z(),
                Vector3::x(),
                0.5,
                0.02,
                6.0,
            )
            .unwrap(),
        ]
    }

    proptest! {
        /// A hit point lies on the surface: its signed distance is zero, and the nearest point
        /// of any point is on the surface too. Ties ray casting and contact together. Rays
        /// aim near a surface point, as below.
        #[test]
        fn hits_lie_on_the_surface(
            o in proptest::array::uniform3(-2.0..2.0f64),
            p in proptest::array::uniform3(-1.0..1.0f64),
            jitter in proptest::array::uniform3(-0.03..0.03f64),
        ) {
            let o = Point3::from(o);
            for s in shapes() {
                let aim = s.nearest(&Point3::from(p)).1 + Vector3::from(jitter);
                let Some(d) = Unit::try_new(aim - o, 1e-3) else { continue };
                if let Some((t, n)) = s.intersect(&o, &d, 100.0) {
                    let (sd, _, _) = s.nearest(&(o + d.into_inner() * t));
                    prop_assert!(sd.abs() < 1e-9, "{s:?}: hit off the surface by {sd}");
                    prop_assert!(n.dot(&d) <= 1e-12);
                }
                let (sd, q, _) = s.nearest(&o);
                prop_assert!(s.nearest(&q).0.abs() < 1e-9, "{s:?}");
                prop_assert!(((o - q).norm() - sd.abs()).abs() < 1e-9);
            }
        }

        /// The first hit is the first crossing: sampled every millimetre, the ray stays on its
        /// origin's side of the surface up to the hit, and on it throughout if there is none.
        /// Checks intersection against `nearest` (an independent computation); a crossing
        /// thinner than a millimetre could slip between samples, which only weakens the test.
        /// Rays aim near a surface point (the nearest to `p`), so small shapes and their
        /// caps and rims are hit often.
        #[test]
        fn no_crossing_before_the_first_hit(
            o in proptest::array::uniform3(-1.0..1.0f64),
            p in proptest::array::uniform3(-1.0..1.0f64),
            jitter in proptest::array::uniform3(-0.03..0.03f64),
        ) {
            let o = Point3::from(o);
            for s in shapes() {
                let side = s.nearest(&o).0;
                let aim = s.nearest(&Point3::from(p)).1 + Vector3::from(jitter);
                let Some(d) = Unit::try_new(aim - o, 1e-3) else { continue };
                // Origins on the surface have no side to keep.
                if side.abs() < 1e-6 {
                    continue;
                }
                let end = s.intersect(&o, &d, 3.0).map_or(3.0, |(t, _)| t);
                let mut t = 1e-3;
                while t < end - 1e-6 {
                    let sd = s.nearest(&(o + d.into_inner() * t)).0;
                    // 1e-9 m: the hit accuracy held above.
                    prop_assert!(
                        sd * side.signum() > -1e-9,
                        "{s:?}: crossed at {t} before the hit at {end} (sd {sd})"
                    );
                    t += 1e-3;
                }
            }
        }
    }
}
