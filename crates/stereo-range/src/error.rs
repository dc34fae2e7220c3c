//! What can go wrong: a configuration out of range, images that do not fit the matcher, a
//! disparity whose buffers disagree with its size, buffers too large to allocate.

use thiserror::Error;

/// Why a matcher cannot be built or a computation cannot run. Images without texture are
/// not an error: they give a disparity without matches.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StereoError {
    #[error("image size {width}×{height}: both sides must be at least one pixel")]
    EmptyImage { width: usize, height: usize },
    #[error("{which} image has {len} pixels, the matcher is for {width}×{height}")]
    ImageSize {
        which: &'static str,
        len: usize,
        width: usize,
        height: usize,
    },
    #[error("configuration: {0}")]
    Config(&'static str),
    #[error("depth range {near} … {far} m: need 0 < near < far, both finite")]
    DepthRange { near: f64, far: f64 },
    #[error(
        "{width}×{height} × {disparities} disparities needs more memory than can be allocated"
    )]
    TooLarge {
        width: usize,
        height: usize,
        disparities: usize,
    },
    /// A [`crate::Disparity`] (its fields are public) whose buffers are not width × height.
    #[error("{what} has {len} values, its size {width}×{height} needs {}", width * height)]
    Malformed {
        what: &'static str,
        len: usize,
        width: usize,
        height: usize,
    },
    #[error("{what} is {width}×{height}, expected {expected_width}×{expected_height}")]
    SizeMismatch {
        what: &'static str,
        width: usize,
        height: usize,
        expected_width: usize,
        expected_height: usize,
    },
}
