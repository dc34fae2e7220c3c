//! Marching cubes (Lorensen & Cline 1987): the zero level set of a sampled scalar field as a
//! triangle mesh with welded vertices and normals from the field's gradient.
//!
//! # The tables
//!
//! The classic method looks up, for each of the 256 inside/outside patterns of a cube's eight
//! corners, which cube edges the surface crosses and how the crossings join into triangles.
//! The original 15-case table resolves a face whose corners alternate in sign (an "ambiguous
//! face") differently in a cube and in its complement, which leaves cracks between neighbours.
//! Our table is derived (at compile time, [`TRIANGLES`]) from one rule instead of typed in:
//!
//! 1. on each cube face, the contour separates the inside corners: every inside corner gets
//!    its own segment on an ambiguous face. The rule depends only on the face's four corners,
//!    so the two cubes sharing a face draw the same segments there — no cracks;
//! 2. each segment is directed with the inside on its left seen from outside the cube, so
//!    the segments chain into closed loops around the cube;
//! 3. each loop is a polygon of the surface, fanned into triangles from a corner chosen so
//!    that no diagonal joins two crossings of one face (the neighbour across that face could
//!    draw the same diagonal, and the surfaces would touch there), wound counter-clockwise
//!    seen from the outside (the side where the field is positive).
//!
//! The tests check every one of the 256 cases inside a closed field, closed surfaces of
//! spheres and tori, and random fields.
//!
//! # Numbering
//!
//! Corner `c` of a cube sits at offset `(c & 1, c >> 1 & 1, c >> 2 & 1)`. Edge `4a + k` runs
//! along axis `a` from the corner [`EDGE_CORNERS`]`[4a + k][0]`.

use nalgebra::{Point3, Unit, Vector3};

use crate::grid_hash::GridMap;
use crate::Mesh;

/// The two corners of each cube edge, the first at the lower end along the edge's axis.
pub(crate) const EDGE_CORNERS: [[usize; 2]; 12] = edge_corners();

/// For each corner pattern (bit `c` set = corner `c` inside, field negative), the triangles
/// as cube edge indices, three per triangle, ended by −1. No pattern needs more than five.
pub(crate) const TRIANGLES: [[i8; 16]; 256] = triangle_table();

/// The two axes other than `a`, in cyclic order (`e_b × e_c = e_a`).
const fn face_axes(a: usize) -> (usize, usize) {
    ((a + 1) % 3, (a + 2) % 3)
}

const fn edge_corners() -> [[usize; 2]; 12] {
    let mut edges = [[0; 2]; 12];
    let mut e = 0;
    while e < 12 {
        let (a, k) = (e / 4, e % 4);
        // k's two bits place the edge on the other two axes, in increasing axis order.
        let (b, c) = match a {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let first = ((k & 1) << b) | ((k >> 1) << c);
        edges[e] = [first, first | 1 << a];
        e += 1;
    }
    edges
}

/// The edge joining two corners that differ in one bit.
const fn edge_between(p: usize, q: usize) -> usize {
    let mut e = 0;
    while e < 12 {
        let [a, b] = EDGE_CORNERS[e];
        if (a == p && b == q) || (a == q && b == p) {
            return e;
        }
        e += 1;
    }
    panic!("corners are not joined by an edge");
}

/// Whether two cube edges lie on a common face: on some third axis, both sit on one side.
const fn share_face(e: usize, f: usize) -> bool {
    let (p, q) = (EDGE_CORNERS[e][0], EDGE_CORNERS[f][0]);
    let mut axis = 0;
    while axis < 3 {
        if axis != e / 4 && axis != f / 4 && (p >> axis & 1) == (q >> axis & 1) {
            return true;
        }
        axis += 1;
    }
    false
}

/// The loop vertex to fan from: one that shares no cube face with a vertex it is not next
/// to. A diagonal between two crossings of one face would also be drawable by the cube
/// across that face, and the two surfaces would meet along it (an edge of four triangles);
/// every loop of every case has such an apex (the table fails to build otherwise).
const fn fan_apex(ring: &[usize; 12], len: usize) -> usize {
    let mut apex = 0;
    while apex < len {
        let mut ok = true;
        let mut k = 2;
        while k + 1 < len {
            ok = ok && !share_face(ring[apex], ring[(apex + k) % len]);
            k += 1;
        }
        if ok {
            return apex;
        }
        apex += 1;
    }
    panic!("a loop has no fan apex free of face diagonals");
}

const fn inside(case: usize, corner: usize) -> bool {
    case >> corner & 1 == 1
}

const fn triangle_table() -> [[i8; 16]; 256] {
    let mut table = [[-1i8; 16]; 256];
    let mut case = 0;
    while case < 256 {
        // next[e]: where the contour goes from the crossing on edge e (None: no crossing).
        let mut next = [usize::MAX; 12];
        let mut face = 0;
        while face < 6 {
            let (a, side) = (face / 2, face % 2);
            let (b, c) = face_axes(a);
            let base = side << a;
            // The face's corners counter-clockwise seen from outside the cube (along +e_a
            // for the far face, along −e_a for the near one).
            let ring = if side == 1 {
                [base, base | 1 << b, base | 1 << b | 1 << c, base | 1 << c]
            } else {
                [base, base | 1 << c, base | 1 << b | 1 << c, base | 1 << b]
            };
            let mut k = 0;
            while k < 4 {
                let (here, ahead) = (ring[k], ring[(k + 1) % 4]);
                if inside(case, here) && !inside(case, ahead) {
                    // Leaving the inside: walk back over the run of inside corners to where
                    // the contour entered it; the inside stays on the segment's left.
                    let mut j = k;
                    while inside(case, ring[(j + 3) % 4]) {
                        j = (j + 3) % 4;
                    }
                    next[edge_between(here, ahead)] = edge_between(ring[(j + 3) % 4], ring[j]);
                }
                k += 1;
            }
            face += 1;
        }
        // Chain the segments into loops and fan each loop, reversed so that triangles wind
        // counter-clockwise seen from the positive side.
        let mut done = [false; 12];
        let mut out = 0;
        let mut start = 0;
        while start < 12 {
            if next[start] != usize::MAX && !done[start] {
                let mut ring = [0usize; 12];
                let mut len = 0;
                let mut e = start;
                while !done[e] {
                    done[e] = true;
                    ring[len] = e;
                    len += 1;
                    e = next[e];
                }
                let apex = fan_apex(&ring, len);
                let mut k = 1;
                while k + 1 < len {
                    table[case][out] = ring[apex] as i8;
                    table[case][out + 1] = ring[(apex + k + 1) % len] as i8;
                    table[case][out + 2] = ring[(apex + k) % len] as i8;
                    out += 3;
                    k += 1;
                }
            }
            start += 1;
        }
        case += 1;
    }
    table
}

/// Samples of a field on a box of lattice points, x fastest; NaN where unobserved. Lattice
/// point `g` (global) sits at `(g + offset) · spacing` in space.
pub(crate) struct Lattice<'a> {
    /// Global lattice coordinates of `values[0]`.
    pub origin: [i32; 3],
    pub dims: [usize; 3],
    pub values: &'a [f32],
}

impl Lattice<'_> {
    fn at(&self, l: [usize; 3]) -> f32 {
        self.values[l[0] + self.dims[0] * (l[1] + self.dims[1] * l[2])]
    }

    /// The value one step from `l` along `axis` (`up` or down), if inside the box.
    fn neighbour(&self, l: [usize; 3], axis: usize, up: bool) -> Option<f32> {
        let mut n = l;
        if up {
            n[axis] += 1;
            (n[axis] < self.dims[axis]).then(|| self.at(n))
        } else {
            n[axis] = l[axis].checked_sub(1)?;
            Some(self.at(n))
        }
        .filter(|v| !v.is_nan())
    }

    /// The gradient at `l` (per lattice step) by central differences, one-sided where a
    /// neighbour is unobserved, zero along an axis with neither.
    fn gradient(&self, l: [usize; 3]) -> Vector3<f32> {
        let here = self.at(l);
        Vector3::from_fn(|axis, _| {
            match (
                self.neighbour(l, axis, false),
                self.neighbour(l, axis, true),
            ) {
                (Some(lo), Some(hi)) => (hi - lo) / 2.0,
                (None, Some(hi)) => hi - here,
                (Some(lo), None) => here - lo,
                (None, None) => 0.0,
            }
        })
    }
}

/// Builds one mesh from lattice boxes, welding vertices on shared cube edges across boxes.
pub(crate) struct Polygoniser {
    spacing: f32,
    offset: f32,
    mesh: Mesh,
    /// Vertex of each crossed lattice edge: its lower lattice point and its axis.
    welded: GridMap<([i32; 3], u8), u32>,
}

impl Polygoniser {
    pub fn new(spacing: f32, offset: f32) -> Self {
        Self {
            spacing,
            offset,
            mesh: Mesh::default(),
            welded: GridMap::default(),
        }
    }

    /// Polygonises the cubes of `lattice` whose lower corner is in `cubes` (local lattice
    /// coordinates, each range within the box less its last point). A cube with an
    /// unobserved corner gives nothing.
    pub fn add(&mut self, lattice: &Lattice, cubes: [std::ops::Range<usize>; 3]) {
        let [nx, ny, _] = lattice.dims;
        let offsets: [usize; 8] =
            std::array::from_fn(|c| (c & 1) + nx * ((c >> 1 & 1) + ny * (c >> 2 & 1)));
        for z in cubes[2].clone() {
            for y in cubes[1].clone() {
                for x in cubes[0].clone() {
                    // Most cubes are wholly outside, inside or unseen: classify all eight
                    // corners without branching, then skip.
                    let base = x + nx * (y + ny * z);
                    let (mut case, mut seen) = (0, true);
                    for (c, offset) in offsets.iter().enumerate() {
                        let v = lattice.values[base + offset];
                        seen &= !v.is_nan();
                        case |= usize::from(v < 0.0) << c;
                    }
                    if seen && case != 0 && case != 255 {
                        self.cube(lattice, [x, y, z], case);
                    }
                }
            }
        }
    }

    fn cube(&mut self, lattice: &Lattice, l: [usize; 3], case: usize) {
        let corner = |c: usize| [l[0] + (c & 1), l[1] + (c >> 1 & 1), l[2] + (c >> 2 & 1)];
        let edges = &TRIANGLES[case];
        for t in edges.chunks_exact(3).take_while(|t| t[0] >= 0) {
            let mut triangle = [0u32; 3];
            for (slot, &e) in triangle.iter_mut().zip(t) {
                let [a, b] = EDGE_CORNERS[e as usize];
                *slot = self.vertex(lattice, corner(a), corner(b));
            }
            self.mesh.triangles.push(triangle);
        }
    }

    /// The welded vertex where the field crosses zero between lattice points `a` and `b`
    /// (`b` one step above `a` along one axis).
    fn vertex(&mut self, lattice: &Lattice, a: [usize; 3], b: [usize; 3]) -> u32 {
        let axis = (0..3).find(|&i| a[i] != b[i]).unwrap_or(0);
        let global = [0, 1, 2].map(|i| lattice.origin[i] + a[i] as i32);
        if let Some(&v) = self.welded.get(&(global, axis as u8)) {
            return v;
        }
        let (va, vb) = (lattice.at(a), lattice.at(b));
        // Signs differ, so va − vb is not zero. Kept a hair off the lattice points: where a
        // sample is exactly zero, the crossings of its edges would coincide and their
        // triangles collapse.
        let t = (va / (va - vb)).clamp(1e-3, 1.0 - 1e-3);
        let mut p = Vector3::from(global.map(|g| g as f32 + self.offset));
        p[axis] += t;
        let gradient = lattice.gradient(a) * (1.0 - t) + lattice.gradient(b) * t;
        // A flat or unobserved neighbourhood has no gradient; the edge itself still says
        // which way the field increases.
        let normal = Unit::try_new(gradient, 1e-12).unwrap_or_else(|| {
            let mut along = Vector3::zeros();
            along[axis] = if vb > va { 1.0 } else { -1.0 };
            Unit::new_unchecked(along)
        });
        let index = self.mesh.vertices.len() as u32;
        self.mesh.vertices.push(Point3::from(p * self.spacing));
        self.mesh.normals.push(normal);
        self.welded.insert((global, axis as u8), index);
        index
    }

    pub fn finish(self) -> Mesh {
        self.mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The volume a closed mesh encloses (divergence theorem), positive when it faces out.
    fn enclosed_volume(mesh: &Mesh) -> f32 {
        let v = |i: u32| mesh.vertices[i as usize].coords;
        let sum: f32 = mesh
            .triangles
            .iter()
            .map(|t| v(t[0]).dot(&v(t[1]).cross(&v(t[2]))))
            .sum();
        sum / 6.0
    }

    fn assert_closed_oriented(mesh: &Mesh) {
        let t = mesh.topology();
        assert!(t.is_closed(), "{t:?}");
        assert!(t.is_consistently_oriented(), "{t:?}");
    }

    /// Clusters of inside corners joined along cube edges.
    fn clusters(case: usize) -> i64 {
        let mut label: Vec<usize> = (0..8).collect();
        fn root(label: &mut [usize], c: usize) -> usize {
            if label[c] == c {
                c
            } else {
                let r = root(label, label[c]);
                label[c] = r;
                r
            }
        }
        for [a, b] in EDGE_CORNERS {
            if case >> a & 1 == 1 && case >> b & 1 == 1 {
                let (ra, rb) = (root(&mut label, a), root(&mut label, b));
                label[ra] = rb;
            }
        }
        (0..8)
            .filter(|&c| case >> c & 1 == 1 && root(&mut label, c) == c)
            .count() as i64
    }

    /// A whole field on one box, every cube polygonised.
    fn extract(dims: [usize; 3], spacing: f32, field: impl Fn([usize; 3]) -> f32) -> Mesh {
        let mut values = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    values.push(field([x, y, z]));
                }
            }
        }
        let lattice = Lattice {
            origin: [0; 3],
            dims,
            values: &values,
        };
        let mut poly = Polygoniser::new(spacing, 0.0);
        poly.add(&lattice, dims.map(|d| 0..d - 1));
        poly.finish()
    }

    #[test]
    fn edges_join_corners_one_step_apart_along_their_axis() {
        for (e, [a, b]) in EDGE_CORNERS.iter().enumerate() {
            assert_eq!(b - a, 1 << (e / 4), "edge {e}");
            assert_eq!(a & (1 << (e / 4)), 0, "edge {e}");
        }
        let mut all: Vec<_> = EDGE_CORNERS.to_vec();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 12);
    }

    #[test]
    fn each_case_crosses_exactly_the_edges_with_a_sign_change() {
        for (case, row) in TRIANGLES.iter().enumerate() {
            let mut used = [false; 12];
            for &e in row.iter().take_while(|&&e| e >= 0) {
                used[e as usize] = true;
            }
            for (e, [a, b]) in EDGE_CORNERS.iter().enumerate() {
                let change = (case >> a & 1) != (case >> b & 1);
                assert_eq!(used[e], change, "case {case:08b} edge {e}");
            }
            // Whole triangles, then only terminators.
            let n = row.iter().take_while(|&&e| e >= 0).count();
            assert_eq!(n % 3, 0, "case {case:08b}");
            assert!(row[n..].iter().all(|&e| e == -1));
        }
        // Complementary cases cross the same edges; the all-in and all-out cubes nothing.
        assert_eq!(TRIANGLES[0][0], -1);
        assert_eq!(TRIANGLES[255][0], -1);
    }

    /// Every corner pattern, as the middle cube of a 4³ lattice whose outer points are all
    /// outside: the surface must close around the inside corners, watertight (each edge in
    /// two triangles, once each way) and facing out (positive enclosed volume). The outer
    /// cubes see every pattern's faces from the other side, so this also proves that
    /// neighbouring cubes agree on every face.
    #[test]
    fn every_case_closes_into_an_outward_surface() {
        for case in 1..256usize {
            let mesh = extract([4, 4, 4], 1.0, |[x, y, z]| {
                let inner = [x, y, z].iter().all(|v| (1..=2).contains(v));
                if inner && case >> ((x - 1) | (y - 1) << 1 | (z - 1) << 2) & 1 == 1 {
                    -1.0
                } else {
                    1.0
                }
            });
            assert!(!mesh.triangles.is_empty(), "case {case:08b}");
            assert_closed_oriented(&mesh);
            // Each inside corner contributes a positive volume; with ±1 values every vertex
            // is an edge midpoint, so the volume is at least an isolated corner's octahedron.
            assert!(
                enclosed_volume(&mesh) >= 1.0 / 6.0 - 1e-6,
                "case {case:08b}"
            );
            // Inside corners are joined only along cube edges (faces separate diagonal
            // ones), and clusters in a 2 × 2 × 2 block have no handles: one sphere, χ = 2,
            // per edge-connected cluster.
            assert_eq!(
                mesh.topology().euler_characteristic(),
                2 * clusters(case),
                "case {case:08b}"
            );
        }
    }

    #[test]
    fn a_sphere_field_gives_a_closed_sphere() {
        let (n, h, r) = (24usize, 0.01f32, 0.08f32);
        let c = (n as f32 - 1.0) / 2.0 * h;
        let at = |l: [usize; 3]| Vector3::from(l.map(|v| v as f32 * h)) - Vector3::repeat(c);
        let mesh = extract([n; 3], h, |l| at(l).norm() - r);
        assert_closed_oriented(&mesh);
        assert_eq!(mesh.topology().euler_characteristic(), 2);
        for (p, nrm) in mesh.vertices.iter().zip(&mesh.normals) {
            let radial = p.coords - Vector3::repeat(c);
            // Linear interpolation of an exact distance field: the chord sag over an edge,
            // h² / (8 r) = 0.16 mm, bounds the error.
            assert!((radial.norm() - r).abs() < 2e-4, "{p}");
            // Central differences of the exact field: within a degree of radial.
            assert!(
                nrm.dot(&radial.normalize()) > 1f32.to_radians().cos(),
                "{p}"
            );
        }
        let expected = 4.0 / 3.0 * std::f32::consts::PI * r.powi(3);
        assert!((enclosed_volume(&mesh) / expected - 1.0).abs() < 0.02);
    }

    #[test]
    fn a_torus_field_gives_a_closed_torus() {
        let (n, h, big, small) = (40usize, 0.01f32, 0.12f32, 0.05f32);
        let c = (n as f32 - 1.0) / 2.0 * h;
        let mesh = extract([n, n, 20], h, |l| {
            let p = Vector3::from(l.map(|v| v as f32 * h)) - Vector3::new(c, c, 9.5 * h);
            let ring = (p.xy().norm() - big).hypot(p.z);
            ring - small
        });
        assert_closed_oriented(&mesh);
        assert_eq!(mesh.topology().euler_characteristic(), 0);
    }

    #[test]
    fn unobserved_corners_leave_the_cube_out() {
        let mesh = extract([3, 3, 3], 1.0, |[x, y, z]| {
            if x == 2 && y == 2 && z == 2 {
                f32::NAN
            } else {
                x as f32 - 0.5
            }
        });
        // Four cubes cross the plane x = 0.5; the NaN corner belongs to a cube at x ≥ 1,
        // which does not cross it, so the plane is whole: 2 × 2 squares, 8 triangles.
        assert_eq!(mesh.triangles.len(), 8);
        let mesh = extract([3, 3, 3], 1.0, |[x, y, z]| {
            if x == 0 && y == 0 && z == 0 {
                f32::NAN
            } else {
                x as f32 - 0.5
            }
        });
        assert_eq!(mesh.triangles.len(), 6);
        for (p, n) in mesh.vertices.iter().zip(&mesh.normals) {
            assert!((p.x - 0.5).abs() < 1e-6);
            assert!((n.x - 1.0).abs() < 1e-6);
        }
    }

    proptest! {
        /// Random signs inside a box whose shell is outside: always a closed, consistently
        /// oriented surface with positive volume (crack-free on every face combination).
        #[test]
        fn random_fields_give_closed_surfaces(bits in proptest::collection::vec(any::<bool>(), 64)) {
            let mesh = extract([6, 6, 6], 1.0, |[x, y, z]| {
                let inner = [x, y, z].iter().all(|v| (1..=4).contains(v));
                if inner && bits[(x - 1) + 4 * (y - 1) + 16 * (z - 1)] { -1.0 } else { 1.0 }
            });
            assert_closed_oriented(&mesh);
            prop_assert!(mesh.triangles.is_empty() || enclosed_volume(&mesh) > 0.0);
        }
    }
}
