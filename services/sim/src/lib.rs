//! HMCTR hardware simulators.
//!
//! Each simulated device lives in its own module and is exposed by the
//! `hmctr-sim` binary as a subcommand. For now:
//!
//! * [`titan`] — the Schilling Titan II arm controller behind a
//!   pseudo-terminal, speaking [`hmctr_titan_link`] frames.
//!
//! * [`minimaster`] — the Schilling mini-master hand controller behind a
//!   pseudo-terminal, speaking [`hmctr_master_link`] frames, driven by an
//!   operator script, a person at a terminal, or the control socket.
//!
//! * [`ptu`] — the Directed Perception PTU-46-70 pan/tilt unit behind a
//!   pseudo-terminal, speaking its ASCII command language.
//!
//! * [`lrf`] — the Acuity AccuRange 4000 laser range finder behind a
//!   pseudo-terminal, its beam ray-cast into the mock-up scene.
//!
//! * [`head`] — the sensor head: both of the above in one process, the beam
//!   following the pan/tilt unit through the head's true frame chain.
//!
//! Shared plumbing: [`pty`] (raw pseudo-terminal with a stable symlink), [`endpoint`] (pty +
//! link + control socket + READY line, and the reply queue), [`control_socket`] (the
//! `--control` datagram socket) and [`rng`]; signals come from `hmctr_runtime`.

pub mod control_socket;
pub mod endpoint;
pub mod head;
pub mod lrf;
pub mod minimaster;
pub mod ptu;
pub mod pty;
pub mod rng;
pub mod titan;

/// What a device's serve loop returns when it stops on an error (setup, I/O, the model):
/// `Send + Sync`, so the binary's `anyhow` takes it with `?`.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;
