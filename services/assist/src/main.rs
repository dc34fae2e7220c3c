//! hmctr-assist: wires the config, iceoryx2 and the assist service loop.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use hmctr_assist_service::{AssistService, ServiceConfig};
use hmctr_kinematics::Titan2;

/// Per-sample allocations (iceoryx2's per-loan `Rc`) come from a fixed pool on the service
/// thread, not the system allocator (see `hmctr_runtime::rt_alloc`).
#[global_allocator]
static ALLOC: hmctr_runtime::rt_alloc::RtAllocator<std::alloc::System> =
    hmctr_runtime::rt_alloc::RtAllocator(std::alloc::System);

/// The assist chain (force → planar/linear → velocity, seed 2.4) on every operator twist.
#[derive(Parser)]
#[command(name = "hmctr-assist", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let cfg = ServiceConfig::load(&args.config.path("assist.toml"))?;
    let arm =
        Titan2::load(&cfg.kinematics).with_context(|| cfg.kinematics.display().to_string())?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_assist")?;
    let mut service = AssistService::new(&ipc, arm, &cfg)?;
    tracing::info!(arm = %cfg.kinematics.display(), "assist service running");
    hmctr_runtime::rt_alloc::enter_rt_thread();
    service.run();
    hmctr_runtime::rt_alloc::leave_rt_thread();
    tracing::info!(
        published = service.published,
        withheld = service.withheld,
        "assist service stopped"
    );
    Ok(())
}
