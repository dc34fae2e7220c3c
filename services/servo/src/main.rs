//! hmctr-servo: wires the config, the arm controller link, iceoryx2 and the cycle together.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hmctr_kinematics::Titan2;
use hmctr_servo::core::ServoCore;
use hmctr_servo::cycle::Servo;
use hmctr_servo::events::Shared;
use hmctr_servo::link::{open_device, TitanLink};
use hmctr_servo::supervisor::{self, Notifier, SupervisorConfig};
use hmctr_servo::ServoConfig;

/// Small allocations on the cycle thread come from a fixed pool (see `rt_alloc`).
#[global_allocator]
static ALLOC: hmctr_runtime::rt_alloc::RtAllocator<std::alloc::System> =
    hmctr_runtime::rt_alloc::RtAllocator(std::alloc::System);

/// The Titan II servo driver: the joint loop, limits, watchdog and e-stop latch; the only
/// hard-real-time process (seed A.2, A.5, B.2.2.2).
#[derive(Parser)]
#[command(name = "hmctr-servo", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
    /// The arm controller's serial device instead of the config's `link.device`.
    #[arg(long, value_name = "PATH")]
    device: Option<PathBuf>,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = ServoConfig::load(&args.config.path("servo.toml"))?;
    cfg.link.device = args.device.unwrap_or(cfg.link.device);
    let model =
        Titan2::load(&cfg.kinematics).with_context(|| cfg.kinematics.display().to_string())?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_servo")?;
    let fd = open_device(&cfg.link.device, cfg.link.baud)
        .inspect_err(|e| tracing::warn!("arm controller link not available yet: {e} (retrying)"))
        .ok();
    let shared = Arc::new(Shared::new());
    let core = ServoCore::new(model, &cfg);
    let mut servo = Servo::new(core, TitanLink::new(fd), &ipc, shared.clone())?;

    let sup_cfg = SupervisorConfig {
        device: cfg.link.device.clone(),
        baud: cfg.link.baud,
        reconnect: Duration::from_secs_f64(cfg.link.reconnect_ms / 1000.0),
        watchdog_fallback: None,
        kernel_workers_priority: cfg.realtime.kernel_workers_priority,
    };
    let sup_shared = shared.clone();
    let supervisor = std::thread::Builder::new()
        .name("servo-supervisor".into())
        .spawn(move || supervisor::run(sup_shared, sup_cfg, Notifier::from_env()))
        .context("supervisor thread")?;

    // Real-time settings apply to this (the cycle) thread only; the supervisor keeps the
    // normal scheduler.
    for w in cfg.realtime.apply() {
        tracing::warn!("{w}");
    }
    let period_ns = (1e9 / cfg.rate_hz) as u64;
    tracing::info!(rate_hz = cfg.rate_hz, device = %cfg.link.device.display(), "servo cycling");
    let timing = servo.run_until_stopped(period_ns);

    shared.stop.store(true, Ordering::Relaxed);
    let _ = supervisor.join();
    let s = timing.summary();
    let link = servo.link.stats();
    println!(
        "SERVO_TIMING cycles={} p50_us={} p99_us={} p999_us={} max_us={} late_over_period={} worst_cycle_us={:.1}",
        s.cycles, s.p50_us, s.p99_us, s.p999_us, s.max_us, s.late_over_period,
        timing.now.worst_cycle_ns as f64 / 1000.0
    );
    tracing::info!(
        cycles = s.cycles,
        overruns = s.late_over_period,
        frames_sent = link.frames_sent,
        writes_dropped = link.writes_dropped,
        bad_frames = servo.link.bad_frames(),
        rejected_inputs = servo.core.rejected_inputs(),
        publish_failures = servo.publish_failures(),
        rt_pool_misses = hmctr_runtime::rt_alloc::rt_pool_misses(),
        "servo stopped"
    );
    Ok(())
}
