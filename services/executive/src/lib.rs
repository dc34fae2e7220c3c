//! `hmctr-executive`: the main FSM and the AUTOEXEC subchain (seed B.2.3), the plan executor
//! and its journal.

pub mod config;
pub mod executor;
pub mod fsm;
pub mod journal;
pub mod service;
