//! `hmctr-minimaster`: the host side of the Schilling mini-master.
//!
//! - [`link`]: poll / sample / screen over the RS-232 link (protocol in `hmctr-master-link`).
//! - [`arm`]: encoder counts → filtered joints → handle pose → operator twist.
//! - [`menu`]: the LCD screens of seed B.3.3 and what each key means on each.
//! - [`service`]: the loop that ties them to `hmctr/master/state`, e-stop and the executive.

pub mod arm;
pub mod config;
pub mod link;
pub mod menu;
pub mod service;
