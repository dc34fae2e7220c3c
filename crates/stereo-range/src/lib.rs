//! Dense stereo range (seed 4.2.3, "Revised Stereo Autoscan"): disparity by semi-global
//! matching on the Bumblebee's rectified pairs, and the range image in the camera frame that
//! the surface meshes are built from.
//!
//! - [`Matcher`]: semi-global matching (Hirschmüller 2008) of census costs with the
//!   **right** image as reference, because the camera frame sits on the right lens (seed
//!   4.1.1): a disparity `d` at right pixel `(x, y)` matches left pixel `(x + d, y)`.
//!   Winner-take-all, sub-pixel parabola refined on the grey levels, uniqueness, left–right
//!   check and speckle removal; it replaces `hmctr_stereo::disparity`'s block matcher in
//!   use. Settings: [`SgmConfig`]; how it works, its memory and its speed: [`matcher`].
//! - [`range_image`]: the matched pixels' points in the camera frame, with their confidence.
//! - [`bad_pixels`]: Middlebury's bad-pixel and hole fractions against ground truth, which
//!   [`truth::Truth`] computes exactly for a rendered scene; [`pfm`] reads and writes the
//!   ground-truth files Middlebury uses, for comparisons with other matchers.
//!
//! Units: pixels for disparities, metres in the camera frame for points.

mod census;
mod config;
mod error;
mod evaluate;
pub mod matcher;
pub mod pfm;
mod range;
mod speckle;
pub mod truth;

pub use config::{Paths, SgmConfig};
pub use error::StereoError;
pub use evaluate::{bad_pixels, Evaluation};
pub use matcher::{Disparity, Matcher, WARMUP_ROWS};
pub use range::range_image;
