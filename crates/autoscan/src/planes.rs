//! The large planes of a scene — floor, table top, walls — taken out before parts are
//! searched for. They are most of a view (at 2 m, forty times the part's points), no
//! catalogue part has a plane anything like as wide, and a spin-image search that samples
//! the scene uniformly spends nearly all its samples on them: in the recognition bench's
//! views of parts 1.1–2.5 m away, 1–3 % of the samples fell on the part, too few for a
//! consistent set of correspondences.
//!
//! A plane is found by RANSAC over oriented points: one point and its normal propose a
//! plane, scored by the points of a fixed subsample within a distance of it with normals
//! alike. The best plane's points are taken out only when they spread wider than any part,
//! both ways across the plane; planes are taken one after another until the largest left is
//! not that wide.

use hmctr_spin_images::XorShift;
use hmctr_surface::Mesh;
use nalgebra::{Point3, Vector3};

/// How large planes are found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneConfig {
    /// A point is on a plane this close to it, m (a fused view's range noise at 2.5 m,
    /// with margin).
    pub distance_m: f32,
    /// ... and with a normal within this angle of the plane's, rad (loose: at range a
    /// fused surface's normals wander).
    pub max_angle_rad: f32,
    /// A plane is large when its points spread wider than this both ways, m (between the
    /// 2nd and 98th percentiles of their positions across it). The catalogue's widest
    /// flat face, a 4 in flange's, is 0.23 m across; a table seen past a part and a
    /// board, 0.4 m or more.
    pub min_extent_m: f32,
    /// Planes proposed per plane found.
    pub iterations: usize,
    /// Points the proposals are scored on.
    pub subsample: usize,
    /// Planes taken out at most.
    pub max_planes: usize,
    pub seed: u64,
}

impl Default for PlaneConfig {
    fn default() -> Self {
        Self {
            distance_m: 0.008,
            max_angle_rad: 90f32.to_radians(),
            min_extent_m: 0.3,
            iterations: 150,
            subsample: 3000,
            max_planes: 4,
            seed: 1,
        }
    }
}

/// For each vertex of `mesh`, whether it lies on one of its large planes. Vertices without
/// a finite point and normal are never on one.
pub fn on_large_planes(mesh: &Mesh, config: &PlaneConfig) -> Vec<bool> {
    let finite = |i: usize| {
        mesh.vertices[i].coords.iter().all(|c| c.is_finite())
            && mesh
                .normals
                .get(i)
                .is_some_and(|n| n.iter().all(|c| c.is_finite()))
    };
    let mut on = vec![false; mesh.vertices.len()];
    let mut left: Vec<usize> = (0..mesh.vertices.len()).filter(|&i| finite(i)).collect();
    let cos = config.max_angle_rad.cos();
    let mut rng = XorShift::new(config.seed);
    let fits = |i: usize, p: &Point3<f32>, n: &Vector3<f32>| {
        (mesh.vertices[i] - p).dot(n).abs() <= config.distance_m
            && mesh.normals[i].dot(n).abs() >= cos
    };
    for _ in 0..config.max_planes {
        if left.len() < 3 {
            break;
        }
        let probe: Vec<usize> = rng
            .sample(left.len(), config.subsample)
            .into_iter()
            .map(|k| left[k as usize])
            .collect();
        // Three points propose a plane (a fused view's normals are too noisy at range to
        // propose one from a single point); the best is refitted to its points.
        let mut best: Option<(Point3<f32>, Vector3<f32>, usize)> = None;
        for _ in 0..config.iterations {
            let [a, b, c] = [0; 3].map(|_| mesh.vertices[probe[rng.below(probe.len())]]);
            let n = (b - a).cross(&(c - a));
            if n.norm() < 1e-6 {
                continue;
            }
            let n = n.normalize();
            let support = probe.iter().filter(|&&i| fits(i, &a, &n)).count();
            if best.is_none_or(|(_, _, s)| support > s) {
                best = Some((a, n, support));
            }
        }
        let Some((p, n, _)) = best else { break };
        let inliers: Vec<usize> = left.iter().copied().filter(|&i| fits(i, &p, &n)).collect();
        let (p, n) = fit_plane(mesh, &inliers).unwrap_or((p, n));
        let inliers: Vec<usize> = left.iter().copied().filter(|&i| fits(i, &p, &n)).collect();
        // Only the plane's wide connected pieces: an unbounded plane also cuts through
        // parts, and takes a band of their points.
        for piece in pieces(mesh, &inliers) {
            if wide(mesh, &piece, &n, config.min_extent_m) {
                for &i in &piece {
                    on[i] = true;
                }
            }
        }
        // Its narrow pieces are not proposed again either.
        let plane: std::collections::HashSet<usize> = inliers.into_iter().collect();
        left.retain(|i| !plane.contains(i));
    }
    on
}

/// The points `inliers` in pieces joined by the mesh's edges.
fn pieces(mesh: &Mesh, inliers: &[usize]) -> Vec<Vec<usize>> {
    let mut slot = vec![u32::MAX; mesh.vertices.len()];
    for (k, &i) in inliers.iter().enumerate() {
        slot[i] = k as u32;
    }
    let mut parent: Vec<u32> = (0..inliers.len() as u32).collect();
    fn root(parent: &mut [u32], mut k: u32) -> u32 {
        while parent[k as usize] != k {
            parent[k as usize] = parent[parent[k as usize] as usize];
            k = parent[k as usize];
        }
        k
    }
    for t in &mesh.triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (
                slot.get(a as usize).copied().unwrap_or(u32::MAX),
                slot.get(b as usize).copied().unwrap_or(u32::MAX),
            );
            if a != u32::MAX && b != u32::MAX {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                parent[ra as usize] = rb;
            }
        }
    }
    let mut groups: std::collections::HashMap<u32, Vec<usize>> = Default::default();
    for (k, &i) in inliers.iter().enumerate() {
        groups
            .entry(root(&mut parent, k as u32))
            .or_default()
            .push(i);
    }
    groups.into_values().collect()
}

/// The least-squares plane of the points `inliers`: their centroid and the direction of
/// least spread.
fn fit_plane(mesh: &Mesh, inliers: &[usize]) -> Option<(Point3<f32>, Vector3<f32>)> {
    if inliers.len() < 3 {
        return None;
    }
    let c = inliers.iter().fold(Vector3::<f64>::zeros(), |s, &i| {
        s + mesh.vertices[i].coords.cast()
    }) / inliers.len() as f64;
    let scatter = inliers
        .iter()
        .fold(nalgebra::Matrix3::<f64>::zeros(), |s, &i| {
            let d = mesh.vertices[i].coords.cast::<f64>() - c;
            s + d * d.transpose()
        });
    let eigen = scatter.symmetric_eigen();
    let k = eigen.eigenvalues.imin();
    let n = eigen.eigenvectors.column(k).into_owned().cast::<f32>();
    Some((Point3::from(c.cast::<f32>()), n.normalize()))
}

/// Whether the points `inliers` spread wider than `extent` along two directions across
/// the plane of normal `n`, between their 2nd and 98th percentiles.
fn wide(mesh: &Mesh, inliers: &[usize], n: &Vector3<f32>, extent: f32) -> bool {
    if inliers.len() < 50 {
        return false;
    }
    let u = n.cross(&Vector3::x());
    let u = if u.norm() < 0.1 {
        n.cross(&Vector3::y())
    } else {
        u
    }
    .normalize();
    let v = n.cross(&u);
    let spread = |axis: &Vector3<f32>| {
        let mut x: Vec<f32> = inliers
            .iter()
            .map(|&i| mesh.vertices[i].coords.dot(axis))
            .collect();
        x.sort_by(f32::total_cmp);
        let at = |f: f32| x[((x.len() - 1) as f32 * f) as usize];
        at(0.98) - at(0.02)
    };
    spread(&u) > extent && spread(&v) > extent
}

/// The mesh without the vertices where `drop` holds, and without their triangles.
pub fn without(mesh: &Mesh, drop: &[bool]) -> Mesh {
    mesh.keeping(|i| !drop.get(i).copied().unwrap_or(false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Unit;

    /// A grid of `nu` × `nv` vertices at `at(i, j)` with normals `normal(i, j)`, triangulated.
    fn grid(
        nu: usize,
        nv: usize,
        at: impl Fn(usize, usize) -> Point3<f32>,
        normal: impl Fn(usize, usize) -> Vector3<f32>,
    ) -> Mesh {
        let mut mesh = Mesh::default();
        for j in 0..nv {
            for i in 0..nu {
                mesh.vertices.push(at(i, j));
                mesh.normals.push(Unit::new_normalize(normal(i, j)));
            }
        }
        let id = |i: usize, j: usize| (j * nu + i) as u32;
        for j in 0..nv - 1 {
            for i in 0..nu - 1 {
                mesh.triangles
                    .push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                mesh.triangles
                    .push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        mesh
    }

    fn merge(meshes: &[Mesh]) -> (Mesh, Vec<std::ops::Range<usize>>) {
        let mut out = Mesh::default();
        let mut ranges = Vec::new();
        for m in meshes {
            let start = out.vertices.len();
            out.merge(m);
            ranges.push(start..out.vertices.len());
        }
        (out, ranges)
    }

    /// A 1.2 m table top at z = 0 (5 mm grid); a 30 mm pipe 10 mm above it; a 0.2 m plate
    /// (a flange's face) at z = 0.3; and a wall at x = 0.05 whose plane cuts through the
    /// pipe but whose surface is 0.5 m away from it.
    fn scene() -> (Mesh, Vec<std::ops::Range<usize>>) {
        let step = 0.005;
        let table = grid(
            241,
            241,
            |i, j| Point3::new(i as f32 * step - 0.6, j as f32 * step - 0.6, 0.0),
            |_, _| Vector3::z(),
        );
        let (r, n) = (0.03f32, 38);
        let pipe = grid(
            n,
            41,
            |i, j| {
                let a = std::f32::consts::PI * i as f32 / (n - 1) as f32;
                Point3::new(j as f32 * step - 0.1, r * a.cos(), 0.01 + r + r * a.sin())
            },
            |i, _| {
                let a = std::f32::consts::PI * i as f32 / (n - 1) as f32;
                Vector3::new(0.0, a.cos(), a.sin())
            },
        );
        let plate = grid(
            41,
            41,
            |i, j| Point3::new(i as f32 * step + 0.2, j as f32 * step + 0.2, 0.3),
            |_, _| Vector3::z(),
        );
        let wall = grid(
            81,
            81,
            |i, j| Point3::new(0.05, i as f32 * step + 0.5, j as f32 * step + 0.05),
            |_, _| -Vector3::x(),
        );
        merge(&[table, pipe, plate, wall])
    }

    #[test]
    fn only_wide_planes_are_taken() {
        let (mesh, parts) = scene();
        let on = on_large_planes(&mesh, &PlaneConfig::default());
        let taken = |r: &std::ops::Range<usize>| r.clone().filter(|&i| on[i]).count();
        assert_eq!(taken(&parts[0]), parts[0].len(), "the table");
        assert_eq!(taken(&parts[1]), 0, "the pipe");
        assert_eq!(taken(&parts[2]), 0, "the plate");
        assert_eq!(taken(&parts[3]), parts[3].len(), "the wall");
    }

    #[test]
    fn without_keeps_the_rest_and_its_triangles() {
        let (mesh, parts) = scene();
        let on = on_large_planes(&mesh, &PlaneConfig::default());
        let rest = without(&mesh, &on);
        assert_eq!(rest.vertices.len(), parts[1].len() + parts[2].len());
        // The pipe's and the plate's triangles, none of the planes'.
        assert_eq!(rest.triangles.len(), 2 * (37 * 40 + 40 * 40));
        assert!(rest
            .triangles
            .iter()
            .all(|t| t.iter().all(|&v| (v as usize) < rest.vertices.len())));
    }
}
