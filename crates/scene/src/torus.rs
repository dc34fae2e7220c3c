//! The torus segment: an elbow's surface. The seed's viewer draws an elbow as part of a torus
//! (`partTorus`, appendix D2: a tube of the pipe's radius swept about the centre of
//! curvature) closed by a disc at each end; this is that solid, exactly.
//!
//! Ray intersection. With `q` a point relative to the centre, `w` the torus axis, ρ the
//! distance from the axis and h = q·w, the full torus is the quartic
//! (|q|² + R² − r²)² = 4R²ρ², whose sign is that of (ρ − R)² + h² − r² (the other factor,
//! (ρ + R)² + h² − r², is positive since r < R). Written along the ray from its point
//! nearest the centre, the quartic has no cubic term and is only needed on the chord through
//! the bounding sphere (radius R + r). Its real roots are isolated by those of its
//! derivatives: between two neighbouring critical points a polynomial is monotone, so it has
//! at most one root there, found by Newton's method kept inside that bracket. Nothing is
//! lost to a closed-form solver's cancellation; a hit is on the surface to rounding
//! (≈ 1e-17 m for an elbow; the tests hold it to 1e-9 m). Roots outside the swept angle are
//! refused and the two end discs are intersected as planes.

use nalgebra::{Point3, Unit, Vector3};

use crate::shape::EPS;

/// A torus segment in the terms the computations use (see `Shape::TorusSegment`).
pub(crate) struct Bend {
    center: Point3<f64>,
    /// From the centre towards the start of the centre line.
    start: Vector3<f64>,
    /// The centre line's heading at its start.
    toward: Vector3<f64>,
    /// `start × toward`: the torus' axis of symmetry.
    axis: Vector3<f64>,
    bend_radius: f64,
    tube_radius: f64,
    sweep: f64,
}

impl Bend {
    pub(crate) fn new(
        center: &Point3<f64>,
        start: &Unit<Vector3<f64>>,
        toward: &Unit<Vector3<f64>>,
        bend_radius: f64,
        tube_radius: f64,
        sweep: f64,
    ) -> Self {
        Self {
            center: *center,
            start: start.into_inner(),
            toward: toward.into_inner(),
            axis: start.cross(toward),
            bend_radius,
            tube_radius,
            sweep,
        }
    }

    /// Angle of `rel` about the axis from the middle of the sweep, in (−π, π]: the segment
    /// is |angle| ≤ sweep / 2, and the seam of the angle lies opposite it.
    fn angle(&self, rel: &Vector3<f64>) -> f64 {
        let (a, b) = (rel.dot(&self.start), rel.dot(&self.toward));
        let (s, c) = (self.sweep / 2.0).sin_cos();
        (b * c - a * s).atan2(a * c + b * s)
    }

    fn within_sweep(&self, rel: &Vector3<f64>) -> bool {
        self.angle(rel).abs() <= self.sweep / 2.0
    }

    /// The end discs, centre and outward normal: the start, then the end of the sweep.
    fn ends(&self) -> [(Point3<f64>, Vector3<f64>); 2] {
        let (s, c) = self.sweep.sin_cos();
        [
            (self.center + self.start * self.bend_radius, -self.toward),
            (
                self.center + (self.start * c + self.toward * s) * self.bend_radius,
                self.toward * c - self.start * s,
            ),
        ]
    }

    /// The centre line's point in the half-plane through the axis that holds `rel` (any,
    /// for a point on the axis: all are equally near).
    fn spine(&self, rel: &Vector3<f64>) -> Point3<f64> {
        let planar = rel - self.axis * rel.dot(&self.axis);
        let e = Unit::try_new(planar, 1e-12).map_or(self.start, Unit::into_inner);
        self.center + e * self.bend_radius
    }

    /// The first intersection at distance in (EPS, limit) and the outward normal there.
    pub(crate) fn hit(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        limit: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let (big, small) = (self.bend_radius, self.tube_radius);
        // The bounding sphere, enlarged so the chord's ends are strictly outside the torus:
        // a ray in the bend plane meets the outer equator exactly at the chord's ends.
        let reach = (big + small) * (1.0 + 1e-6);
        let rel = o - self.center;
        // Parametrise from the ray's point nearest the centre: s = t − t_near.
        let t_near = -rel.dot(d);
        let near = rel + d * t_near;
        let m = near.norm_squared();
        if m.is_nan() || m >= reach * reach {
            return None;
        }
        let half_chord = (reach * reach - m).sqrt();
        let (h0, dh) = (near.dot(&self.axis), d.dot(&self.axis));
        let k = m + big * big - small * small;
        let r4 = 4.0 * big * big;
        // (s² + k)² − 4R²((1 − dh²)s² − 2·h0·dh·s + m − h0²), coefficients by power.
        let quartic = [
            k * k - r4 * (m - h0 * h0),
            2.0 * r4 * h0 * dh,
            2.0 * k - r4 * (1.0 - dh * dh),
            0.0,
            1.0,
        ];
        let mut best: Option<(f64, Vector3<f64>)> = None;
        let mut consider = |t: f64, n: Vector3<f64>| {
            if t > EPS && t < limit && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, n));
            }
        };
        let mut roots = [0.0; 4];
        let found = real_roots(&quartic, 4, -half_chord, half_chord, &mut roots);
        for s in &roots[..found] {
            let q = near + d * *s;
            if self.within_sweep(&q) {
                consider(t_near + s, q - (self.spine(&q) - self.center));
            }
        }
        for (centre, normal) in self.ends() {
            let den = normal.dot(d);
            if den.abs() < 1e-15 {
                continue;
            }
            let t = (centre - o).dot(&normal) / den;
            if (o + d * t - centre).norm_squared() <= small * small {
                consider(t, normal);
            }
        }
        best
    }

    /// Signed distance (negative inside), nearest surface point and outward normal there.
    pub(crate) fn nearest(&self, p: &Point3<f64>) -> (f64, Point3<f64>, Unit<Vector3<f64>>) {
        let small = self.tube_radius;
        let rel = p - self.center;
        let [a, b] = self
            .ends()
            .map(|(centre, normal)| (disc_nearest(p, &centre, &normal, small), normal));
        let disc = if (p - a.0).norm_squared() <= (p - b.0).norm_squared() {
            a
        } else {
            b
        };
        if !self.within_sweep(&rel) {
            // Beyond an end, the solid's nearest point is on the nearer end disc: the
            // cross-sections further round are further away.
            let away = p - disc.0;
            let normal = Unit::try_new(away, 1e-12).unwrap_or_else(|| Unit::new_normalize(disc.1));
            return (away.norm(), disc.0, normal);
        }
        // Within the sweep, the cross-section through `p` holds the nearest wall point.
        let spine = self.spine(&rel);
        let radial = p - spine;
        let off = radial.norm();
        let n = Unit::try_new(radial, 1e-12).unwrap_or(Unit::new_normalize(self.axis));
        let wall = spine + n.into_inner() * small;
        if off >= small {
            return (off - small, wall, n);
        }
        // Inside: the nearer of the wall and an end disc.
        let to_disc = (p - disc.0).norm();
        if small - off <= to_disc {
            (off - small, wall, n)
        } else {
            (-to_disc, disc.0, Unit::new_normalize(disc.1))
        }
    }

    /// [arc length along the centre line from its start, arc length round the tube], m.
    pub(crate) fn texture_coordinates(&self, p: &Point3<f64>) -> [f64; 2] {
        let rel = p - self.center;
        let h = rel.dot(&self.axis);
        let rho = (rel - self.axis * h).norm();
        [
            (self.angle(&rel) + self.sweep / 2.0) * self.bend_radius,
            h.atan2(rho - self.bend_radius) * self.tube_radius,
        ]
    }
}

/// The point of the disc (centre, unit normal, radius) nearest `p`.
fn disc_nearest(
    p: &Point3<f64>,
    centre: &Point3<f64>,
    normal: &Vector3<f64>,
    radius: f64,
) -> Point3<f64> {
    let rel = p - centre;
    let in_plane = rel - normal * rel.dot(normal);
    let len = in_plane.norm();
    centre
        + if len > radius {
            in_plane * (radius / len)
        } else {
            in_plane
        }
}

/// Value and slope at `x`; `poly[i]` is the coefficient of xⁱ, up to `degree` (≤ 4).
fn evaluate(poly: &[f64; 5], degree: usize, x: f64) -> (f64, f64) {
    poly[..=degree.min(4)]
        .iter()
        .rev()
        .fold((0.0, 0.0), |(f, df), c| (f * x + c, df * x + f))
}

/// The real roots in [lo, hi] of a polynomial of `degree` ≤ 4, ascending, into `out`;
/// returns how many. A root where the polynomial only touches zero between samples (a ray
/// grazing the surface to within rounding) may be missed.
fn real_roots(poly: &[f64; 5], degree: usize, lo: f64, hi: f64, out: &mut [f64; 4]) -> usize {
    let degree = degree.min(4);
    if degree == 0 || lo.is_nan() || hi.is_nan() || lo > hi {
        return 0;
    }
    let mut derivative = [0.0; 5];
    for i in 0..degree {
        derivative[i] = (i + 1) as f64 * poly[i + 1];
    }
    // The polynomial is monotone between neighbouring critical points.
    let mut critical = [0.0; 4];
    let n_critical = real_roots(&derivative, degree - 1, lo, hi, &mut critical);
    let mut bounds = [lo; 6];
    bounds[1..=n_critical].copy_from_slice(&critical[..n_critical]);
    bounds[n_critical + 1] = hi;
    let tol = (hi - lo) * f64::EPSILON;
    let mut found = 0;
    let mut push = |x: f64| {
        if found < out.len() {
            out[found] = x;
            found += 1;
        }
    };
    if evaluate(poly, degree, lo).0 == 0.0 {
        push(lo);
    }
    for w in bounds[..n_critical + 2].windows(2) {
        let (x0, x1) = (w[0], w[1]);
        let (f0, f1) = (evaluate(poly, degree, x0).0, evaluate(poly, degree, x1).0);
        if f1 == 0.0 {
            push(x1);
        } else if f0 != 0.0 && (f0 < 0.0) != (f1 < 0.0) {
            push(monotone_root(poly, degree, x0, x1, f0 < 0.0, tol));
        }
    }
    found
}

/// The root in [lo, hi] of a polynomial monotone there (rising if `rising`), to `tol`:
/// Newton's steps while they stay inside the shrinking bracket, halving when they do not,
/// so it converges fast and cannot escape.
fn monotone_root(
    poly: &[f64; 5],
    degree: usize,
    mut lo: f64,
    mut hi: f64,
    rising: bool,
    tol: f64,
) -> f64 {
    let mut x = lo + (hi - lo) / 2.0;
    // Halving alone reaches `tol` within 53 steps; the cap only bounds the loop.
    for _ in 0..64 {
        let (f, df) = evaluate(poly, degree, x);
        if f == 0.0 {
            break;
        }
        if (f < 0.0) == rising {
            lo = x;
        } else {
            hi = x;
        }
        let newton = x - f / df;
        let next = if newton > lo && newton < hi {
            newton
        } else {
            lo + (hi - lo) / 2.0
        };
        let step = (next - x).abs();
        x = next;
        if step <= tol {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    #[test]
    fn roots_of_a_quartic_with_four_real_roots() {
        // (x − r0)(x − r1)(x − r2)(x − r3) expanded, coefficients by power.
        let r = [-0.7, -0.1, 0.05, 0.6];
        let e1: f64 = r.iter().sum();
        let e2 = r[0] * r[1] + r[0] * r[2] + r[0] * r[3] + r[1] * r[2] + r[1] * r[3] + r[2] * r[3];
        let e3 = r[0] * r[1] * r[2] + r[0] * r[1] * r[3] + r[0] * r[2] * r[3] + r[1] * r[2] * r[3];
        let e4 = r[0] * r[1] * r[2] * r[3];
        let poly = [e4, -e3, e2, -e1, 1.0];
        let mut out = [0.0; 4];
        assert_eq!(real_roots(&poly, 4, -1.0, 1.0, &mut out), 4);
        for (got, want) in out.iter().zip(r) {
            // Simple roots of well-separated magnitudes: to a few ulps of the chord.
            assert!((got - want).abs() < 1e-14, "{got} vs {want}");
        }
        // Only those in range.
        assert_eq!(real_roots(&poly, 4, 0.0, 1.0, &mut out), 2);
        assert!((out[0] - 0.05).abs() < 1e-14 && (out[1] - 0.6).abs() < 1e-14);
        // x⁴ + 1 has none.
        assert_eq!(
            real_roots(&[1.0, 0.0, 0.0, 0.0, 1.0], 4, -9.0, 9.0, &mut out),
            0
        );
    }

    /// Centre at the origin, start +x, toward +y (axis +z), R = 0.2, r = 0.05, a quarter turn.
    fn quarter() -> Bend {
        Bend::new(
            &Point3::origin(),
            &Vector3::x_axis(),
            &Vector3::y_axis(),
            0.2,
            0.05,
            FRAC_PI_2,
        )
    }

    fn close(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        (a - b).norm() < 1e-12
    }

    #[test]
    fn hits_the_tube_where_it_is() {
        let bend = quarter();
        let (c, s) = (FRAC_PI_4.cos(), FRAC_PI_4.sin());
        // Down onto the top of the tube, over the centre line at 45°.
        let (t, n) = bend
            .hit(&Point3::new(0.2 * c, 0.2 * s, 1.0), &-Vector3::z(), 10.0)
            .unwrap();
        assert!((t - 0.95).abs() < 1e-12, "{t}");
        assert!(close(&n.normalize(), &Vector3::z()));
        // Radially inwards at 30°: the outer equator, ρ = R + r.
        let radial = Vector3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let (t, n) = bend.hit(&Point3::from(radial), &-radial, 10.0).unwrap();
        assert!((t - 0.75).abs() < 1e-12, "{t}");
        assert!(close(&n.normalize(), &radial));
        // Outwards from the centre: the inner equator, ρ = R − r.
        let (t, n) = bend.hit(&Point3::origin(), &radial, 10.0).unwrap();
        assert!((t - 0.15).abs() < 1e-12, "{t}");
        assert!(close(&n.normalize(), &-radial));
        // The same ray from inside the tube leaves at the outer equator.
        let (t, _) = bend
            .hit(&Point3::from(radial * 0.2), &radial, 10.0)
            .unwrap();
        assert!((t - 0.05).abs() < 1e-12, "{t}");
        // Across the hole, in through the unswept far side first: the first hit is the inner
        // wall within the sweep (at asin(0.1 / 0.15) ≈ 42°), the third root of the quartic.
        let (t, _) = bend
            .hit(&Point3::new(-1.0, 0.1, 0.0), &Vector3::x(), 10.0)
            .unwrap();
        assert!(
            (t - (1.0 + (0.15f64 * 0.15 - 0.1 * 0.1).sqrt())).abs() < 1e-12,
            "{t}"
        );
        // Outside the swept quarter (at 120°, and on through the centre to 300°): nothing.
        let other = Vector3::new(120f64.to_radians().cos(), 120f64.to_radians().sin(), 0.0);
        assert!(bend.hit(&Point3::from(other), &-other, 10.0).is_none());
        // Within range only.
        assert!(bend.hit(&Point3::from(radial), &-radial, 0.7).is_none());
    }

    #[test]
    fn hits_from_afar_are_as_exact() {
        // A camera 30 m off, aimed round the tube: the hit is on the surface to 1e-9 m.
        let bend = quarter();
        let o = Point3::new(30.0, -12.0, 9.0);
        let mut hits = 0;
        for i in 0..200 {
            let (phi, psi) = (i as f64 * 0.0075, i as f64 * 0.77);
            let on = Point3::new(
                (0.2 + 0.049 * psi.cos()) * phi.cos(),
                (0.2 + 0.049 * psi.cos()) * phi.sin(),
                0.049 * psi.sin(),
            );
            let d = (on - o).normalize();
            if let Some((t, _)) = bend.hit(&o, &d, 100.0) {
                hits += 1;
                let sd = bend.nearest(&(o + d * t)).0;
                assert!(sd.abs() < 1e-9, "{i}: {sd}");
            }
        }
        // Aimed just inside the wall, every ray hits.
        assert_eq!(hits, 200);
    }

    #[test]
    fn hits_the_end_discs() {
        let bend = quarter();
        // Start disc: the plane y = 0 around (0.2, 0, 0), facing −y.
        let (t, n) = bend
            .hit(&Point3::new(0.21, -1.0, 0.01), &Vector3::y(), 10.0)
            .unwrap();
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        assert!(close(&n, &-Vector3::y()));
        // End disc: the plane x = 0 around (0, 0.2, 0), facing −x.
        let (t, n) = bend
            .hit(&Point3::new(-1.0, 0.19, -0.02), &Vector3::x(), 10.0)
            .unwrap();
        assert!((t - 1.0).abs() < 1e-12, "{t}");
        assert!(close(&n, &-Vector3::x()));
        // Just off the start disc's rim, parallel to the axis of the pipe there: a miss.
        assert!(bend
            .hit(&Point3::new(0.2, -1.0, 0.0501), &Vector3::y(), 10.0)
            .is_none());
    }

    #[test]
    fn nearest_points_of_analytic_cases() {
        let bend = quarter();
        let (c, s) = (FRAC_PI_4.cos(), FRAC_PI_4.sin());
        let check = |p: Point3<f64>, sd: f64, q: Point3<f64>, n: Vector3<f64>| {
            let (got_sd, got_q, got_n) = bend.nearest(&p);
            assert!((got_sd - sd).abs() < 1e-12, "{p}: {got_sd} vs {sd}");
            assert!((got_q - q).norm() < 1e-12, "{p}: {got_q} vs {q}");
            assert!(close(&got_n, &n), "{p}: {got_n:?} vs {n}");
        };
        // Above the tube's top at 45°.
        check(
            Point3::new(0.2 * c, 0.2 * s, 0.1),
            0.05,
            Point3::new(0.2 * c, 0.2 * s, 0.05),
            Vector3::z(),
        );
        // On the centre line at 45°: the wall (any way round; the axis is chosen) is nearer
        // than either end.
        check(
            Point3::new(0.2 * c, 0.2 * s, 0.0),
            -0.05,
            Point3::new(0.2 * c, 0.2 * s, 0.05),
            Vector3::z(),
        );
        // Beyond the start, on its axis and off the disc.
        check(
            Point3::new(0.2, -0.1, 0.0),
            0.1,
            Point3::new(0.2, 0.0, 0.0),
            -Vector3::y(),
        );
        let rim = Vector3::new(0.05, -0.1, 0.0);
        check(
            Point3::new(0.3, -0.1, 0.0),
            rim.norm(),
            Point3::new(0.25, 0.0, 0.0),
            rim.normalize(),
        );
        // Inside, 1 cm from the start disc: pushed out through it.
        check(
            Point3::new(0.2, 0.01, 0.0),
            -0.01,
            Point3::new(0.2, 0.0, 0.0),
            -Vector3::y(),
        );
        // On the axis: every point of the centre line is as near.
        let (sd, _, _) = bend.nearest(&Point3::new(0.0, 0.0, 0.3));
        assert!((sd - (0.2f64.hypot(0.3) - 0.05)).abs() < 1e-12);
    }

    #[test]
    fn texture_coordinates_run_along_and_round_the_tube() {
        let bend = quarter();
        let (c, s) = (FRAC_PI_4.cos(), FRAC_PI_4.sin());
        let [u, v] = bend.texture_coordinates(&Point3::new(0.2 * c, 0.2 * s, 0.05));
        assert!((u - 0.2 * FRAC_PI_4).abs() < 1e-12, "{u}");
        assert!((v - 0.05 * FRAC_PI_2).abs() < 1e-12, "{v}");
        let [u, v] = bend.texture_coordinates(&Point3::new(0.25, 0.0, 0.0));
        assert!(u.abs() < 1e-12 && v.abs() < 1e-12, "{u} {v}");
    }
}
