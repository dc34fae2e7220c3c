//! The cross-process tests, one binary: each module starts real processes (simulators behind
//! ptys, services, whole labs), sends real signals and checks what survives. scripts/test.sh
//! runs them one at a time (.config/nextest.toml); `cargo nextest run -p hmctr-system-tests
//! -E 'test(/^executive::/)'` runs one module.

mod assist;
mod contract;
/// The e-stop latency trials (`servo` and `faults` run them; so does the bench
/// `hmctr-estop-latency`, tests/bin/estop_latency.rs).
mod estop_latency;
mod executive;
mod faults;
mod hmctl;
mod minimaster;
mod planner;
mod sensor_head;
mod servo;
mod units;
