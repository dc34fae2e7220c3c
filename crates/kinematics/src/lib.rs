//! Kinematic model of a Schilling Titan II-shaped 6-DOF hydraulic manipulator.
//!
//! * Units: SI everywhere (m, rad, s). Millimetres and degrees appear only at the
//!   boundaries: [`pose_from_plan_mm_deg`], [`Rpy::from_degrees`] and the config file.
//! * Orientation convention (HMCTR plan files): `R = Rz(roll)·Ry(pitch)·Rx(yaw)`, see
//!   [`Rpy`]. The tool frame's +X axis is the approach direction (= wrist-roll axis):
//!   consecutive plan moves advance along `Rz(roll)Ry(pitch)·ex`.
//! * The DH parameters are nominal (no public DH table of the Titan II exists); they
//!   live in `config/titan2.toml`.
//!
//! `fk`, `jacobian`, `ik_all`, `ik` and `resolved_rate` use fixed-size nalgebra types
//! only and do not allocate.

#![warn(missing_docs)]

mod config;
mod ik;
mod model;
mod rate;
mod rpy;

pub use config::{KinematicsConfigError, JOINT_NAMES};
pub use ik::{Branch, Elbow, IkError, IkSolution, IkSolutions, Shoulder, Wrist, IK_TOLERANCE};
pub use model::{
    pose_error, pose_from_plan_mm_deg, pose_to_plan_mm_deg, DhLink, JointLimit, Joints, Titan2,
};
pub use rate::{DlsParams, RateSolution};
pub use rpy::Rpy;
