//! hmctr-autoscan (seed 4.2.3): the stereo autoscan process. The control side answers
//! `hmctr/autoscan/control` and publishes `hmctr/autoscan/state`; a worker thread runs the
//! scans (`hmctr-autoscan`'s pipeline) and publishes the temporary part list,
//! `hmctr/autoscan/parts`. Heavy and allowed to crash: nothing real-time waits for it.

pub mod config;
pub mod scan;
pub mod service;
