//! Simulated sensor head (seed §4.1): the PTU-46-70 and the AccuRange 4000 as one physical
//! unit. The laser rides on the pan/tilt unit, so its beam comes from the head's frame chain
//! (`hmctr_head_frames::HeadGeometry::lrf_beam`) at the unit's *true* angles, with the
//! *true* geometry of `config/sim-head.toml`: LRF pan/tilt offsets (the seed measured −2.0°
//! tilt) and a mount slightly off the nominal one. Calibration (seed 4.3) has to find them.
//!
//! * [`config`] — `config/sim-head.toml`: the two device configs, the nominal geometry and
//!   the truth.
//! * [`model`] — [`HeadModel`], pure: both device models sharing one state.
//! * [`control`] — the `--control` socket's commands (status, per-device faults, unplug).
//! * [`server`] — one process serving both pseudo-terminals ([`run`]).
//! * [`camera`] — the stereo camera riding on the unit, rendering on trigger for its socket.

pub mod camera;
pub mod config;
pub mod control;
pub mod model;
pub mod server;

pub use config::{HeadConfig, HeadConfigError};
pub use model::HeadModel;
pub use server::{run, HeadOptions};
