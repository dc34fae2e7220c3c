//! Surfaces from range data (seed 4.2.3, "merging"): the organised range image a stereo pair
//! or a scanner gives, the triangle mesh made from it, the fusion of many registered views
//! into one mesh, and PLY files for MeshLab, CloudCompare and Open3D.
//!
//! * [`Mesh::from_range_image`]: one view's surface, broken at depth discontinuities and
//!   grazing angles ([`grid_mesh`]).
//! * [`Mesh::decimated`] to a uniform resolution, [`Mesh::transformed`] between frames,
//!   [`Mesh::merge`], and [`Mesh::topology`] (closed? consistently oriented? Euler
//!   characteristic).
//! * [`TsdfVolume`]: registered views fused into one signed distance volume (Curless & Levoy
//!   1996, in place of the seed's occupancy grids), then one mesh by marching cubes
//!   (Lorensen & Cline 1987); how and why in [`fusion`].
//! * [`ply`]: binary PLY out and back.
//!
//! Geometry is `f32` metres: perception works on millions of points, and a millimetre at
//! 10 m is 1e-4 relative, far inside f32's 6e-8. Poses between frames are `f64` isometries
//! (the rest of the system's), converted once per view.

pub mod fusion;
mod grid_hash;
pub mod grid_mesh;
mod marching_cubes;
mod mesh;
pub mod ply;
mod range_image;

pub use fusion::{FusionConfig, FusionError, IntegrationStats, TsdfVolume, BLOCK_BYTES};
pub use grid_mesh::{GridMeshConfig, MeshError};
pub use mesh::{Mesh, Topology};
pub use range_image::{RangeImage, RangeImageError};
