//! A triangle mesh with per-vertex normals: what one view gives, what merging builds, what
//! matching and recognition take.
//!
//! Besides the mesh itself: moving it between frames, joining meshes, thinning it to a
//! uniform resolution (spin images want uniformly sampled oriented points, Johnson & Hebert
//! 1999 §2) and a topology report (is the merged surface closed where it was seen?).

use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::grid_hash::{GridMap, GridSet};

/// Vertices, one unit normal per vertex (pointing out of the surface, towards the sensor for
/// a single view) and triangles as vertex indices, counter-clockwise seen from outside.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Point3<f32>>,
    pub normals: Vec<Unit<Vector3<f32>>>,
    pub triangles: Vec<[u32; 3]>,
}

/// How a mesh's triangles meet along their edges. Triangles that repeat a vertex or index
/// past the vertices are left out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Topology {
    /// Vertices used by a triangle.
    pub vertices: usize,
    /// Distinct edges.
    pub edges: usize,
    pub triangles: usize,
    /// Edges of only one triangle: the rim of a hole or of an unseen region.
    pub boundary_edges: usize,
    /// Edges of more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges of two triangles that run along it the same way (their normals disagree).
    pub misoriented_edges: usize,
}

impl Topology {
    /// Every edge joins exactly two triangles: the mesh bounds a solid.
    pub fn is_closed(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0
    }

    /// Neighbouring triangles agree on which side is out.
    pub fn is_consistently_oriented(&self) -> bool {
        self.misoriented_edges == 0
    }

    /// V − E + F: 2 for each closed sphere-like piece, 0 for a torus.
    pub fn euler_characteristic(&self) -> i64 {
        self.vertices as i64 - self.edges as i64 + self.triangles as i64
    }
}

impl Mesh {
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// The mesh resolution (Johnson & Hebert): the median edge length, m; 0 for a mesh
    /// without triangles. Spin-image bin sizes are set from it.
    pub fn resolution(&self) -> f32 {
        let mut edges: Vec<f32> = self
            .triangles
            .iter()
            .flat_map(|t| {
                [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])].map(|(a, b)| {
                    match (self.vertices.get(a as usize), self.vertices.get(b as usize)) {
                        (Some(a), Some(b)) => (a - b).norm(),
                        _ => f32::NAN,
                    }
                })
            })
            .filter(|l| l.is_finite())
            .collect();
        if edges.is_empty() {
            return 0.0;
        }
        let mid = edges.len() / 2;
        *edges.select_nth_unstable_by(mid, f32::total_cmp).1
    }

    /// The mesh moved by `pose` (e.g. sensor → world). A pose with a non-finite part gives
    /// an empty mesh: there is nowhere meaningful to put the vertices.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Mesh {
        let parts = pose
            .translation
            .vector
            .iter()
            .chain(pose.rotation.coords.iter());
        if !parts.into_iter().all(|v| v.is_finite()) {
            return Mesh::default();
        }
        let pose: Isometry3<f32> = pose.cast();
        Mesh {
            vertices: self.vertices.iter().map(|p| pose * p).collect(),
            normals: self.normals.iter().map(|n| pose.rotation * n).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// The vertices `keep` holds for (by index), with their normals, and the triangles whose
    /// three corners all stay.
    pub fn keeping(&self, keep: impl Fn(usize) -> bool) -> Mesh {
        let mut index = vec![u32::MAX; self.vertices.len()];
        let mut out = Mesh::default();
        for (i, (p, n)) in self.vertices.iter().zip(&self.normals).enumerate() {
            if keep(i) {
                index[i] = out.vertices.len() as u32;
                out.vertices.push(*p);
                out.normals.push(*n);
            }
        }
        out.triangles = self
            .triangles
            .iter()
            .filter_map(|t| {
                let t = t.map(|v| index.get(v as usize).copied().unwrap_or(u32::MAX));
                t.iter().all(|&v| v != u32::MAX).then_some(t)
            })
            .collect();
        out
    }

    /// Appends `other` (in the same frame); its triangles index its own vertices after ours.
    pub fn merge(&mut self, other: &Mesh) {
        // Indices are u32: a mesh has fewer than 2³² vertices (that would be 100 GB).
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.normals.extend_from_slice(&other.normals);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + offset)));
    }

    /// The mesh thinned by vertex clustering (Rossignac & Borrel 1993) on a grid of
    /// `resolution_m` cells: one vertex per occupied cell at the mean of its vertices, with
    /// the renormalised mean of their normals; triangles that collapse (two corners in one
    /// cell) or repeat another are dropped. On a surface whose curvature radius R is larger
    /// than the cell the new vertices stay within 3·res² / (8R) of it (the sag of a chord
    /// across a cell), and on a plane on it.
    ///
    /// Vertices with a non-finite coordinate or no normal are dropped with their triangles;
    /// vertices whose triangles all collapse are kept, as oriented points. A resolution that
    /// is not a positive number leaves the mesh as it is.
    pub fn decimated(&self, resolution_m: f32) -> Mesh {
        if !(resolution_m > 0.0 && resolution_m.is_finite()) {
            return self.clone();
        }
        struct Cluster {
            sum: Vector3<f32>,
            normal_sum: Vector3<f32>,
            first_normal: Unit<Vector3<f32>>,
            count: f32,
        }
        let mut cells: GridMap<[i32; 3], u32> = GridMap::default();
        let mut clusters: Vec<Cluster> = Vec::new();
        let mut cluster_of = vec![u32::MAX; self.vertices.len()];
        for (i, (p, n)) in self.vertices.iter().zip(&self.normals).enumerate() {
            if !p.coords.iter().all(|c| c.is_finite()) {
                continue;
            }
            // `as` saturates, so a vertex far beyond ±2³¹ cells shares an edge cell: no panic.
            let cell = p.coords.map(|c| (c / resolution_m).floor() as i32).into();
            let k = *cells.entry(cell).or_insert_with(|| {
                clusters.push(Cluster {
                    sum: Vector3::zeros(),
                    normal_sum: Vector3::zeros(),
                    first_normal: *n,
                    count: 0.0,
                });
                clusters.len() as u32 - 1
            });
            let c = &mut clusters[k as usize];
            c.sum += p.coords;
            c.normal_sum += n.into_inner();
            c.count += 1.0;
            cluster_of[i] = k;
        }
        let mut seen = GridSet::default();
        let triangles = self
            .triangles
            .iter()
            .filter_map(|t| {
                let t = t.map(|i| cluster_of.get(i as usize).copied().unwrap_or(u32::MAX));
                let distinct = t[0] != t[1] && t[1] != t[2] && t[2] != t[0];
                let mut key = t;
                key.sort_unstable();
                (t[0] != u32::MAX && t[1] != u32::MAX && t[2] != u32::MAX && distinct)
                    .then_some(t)
                    .filter(|_| seen.insert(key))
            })
            .collect();
        Mesh {
            vertices: clusters.iter().map(|c| (c.sum / c.count).into()).collect(),
            // Opposite normals (two sides of a thin wall in one cell) cancel: keep one.
            normals: clusters
                .iter()
                .map(|c| Unit::try_new(c.normal_sum, 1e-6).unwrap_or(c.first_normal))
                .collect(),
            triangles,
        }
    }

    /// How the triangles meet along their edges (closed? consistently oriented? Euler
    /// characteristic).
    pub fn topology(&self) -> Topology {
        let n = self.vertices.len();
        let mut used = vec![false; n];
        // Per undirected edge (low, high): triangles using it, and how many run low → high.
        let mut edges: GridMap<(u32, u32), (u32, u32)> = GridMap::default();
        let mut triangles = 0;
        for t in &self.triangles {
            let distinct = t[0] != t[1] && t[1] != t[2] && t[2] != t[0];
            if !distinct || t.iter().any(|&i| i as usize >= n) {
                continue;
            }
            triangles += 1;
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                used[a as usize] = true;
                let e = edges.entry((a.min(b), a.max(b))).or_default();
                e.0 += 1;
                e.1 += u32::from(a < b);
            }
        }
        let mut topology = Topology {
            vertices: used.iter().filter(|&&u| u).count(),
            edges: edges.len(),
            triangles,
            ..Topology::default()
        };
        for &(count, forward) in edges.values() {
            match count {
                1 => topology.boundary_edges += 1,
                2 if forward != 1 => topology.misoriented_edges += 1,
                2 => {}
                _ => topology.non_manifold_edges += 1,
            }
        }
        topology
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A unit square in z = 0 made of two triangles facing +z.
    fn square() -> Mesh {
        Mesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
            ],
            normals: vec![Vector3::z_axis(); 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    /// A regular tetrahedron's surface, facing out.
    fn tetrahedron() -> Mesh {
        let v = [[1., 1., 1.], [1., -1., -1.], [-1., 1., -1.], [-1., -1., 1.]];
        let vertices: Vec<Point3<f32>> = v.iter().map(|&p| Point3::from(p)).collect();
        Mesh {
            normals: vertices
                .iter()
                .map(|p| Unit::new_normalize(p.coords))
                .collect(),
            vertices,
            triangles: vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
        }
    }

    #[test]
    fn resolution_is_the_median_edge_and_ignores_bad_indices() {
        let mut m = square();
        // Edges: four of 1 and two diagonals of √2: the median (index 3 of 6) is 1.
        assert_eq!(m.resolution(), 1.0);
        m.triangles.push([0, 1, 99]);
        assert_eq!(m.resolution(), 1.0);
        assert_eq!(Mesh::default().resolution(), 0.0);
    }

    #[test]
    fn topology_tells_closed_from_open_and_misoriented() {
        let t = tetrahedron().topology();
        assert!(t.is_closed() && t.is_consistently_oriented());
        assert_eq!(t.euler_characteristic(), 2);
        let s = square().topology();
        assert_eq!(
            (s.boundary_edges, s.edges, s.euler_characteristic()),
            (4, 5, 1)
        );
        let mut flipped = tetrahedron();
        flipped.triangles[0] = [0, 2, 1];
        assert_eq!(flipped.topology().misoriented_edges, 3);
        let mut fin = tetrahedron();
        fin.vertices.push(Point3::new(2.0, 2.0, 2.0));
        fin.normals.push(Vector3::x_axis());
        fin.triangles.push([0, 1, 4]);
        assert_eq!(fin.topology().non_manifold_edges, 1);
    }

    #[test]
    fn transformed_moves_vertices_and_turns_normals() {
        let pose = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        let m = square().transformed(&pose);
        // x about 90°: (x, y, z) → (x, −z, y), then the translation.
        assert!((m.vertices[2] - Point3::new(2.0, 2.0, 4.0)).norm() < 1e-6);
        assert!((m.normals[0].into_inner() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
        assert_eq!(m.triangles, square().triangles);
        let mut nan = pose;
        nan.translation.vector.x = f64::NAN;
        assert!(square().transformed(&nan).is_empty());
    }

    #[test]
    fn merge_offsets_the_second_mesh_indices() {
        let mut m = square();
        m.merge(&tetrahedron());
        assert_eq!(m.vertices.len(), 8);
        assert_eq!(m.triangles[2], [4, 5, 6]);
        let t = m.topology();
        assert_eq!((t.triangles, t.boundary_edges), (6, 4));
    }

    #[test]
    fn decimation_clusters_per_cell_and_drops_collapsed_triangles() {
        // A 10 × 10 grid of 0.1 m squares on z = 0.5 decimated at 0.25 m: vertices at
        // 0, 0.1 … 1.0 fall into cells [0, 0.25), … so 5 cells per axis.
        let n = 11;
        let mut m = Mesh::default();
        for j in 0..n {
            for i in 0..n {
                m.vertices
                    .push(Point3::new(i as f32 * 0.1, j as f32 * 0.1, 0.5));
                m.normals.push(Vector3::z_axis());
            }
        }
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = j * n + i;
                m.triangles.push([v, v + 1, v + n + 1]);
                m.triangles.push([v, v + n + 1, v + n]);
            }
        }
        let d = m.decimated(0.25);
        assert_eq!(d.vertices.len(), 25);
        // Cell x ∈ [0, 0.25) holds columns 0, 0.1, 0.2: mean 0.1.
        assert!((d.vertices[0] - Point3::new(0.1, 0.1, 0.5)).norm() < 1e-6);
        assert!(d.vertices.iter().all(|p| (p.z - 0.5).abs() < 1e-6));
        assert!(d.normals.iter().all(|n| (n.z - 1.0).abs() < 1e-6));
        let t = d.topology();
        assert!(t.is_consistently_oriented() && t.non_manifold_edges == 0);
        assert_eq!(t.euler_characteristic(), 1, "still one disc");
        assert!(d.triangles.iter().all(|t| {
            let [a, b, c] = t.map(|i| d.vertices[i as usize]);
            (b - a).cross(&(c - a)).z > 0.0
        }));
        // Bad resolutions leave it alone; a NaN vertex goes with its triangles.
        assert_eq!(m.decimated(0.0), m);
        assert_eq!(m.decimated(f32::NAN), m);
        m.vertices[0].x = f32::NAN;
        let d = m.decimated(0.25);
        assert!(d.vertices.iter().all(|p| p.x.is_finite()));
    }
}
