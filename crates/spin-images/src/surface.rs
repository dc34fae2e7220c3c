//! A mesh checked for matching: its finite oriented points (vertex and unit normal), the
//! mesh vertex each came from, the mesh resolution, and a k-d tree for neighbour queries.

use hmctr_surface::Mesh;
use nalgebra::{Point3, Vector3};

use crate::kdtree::KdTree;
use crate::MatchError;

pub(crate) struct Surface {
    pub points: Vec<Point3<f32>>,
    /// Unit normals, one per point.
    pub normals: Vec<Vector3<f32>>,
    /// The mesh vertex index of each point.
    pub vertices: Vec<u32>,
    /// Median edge length of the mesh, m (0 without edges).
    pub resolution: f32,
    tree: KdTree,
}

impl Surface {
    /// The mesh's oriented points. A vertex with a non-finite coordinate or a normal that is
    /// not a finite non-zero vector is left out (range meshes may carry such holes); a normal
    /// off unit length is renormalised. Points all in one place (or fewer than two) are no
    /// surface: none is kept. Normals missing or triangles out of range are errors.
    pub fn from_mesh(mesh: &Mesh) -> Result<Self, MatchError> {
        let n = mesh.vertices.len();
        if mesh.normals.len() != n {
            return Err(MatchError::Normals {
                vertices: n,
                normals: mesh.normals.len(),
            });
        }
        for (triangle, t) in mesh.triangles.iter().enumerate() {
            if let Some(&vertex) = t.iter().find(|&&v| v as usize >= n) {
                return Err(MatchError::Triangle {
                    triangle,
                    vertex,
                    vertices: n,
                });
            }
        }
        let (mut points, mut normals, mut vertices) = (Vec::new(), Vec::new(), Vec::new());
        for (i, (p, normal)) in mesh.vertices.iter().zip(&mesh.normals).enumerate() {
            let normal = normal.into_inner();
            let length = normal.norm();
            let finite = p.coords.iter().all(|c| c.is_finite()) && length.is_finite();
            if finite && length > 1e-6 {
                points.push(*p);
                normals.push(normal / length);
                vertices.push(i as u32);
            }
        }
        if points.windows(2).all(|pair| pair[0] == pair[1]) {
            return Ok(Self::new(Vec::new(), Vec::new(), Vec::new(), 0.0));
        }
        Ok(Self::new(points, normals, vertices, mesh.resolution()))
    }

    pub fn new(
        points: Vec<Point3<f32>>,
        normals: Vec<Vector3<f32>>,
        vertices: Vec<u32>,
        resolution: f32,
    ) -> Self {
        Self {
            tree: KdTree::new(&points),
            points,
            normals,
            vertices,
            resolution,
        }
    }

    /// The points of `self` for which `keep` holds (same resolution).
    pub fn subset(&self, keep: impl Fn(usize) -> bool) -> Self {
        let chosen: Vec<usize> = (0..self.len()).filter(|&i| keep(i)).collect();
        Self::new(
            chosen.iter().map(|&i| self.points[i]).collect(),
            chosen.iter().map(|&i| self.normals[i]).collect(),
            chosen.iter().map(|&i| self.vertices[i]).collect(),
            self.resolution,
        )
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Each point within `radius` of `p`, in no order, to `visit`.
    pub fn within(&self, p: &Point3<f32>, radius: f32, mut visit: impl FnMut(usize)) {
        self.tree.within(p, radius, |i, _| visit(i as usize));
    }

    /// The nearest point within `radius` of `p`, and its distance.
    pub fn nearest(&self, p: &Point3<f32>, radius: f32) -> Option<(u32, f32)> {
        self.tree.nearest(p, radius)
    }
}
