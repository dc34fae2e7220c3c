//! hmctr-executive: wires the config, the journal, iceoryx2 and the executor loop.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use hmctr_executive::config::ExecutiveConfig;
use hmctr_executive::executor::Executor;
use hmctr_executive::service::Service;
use hmctr_kinematics::Titan2;

/// The main FSM, the AUTOEXEC subchain and the task plan executor (seed B.2.3, B.4).
#[derive(Parser)]
#[command(name = "hmctr-executive", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
    /// Journal and plans here instead of the config's `state_dir`.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// Multiplies every move's duration instead of the config's `time_scale`.
    #[arg(long, value_name = "X")]
    time_scale: Option<f64>,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let path = args.config.path("executive.toml");
    let mut cfg = ExecutiveConfig::load(&path)?;
    cfg.state_dir = args.state_dir.unwrap_or(cfg.state_dir);
    cfg.time_scale = args.time_scale.unwrap_or(cfg.time_scale);
    cfg.check()
        .map_err(|e| anyhow::anyhow!("with the command line's settings: {e}"))?;
    let model = Titan2::load(&cfg.kinematics)
        .map_err(|e| anyhow::anyhow!("{}: {e}", cfg.kinematics.display()))?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_executive")?;
    let (executor, notes) = Executor::new(model, cfg.state_dir.clone(), cfg.time_scale);
    for n in notes {
        tracing::warn!("{n}");
    }
    let mut service = Service::new(&ipc, executor, cfg.timeouts())?;
    tracing::info!(state_dir = %cfg.state_dir.display(), "executive running");
    service.run(cfg.rate_hz);
    Ok(())
}
