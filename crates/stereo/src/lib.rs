//! Bumblebee stereo camera capture (seed 4.1.5): a scene-rendering simulator and a file backend.
//!
//! - [`camera`]: the calibrated intrinsics (4.3.2) and the two lenses in the camera frame
//!   (4.1.1): the frame is on the right lens, the left lens one 12 cm baseline along −x.
//! - [`StereoSource`]: the capture interface; it writes into the caller's buffers (a loaned
//!   shared-memory sample), so a frame costs no copy and no allocation.
//! - [`SimCamera`]: renders both images of the mock-up scene (crate `hmctr-scene`); the
//!   simulated head serves them as a camera process would.
//! - [`StreamCamera`]: a camera process behind a socket (the simulated head's renderer, or a
//!   site's frame-grabber adapter), triggered pair by pair; [`stream`] is its protocol.
//! - [`FileSource`], [`write_pgm`]: pairs of binary PGM files, played back or saved.
//! - [`disparity`]: SAD block matching with the right image as reference, for stereo range.
//!
//! Units: SI inside (m, rad); degrees only in the seed constants' names.

pub mod camera;
pub mod disparity;
mod file;
mod sim;
mod source;
pub mod stream;

pub use camera::{camera_looking_at, Intrinsics, StereoRig};
pub use file::{
    pair_paths, read_pgm, read_pgm_into, write_pair, write_pgm, FileProblem, FileSource, GreyImage,
    Playback,
};
pub use sim::{SimCamera, SimConfig};
pub use source::{now_ns, CaptureError, CaptureInfo, StereoSource};
pub use stream::StreamCamera;
