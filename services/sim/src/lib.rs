//! HMCTR hardware simulators.
//!
//! Each simulated device lives in its own module and is exposed by the
//! `hmctr-sim` binary as a subcommand. For now:
//!
//! * [`titan`] — the Schilling Titan II arm controller behind a
//!   pseudo-terminal, speaking [`hmctr_titan_link`] frames.
//!
//! Shared plumbing: [`pty`] (raw pseudo-terminal with a stable symlink) and
//! [`signals`] (SIGTERM/SIGINT → clean exit flag).

pub mod pty;
pub mod signals;
pub mod titan;
