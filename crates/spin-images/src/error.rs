//! What can go wrong: a mesh that cannot be matched as given, a configuration out of range,
//! a library file that is not a whole, current library.

use thiserror::Error;

/// Why a mesh, a configuration or a library cannot be used. Empty or degenerate geometry
/// (no points, all points in one place) is not an error: it gives no match.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MatchError {
    #[error("the mesh has {vertices} vertices but {normals} normals (one unit normal per vertex is needed)")]
    Normals { vertices: usize, normals: usize },
    #[error("triangle {triangle} refers to vertex {vertex}, past the mesh's {vertices} vertices")]
    Triangle {
        triangle: usize,
        vertex: u32,
        vertices: usize,
    },
    #[error("vertex {0} is not an oriented point of the mesh (out of range, or a non-finite point or normal)")]
    Vertex(u32),
    #[error("the mesh has no edge of non-zero length to size spin-image bins from: set SpinConfig::bin_size")]
    NoResolution,
    #[error("the model has no oriented point with a spin image to put in a library")]
    EmptyModel,
    #[error("the library was built from another model mesh than the one given")]
    ModelMismatch,
    #[error("configuration: {0}")]
    Config(&'static str),
}

/// Why bytes are not a spin-image library. The caller rebuilds the library from its model.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LibraryError {
    #[error("{0} bytes are too few for a spin-image library")]
    Truncated(usize),
    #[error("not a spin-image library (bad magic)")]
    Magic,
    #[error("spin-image library format version {0}, this build reads version {1}")]
    Version(u32, u32),
    #[error("spin-image library checksum mismatch (corrupt bytes)")]
    Checksum,
    #[error("spin-image library inconsistent: {0}")]
    Invalid(&'static str),
}
