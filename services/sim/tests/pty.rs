//! The simulators as real processes behind real pseudo-terminals, driven by the real drivers
//! (or raw bytes), one module per device, one test binary.

mod head_pty;
mod lrf_pty;
mod minimaster_pty;
mod ptu_pty;
mod titan_pty;
