//! `hmctr-servo`: the Titan II servo driver, the only hard-real-time process.
//!
//! - [`core`] decides each cycle's setpoint from the polled inputs (pure, no I/O).
//! - [`link`] exchanges frames with the arm controller over the serial device, never blocking.
//! - [`cycle`] is one whole cycle: poll every input, step the core, send, publish.
//! - [`rt`] runs cycles on absolute deadlines and sets up real-time scheduling.
//! - [`supervisor`] is the non-real-time side thread: logging, sd_notify, reconnecting.

pub mod config;
pub mod core;
pub mod cycle;
pub mod events;
pub mod link;
pub mod rt;
pub mod supervisor;
pub mod trajectory;

pub use config::ServoConfig;
