//! `hmctr-sim`: hardware simulators, one subcommand per device.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use hmctr_sim::titan::{self, TitanConfig, TitanOptions};

#[derive(Parser)]
#[command(name = "hmctr-sim", about = "HMCTR hardware simulators")]
struct Cli {
    #[command(subcommand)]
    device: Device,
}

#[derive(Subcommand)]
enum Device {
    /// Schilling Titan II arm controller behind a pseudo-terminal.
    Titan(TitanArgs),
}

#[derive(Args)]
struct TitanArgs {
    /// Simulated plant config (e.g. config/sim-titan.toml).
    #[arg(long)]
    config: PathBuf,
    /// Symlink to create to the pty slave (the host opens this path).
    #[arg(long)]
    link: PathBuf,
    /// Unix datagram socket for fault injection (drop/garbage/stall/corrupt/status).
    #[arg(long)]
    control: Option<PathBuf>,
}

fn main() -> ExitCode {
    // Logs go to stderr: stdout carries only the READY line.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();

    let cli = Cli::parse();
    let result = match cli.device {
        Device::Titan(args) => TitanConfig::load(&args.config)
            .map_err(Into::into)
            .and_then(|config| {
                titan::run(&TitanOptions {
                    config,
                    link: args.link,
                    control: args.control,
                })
            }),
    };
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hmctr-sim: {e}");
            ExitCode::FAILURE
        }
    }
}
