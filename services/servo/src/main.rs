//! hmctr-servo: wires config, the arm controller link, iceoryx2 and the cycle together.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use hmctr_kinematics::Titan2;
use hmctr_servo::core::ServoCore;
use hmctr_servo::cycle::Servo;
use hmctr_servo::events::Shared;
use hmctr_servo::link::{open_device, TitanLink};
use hmctr_servo::supervisor::{self, Notifier, SupervisorConfig};
use hmctr_servo::{rt, ServoConfig};

/// Small allocations on the cycle thread come from a fixed pool (see `rt_alloc`).
#[global_allocator]
static ALLOC: hmctr_servo::rt_alloc::RtAllocator<std::alloc::System> =
    hmctr_servo::rt_alloc::RtAllocator(std::alloc::System);

fn usage() -> ! {
    eprintln!("usage: hmctr-servo [--config FILE] [--device PATH]");
    std::process::exit(2);
}

fn main() {
    hmctr_ipc::shutdown::init_logging();

    let mut config = PathBuf::from("config/servo.toml");
    let mut device = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--config" => config = args.next().map(PathBuf::from).unwrap_or_else(|| usage()),
            "--device" => device = Some(args.next().map(PathBuf::from).unwrap_or_else(|| usage())),
            _ => usage(),
        }
    }
    if let Err(e) = run(&config, device) {
        tracing::error!("{e}");
        std::process::exit(1);
    }
}

fn run(config: &std::path::Path, device: Option<PathBuf>) -> Result<(), String> {
    let mut cfg = ServoConfig::load(config).map_err(|e| e.to_string())?;
    if let Some(d) = device {
        cfg.link.device = d;
    }
    let model =
        Titan2::load(&cfg.kinematics).map_err(|e| format!("{}: {e}", cfg.kinematics.display()))?;
    hmctr_ipc::shutdown::install().map_err(|e| format!("signal handlers: {e}"))?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_servo").map_err(|e| e.to_string())?;

    let fd = match open_device(&cfg.link.device, cfg.link.baud) {
        Ok(fd) => Some(fd),
        Err(e) => {
            tracing::warn!("arm controller link not available yet: {e} (retrying)");
            None
        }
    };
    let shared = Arc::new(Shared::new());
    let mut servo = Servo::new(
        ServoCore::new(model, &cfg),
        TitanLink::new(fd),
        &ipc,
        shared.clone(),
    )
    .map_err(|e| e.to_string())?;

    let sup_cfg = SupervisorConfig {
        device: cfg.link.device.clone(),
        baud: cfg.link.baud,
        reconnect: Duration::from_secs_f64(cfg.link.reconnect_ms / 1000.0),
        watchdog_fallback: None,
    };
    let sup_shared = shared.clone();
    let supervisor = std::thread::Builder::new()
        .name("servo-supervisor".into())
        .spawn(move || supervisor::run(sup_shared, sup_cfg, Notifier::from_env()))
        .map_err(|e| format!("supervisor thread: {e}"))?;

    // Real-time settings apply to this (the cycle) thread only; the supervisor keeps the
    // normal scheduler.
    for w in rt::setup(&cfg.realtime) {
        tracing::warn!("{w}");
    }
    hmctr_servo::rt_alloc::enter_rt_thread();
    let period_ns = (1e9 / cfg.rate_hz) as u64;
    tracing::info!(rate_hz = cfg.rate_hz, device = %cfg.link.device.display(), "servo cycling");
    let timing = servo.run_until_stopped(period_ns);

    shared
        .stop
        .store(true, std::sync::atomic::Ordering::Relaxed);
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
        rt_pool_misses = hmctr_servo::rt_alloc::rt_pool_misses(),
        "servo stopped"
    );
    Ok(())
}
