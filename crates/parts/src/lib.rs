//! Parts library (seed 5.2.2, appendix D), manual object modeler and the master part list
//! (seed 4.2.2).
//!
//! * [`Catalogue`]: standard pipe, tee, 90° and 45° elbow and flange dimensions for NPS 1, 2,
//!   2½, 3 and 4, schedules 40 and 80, SI; sources and the seed's disagreements in
//!   [`catalogue`].
//! * [`Part`], [`PartList`]: the model; [`PartList::save`] / [`PartList::load`] keep it in a
//!   model file (format in [`file`]); with the feature `ipc` (the sensor head enables it),
//!   `Part::to_sample` / `Part::from_sample` carry a part over IPC as a `shared_types::Part`.
//!   Without it this crate does not depend on `shared_types` (nor on iceoryx2).
//! * [`model_pipe`], [`model_tee`], [`model_elbow`]: a part from laser spots on the mock-up
//!   (see [`modeler`]).
//! * [`Part::solids`]: the space a part occupies, for clearances ([`Solid::clearance`]).
//! * [`Part::collides_with`]: whether two parts occupy the same space (joints excepted);
//!   [`PartList::add_clear`] refuses a part that collides with one already in the list.
//!
//! Units: SI inside (m, rad); the model file is in millimetres, sizes are named in inches.

pub mod catalogue;
mod collision;
pub mod file;
pub mod modeler;
mod part;

pub use catalogue::{Catalogue, CatalogueError, Dimensions, Form, NominalSize, PartKind, Schedule};
pub use collision::{segment_distance, Solid};
pub use file::{FileError, FileProblem, VERSION_LINE};
pub use modeler::{model_elbow, model_pipe, model_tee, ModelerConfig, PlacementError, Spot};
pub use part::{Part, PartError, PartList};
