//! Simulated Schilling mini-master: the operator's hand controller behind a
//! pseudo-terminal, speaking [`hmctr_master_link`].
//!
//! `hmctr-sim minimaster --config config/sim-minimaster.toml --link PATH
//! [--control PATH] [--script FILE | --interactive]`
//!
//! It answers every Poll with a Sample of its current state (encoder counts
//! with noise, held function keys, freeze button, gripper bands) and shows
//! Screen lines on an 8 × 40 LCD. Who moves the handle:
//!
//! * `--script FILE` — an operator script ([`script`] documents the format;
//!   examples in `config/operator/`);
//! * `--interactive` — a person at the terminal ([`interactive`] lists the
//!   keys);
//! * neither — only the control socket ([`control`] lists the commands),
//!   which also works alongside the other two.
//!
//! Stdout carries exactly one line, `MINIMASTER_SIM_READY <slave path>`,
//! once the pty, the link and the control socket exist; logs go to stderr.
//!
//! Modules:
//! * [`config`] — `config/sim-minimaster.toml`;
//! * [`model`] — [`MasterModel`], the pure state and its samples;
//! * [`script`] — operator script parser and [`Player`];
//! * [`control`] — control-socket command language;
//! * [`interactive`] — terminal mode;
//! * [`server`] — the pty loop ([`run`]).
//!
//! # Operator script format
//!
//! One command per line, `#` comments, `T` = seconds from start, angles in
//! degrees (base to wrist):
//!
//! ```text
//! T joints J1 J2 J3 J4 J5 J6          set at once
//! T move DURATION J1 J2 J3 J4 J5 J6   linear in joint space over DURATION s
//! T key K [HOLD_S]                    function key K (0..11), default 0.2 s
//! T freeze on|off
//! T squeeze open|close|none
//! T wait-screen "TEXT" [TIMEOUT_S]    pause the script clock until an LCD
//!                                     line contains TEXT (default 10 s;
//!                                     on timeout log an error, go on)
//! T end                               stop playing, keep answering polls
//! ```
//!
//! See [`script`] for the details (clock, ranges, errors).

pub mod config;
pub mod control;
pub mod interactive;
pub mod model;
pub mod script;
pub mod server;

pub use config::{ConfigError, MasterJointConfig, MiniMasterConfig};
pub use model::{Lcd, MasterModel, Squeeze};
pub use script::{Player, Script, ScriptError};
pub use server::{run, Counters, MiniMasterOptions, Operator};
