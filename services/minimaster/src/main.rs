//! hmctr-minimaster: wires the config, the master link, iceoryx2 and the reader loop.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hmctr_kinematics::Titan2;
use hmctr_minimaster::arm::MasterArm;
use hmctr_minimaster::config::MinimasterConfig;
use hmctr_minimaster::link::MasterLink;
use hmctr_minimaster::service::{
    spawn_census, spawn_requester, Reader, ReaderConfig, CENSUS_PERIOD,
};

/// The mini-master reader: polls the master arm, publishes the operator's twist, runs the
/// LCD menus and turns keys into stimuli (seed A.4, B.3.3).
#[derive(Parser)]
#[command(name = "hmctr-minimaster", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
    /// The master's serial device instead of the config's `link.device`.
    #[arg(long, value_name = "PATH")]
    device: Option<PathBuf>,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = MinimasterConfig::load(&args.config.path("minimaster.toml"))?;
    cfg.link.device = args.device.unwrap_or(cfg.link.device);
    let load = |p: &PathBuf| Titan2::load(p).with_context(|| p.display().to_string());
    let (master, slave) = (load(&cfg.master_model)?, load(&cfg.slave_model)?);
    let ipc = hmctr_ipc::Ipc::open("hmctr_minimaster")?;
    let arm = MasterArm::new(
        master,
        cfg.encoders(),
        cfg.joint_filter(),
        cfg.workspace_scale,
        slave.mount.rotation,
    )
    .with_min_dt(1.0 / cfg.rate_hz)
    .with_twist_limit(cfg.twist_limit);
    let ms = |v: f64| Duration::from_secs_f64(v / 1000.0);
    let link = MasterLink::new(
        cfg.link.device.clone(),
        cfg.link.baud,
        ms(cfg.link.reply_timeout_ms),
        ms(cfg.link.reconnect_ms),
    );
    let (asks, answers, requester) =
        spawn_requester(ipc.instance().to_string(), ms(cfg.request_timeout_ms));
    let censuses = spawn_census(ipc.instance().to_string(), CENSUS_PERIOD);
    let reader_cfg = ReaderConfig {
        link_timeout: ms(cfg.link.timeout_ms),
        executive_timeout: ms(cfg.executive_timeout_ms),
        gripper_rate: cfg.gripper_rate,
    };
    let mut reader = Reader::new(&ipc, link, arm, reader_cfg, (asks, answers), censuses)?;
    tracing::info!(rate_hz = cfg.rate_hz, device = %cfg.link.device.display(), "mini-master reader running");
    reader.run(cfg.rate_hz);
    tracing::info!(
        bad_frames = reader.link.bad_frames(),
        "mini-master reader stopped"
    );
    // The reader holds the request thread's sender: without it the thread ends, and its node
    // with it.
    drop(reader);
    let _ = requester.join();
    Ok(())
}
