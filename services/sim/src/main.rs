//! `hmctr-sim`: hardware simulators, one subcommand per device.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use hmctr_sim::head::{self, HeadConfig, HeadOptions};
use hmctr_sim::lrf::{self, LrfConfig, LrfOptions};
use hmctr_sim::minimaster::{self, MiniMasterConfig, MiniMasterOptions, Operator, Script};
use hmctr_sim::ptu::{self, PtuConfig, PtuOptions};
use hmctr_sim::titan::{self, TitanConfig, TitanOptions};

#[derive(Parser)]
#[command(name = "hmctr-sim", version, about = "HMCTR hardware simulators")]
struct Cli {
    #[command(subcommand)]
    device: Device,
}

#[derive(Subcommand)]
enum Device {
    /// Schilling Titan II arm controller behind a pseudo-terminal.
    Titan(TitanArgs),
    /// Schilling mini-master hand controller behind a pseudo-terminal.
    Minimaster(MiniMasterArgs),
    /// Directed Perception PTU-46-70 pan/tilt unit behind a pseudo-terminal.
    Ptu(PtuArgs),
    /// Acuity AccuRange 4000 laser range finder behind a pseudo-terminal.
    Lrf(LrfArgs),
    /// The sensor head: PTU and LRF in one process, the beam riding on the pan/tilt unit.
    Head(HeadArgs),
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

#[derive(Args)]
struct PtuArgs {
    /// Simulated unit config (e.g. config/sim-ptu.toml).
    #[arg(long)]
    config: PathBuf,
    /// Symlink to create to the pty slave (the host opens this path).
    #[arg(long)]
    link: PathBuf,
    /// Unix datagram socket for fault injection (garbage/stall/status).
    #[arg(long)]
    control: Option<PathBuf>,
}

#[derive(Args)]
struct LrfArgs {
    /// Simulated sensor config (e.g. config/sim-lrf.toml).
    #[arg(long)]
    config: PathBuf,
    /// Symlink to create to the pty slave (the host opens this path).
    #[arg(long)]
    link: PathBuf,
    /// Unix datagram socket: faults (garbage/stall), status, aim.
    #[arg(long)]
    control: Option<PathBuf>,
}

#[derive(Args)]
struct HeadArgs {
    /// Simulated head config (e.g. config/sim-head.toml).
    #[arg(long)]
    config: PathBuf,
    /// Symlink to create to the PTU's pty slave.
    #[arg(long)]
    ptu_link: PathBuf,
    /// Symlink to create to the LRF's pty slave.
    #[arg(long)]
    lrf_link: PathBuf,
    /// Unix datagram socket: status (true pan/tilt and spot), faults, unplug/plug.
    #[arg(long)]
    control: Option<PathBuf>,
    /// Stream socket of the stereo camera on the head, rendering on trigger.
    #[arg(long)]
    camera_link: Option<PathBuf>,
}

#[derive(Args)]
struct MiniMasterArgs {
    /// Master config (e.g. config/sim-minimaster.toml).
    #[arg(long)]
    config: PathBuf,
    /// Symlink to create to the pty slave (the host opens this path).
    #[arg(long)]
    link: PathBuf,
    /// Unix datagram socket: faults (garbage/truncate/stall), status, screen,
    /// and driving the master (key/joints/freeze/squeeze).
    #[arg(long)]
    control: Option<PathBuf>,
    /// Operator script to play (format: config/operator/demo.txt).
    #[arg(long, conflicts_with = "interactive")]
    script: Option<PathBuf>,
    /// Drive the master from this terminal (keys shown on screen).
    #[arg(long)]
    interactive: bool,
}

fn main() -> ExitCode {
    // An interactive screen would be torn up by info logs; stdout carries only the READY line.
    let default_log = |cli: &Cli| match &cli.device {
        Device::Minimaster(a) if a.interactive => "warn",
        _ => "info",
    };
    hmctr_runtime::main(default_log, run)
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.device {
        Device::Titan(args) => {
            titan::run(&TitanOptions {
                config: TitanConfig::load(&args.config)?,
                link: args.link,
                control: args.control,
            })
            .map_err(anyhow::Error::from_boxed)?;
        }
        Device::Minimaster(args) => run_minimaster(args)?,
        Device::Lrf(args) => run_lrf(args)?,
        Device::Head(args) => run_head(args)?,
        Device::Ptu(args) => {
            ptu::run(&PtuOptions {
                config: PtuConfig::load(&args.config)?,
                link: args.link,
                control: args.control,
            })
            .map_err(anyhow::Error::from_boxed)?;
        }
    }
    Ok(())
}

fn run_minimaster(args: MiniMasterArgs) -> anyhow::Result<()> {
    let config = MiniMasterConfig::load(&args.config)?;
    // A bad script is refused before anything is created.
    let operator = match (&args.script, args.interactive) {
        (Some(path), _) => Operator::Script(Script::load(path, &config.ranges_deg())?),
        (None, true) => Operator::Interactive,
        (None, false) => Operator::None,
    };
    minimaster::run(&MiniMasterOptions {
        config,
        link: args.link,
        control: args.control,
        operator,
    })
    .map_err(anyhow::Error::from_boxed)?;
    Ok(())
}

fn run_lrf(args: LrfArgs) -> anyhow::Result<()> {
    let config = LrfConfig::load(&args.config)?;
    let scene = config.load_scene()?;
    lrf::run(&LrfOptions {
        config,
        scene,
        link: args.link,
        control: args.control,
    })
    .map_err(anyhow::Error::from_boxed)?;
    Ok(())
}

fn run_head(args: HeadArgs) -> anyhow::Result<()> {
    let config = HeadConfig::load(&args.config)?;
    let scene = config.load_scene()?;
    head::run(&HeadOptions {
        config,
        scene,
        ptu_link: args.ptu_link,
        lrf_link: args.lrf_link,
        control: args.control,
        camera_link: args.camera_link,
    })
    .map_err(anyhow::Error::from_boxed)?;
    Ok(())
}
