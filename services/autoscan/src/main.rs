//! hmctr-autoscan: reads the config, starts the scan worker, serves control requests and
//! publishes the state.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use hmctr_autoscan_service::config::AutoscanConfig;
use hmctr_autoscan_service::scan::Worker;
use hmctr_autoscan_service::service::Control;
use shared_types::{AutoscanControl, AutoscanState};

/// How often the state goes out while nothing changes.
const STATE_PERIOD: Duration = Duration::from_millis(500);

/// Stereo autoscan (seed 4.2.3): scans the site from the sensor head's pairs and finds the
/// catalogue's parts, for the operator to accept into the model.
#[derive(Parser)]
#[command(name = "hmctr-autoscan", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
    /// The library cache here instead of the config's `state_dir`.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<std::path::PathBuf>,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = AutoscanConfig::load(&args.config.path("autoscan.toml"))?;
    cfg.state_dir = args.state_dir.unwrap_or(cfg.state_dir);
    let cap = cfg.fusion.max_bytes as u64;
    let progress = Arc::new(std::sync::Mutex::new(Default::default()));
    let cancel = Arc::new(AtomicBool::new(false));
    let (jobs, queue) = std::sync::mpsc::channel();
    let worker = Worker::new(cfg.clone(), progress.clone(), cancel.clone());
    // Matching recurses (k-d trees) and holds sizeable frames: more than the default 2 MB.
    let worker = std::thread::Builder::new()
        .name("scan".into())
        .stack_size(16 << 20)
        .spawn(move || worker.run(queue))?;

    let ipc = hmctr_ipc::Ipc::open("hmctr_autoscan")?;
    let server = ipc.server::<AutoscanControl>()?;
    let mut state = ipc.publisher::<AutoscanState>()?;
    let mut control = Control::new(progress, cancel, jobs);
    let mut watchdog = hmctr_runtime::notify::Watchdog::ready("serving hmctr/autoscan/control");
    tracing::info!(
        threads = cfg.threads,
        cap_mb = cap >> 20,
        "autoscan running"
    );
    let (mut last, mut sent) = (AutoscanState::default(), Instant::now() - STATE_PERIOD);
    while !hmctr_runtime::signals::stop_requested() {
        watchdog.tick();
        server.serve(|r| control.handle(r));
        let now = control.state(cap);
        let changed = (now.stage, now.view, now.scan_id) != (last.stage, last.view, last.scan_id);
        if changed || sent.elapsed() >= STATE_PERIOD {
            let _ = state.publish(now);
            (last, sent) = (now, Instant::now());
        }
        state.deliver_history();
        if worker.is_finished() {
            anyhow::bail!("the scan worker stopped");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    tracing::info!("autoscan stopping");
    drop(control);
    match worker.join() {
        Ok(r) => r,
        Err(_) => anyhow::bail!("the scan worker panicked"),
    }
}
