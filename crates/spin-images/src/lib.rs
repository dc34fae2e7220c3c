//! Surface matching (seed 4.2.3, Johnson & Hebert 1999, "Using spin images for efficient
//! object recognition in cluttered 3D scenes"): spin images of oriented points,
//! correspondences by their similarity, a robust rigid transform, refined by ICP.
//!
//! Stereo autoscan needs matching twice: to register overlapping views before they are
//! merged ([`register`]), and to find the modelled piping parts in the merged scene
//! ([`find`], with the model's images compressed in a [`SpinLibrary`] that can be cached
//! as bytes). Inputs are [`hmctr_surface::Mesh`]es in metres; poses are `f64` isometries
//! that map the model (or the source view) into the scene (the target view).
//!
//! Pieces, in the order a match uses them: `surface` (a mesh checked for matching, with a
//! `kdtree`), `spin` (the images), `similarity` (comparing them), `library` (PCA
//! compression), `correspond` (geometric consistency and RANSAC), `rigid` (the
//! least-squares rigid transform and the seeded generator), `icp`, and `matching` (the two
//! uses and their verification).
//!
//! Every random choice comes from `MatchConfig::seed`, so a match is repeatable; parallel
//! work runs on the configured number of scoped threads and gives the same result on any
//! number of them.

mod correspond;
mod error;
mod icp;
mod kdtree;
mod library;
mod matching;
mod parallel;
mod rigid;
mod similarity;
mod spin;
mod surface;

pub use error::{LibraryError, MatchError};
pub use icp::IcpConfig;
pub use library::{LibraryConfig, SpinLibrary};
pub use matching::{
    add_s, diagnose, find, find_in, register, Diagnosis, HypothesisReport, Match, MatchConfig,
    Scene,
};
pub use rigid::XorShift;
pub use similarity::{similarity, Similarity};
pub use spin::{spin_images, SpinConfig, SpinImage};
