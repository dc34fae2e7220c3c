//! Stereo autoscan (seed 4.2.3): the work site's stereo pairs fused into one surface, and the
//! catalogue's piping parts found in it — the "inverse CAD" the seed's range autoscan did,
//! from the Bumblebee's pairs. No I/O: the process (`hmctr-autoscan`) feeds it pairs and
//! caches its libraries.
//!
//! * [`ViewFusion`]: each pair → disparity (semi-global matching, `hmctr-stereo-range`) →
//!   range image in the camera frame, cut to the operator's region of interest → fused in
//!   the world frame by the camera pose at exposure (`hmctr-surface`'s TSDF, bounded memory).
//! * [`model_mesh`]: a catalogue part's surface as the fusion would see it — the part alone,
//!   ray-cast from views all round and fused at the same voxel size — so model and scene
//!   meshes share one resolution, as spin images need.
//! * [`Recogniser`]: spin-image libraries of the wanted catalogue entries (built once; the
//!   process caches their bytes), found in the merged surface (`hmctr-spin-images`), each
//!   result a [`Recognised`] part with its world pose and score; weak matches are refused.
//!   The scene's large planes (floor, table) are taken out first ([`planes`]).

mod fusion;
mod model;
pub mod planes;
mod recognise;

pub use fusion::{Roi, ScanError, ViewFusion, ViewReport};
pub use model::{model_mesh, MODEL_PIPE_LENGTH};
pub use recognise::{
    continuation, Entry, LibraryNote, LibrarySource, Recognised, Recogniser, RecogniserConfig,
};
