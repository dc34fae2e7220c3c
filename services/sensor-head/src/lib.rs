//! `hmctr-sensor-head` (seed 4.1, 4.2.2, 4.2.4, 4.3): the PTU-46-70 and AccuRange 4000
//! drivers, stereo capture, the head's frames and calibration, the manual modeler and the
//! master part list, behind `hmctr/sensor_head/state`, `hmctr/sensor_head/stereo` and
//! `hmctr/sensor_head/control`.
//!
//! * [`config`] — the service's config file.
//! * [`head`] — [`Head`]: both drivers, the calibrated geometry, health, pointing and fresh
//!   readings, never blocking for long; [`Pointing`], what the procedures need of a head.
//! * [`procedure`] — averaged ranges and finding an edge by the step in the readings.
//! * [`calibration`] — the calibration procedure (seed 4.3) against the grid panel and the
//!   room, and why it is built that way.
//! * [`accuracy`] — the seed's accuracy test (Table 4.3) as a pipe layout and its run.
//! * [`service`] — the control requests: point, aim, range, mark/model, parts, save/load,
//!   calibrate.
//! * [`camera`] — the stereo stream thread.
//!
//! `main.rs` reads the config, opens iceoryx2 and runs the loop: [`Head::tick`], serve the
//! control requests, repeat; the camera runs in its own thread.

pub mod accuracy;
pub mod calibration;
pub mod camera;
pub mod config;
pub mod head;
pub mod procedure;
pub mod service;

pub use head::{Head, HeadError, HeadState, Pointing, Reading};
