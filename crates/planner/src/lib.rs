//! The RTSA task planner (seed §2.3, §4.2.2, Fig. 4 and B-14): from the site model, the
//! Titan II model and a tool library to a checked plan in the executive's format.
//!
//! * [`PlannerConfig`] (`config/planner.toml`): the arm's envelope, the tools (band saw,
//!   drill, the bare jaw) with their geometry, settings and stands, the defaults.
//! * [`Spec`] ([`parse_spec`]): the operator's answers — tool, cuts (part, offset along its
//!   axis, the approach arrow's turn, mode), via points — as a TOML file.
//! * [`CutPlane`]: the seed's Cut point selection — the cut point, approach point (where
//!   velocity scaling begins) and final point (where the cut ends) from the part's outer
//!   diameter and the tool's geometry.
//! * [`make`]: the plan, with the assist definition of an assisted cut written from its
//!   plane, and the check before save — [`hmctr_plan::check`] (reach, one IK branch, joint
//!   speed and acceleration) and the clearance of the arm's links and the tool from every
//!   part along every move ([`clearance`]), a refusal naming the step, the segment and the
//!   part.
//!
//! No I/O: the caller reads the files (`hmctl plan make`).

pub mod clearance;
mod config;
mod error;
mod geometry;
mod make;
mod spec;

pub use config::{pose_mm_deg, Capsule, Drill, PlannerConfig, Saw, Stand, Tool, ToolKind};
pub use error::Located;
pub use geometry::{CutPlane, CutPoses};
pub use make::{make, Inputs, Made, Planned, Refusal};
pub use spec::{parse_spec, CutSpec, Draft, DraftCut, Field, Mode, Spec, DEFAULT_ASSIST};

/// The shipped `config/planner.toml`, for tests and tools that run without a config dir.
pub const NOMINAL_CONFIG: &str = include_str!("../../../config/planner.toml");
