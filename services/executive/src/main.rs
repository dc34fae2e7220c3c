//! hmctr-executive: wires config, the journal, iceoryx2 and the executor loop.

use std::path::PathBuf;
use std::time::Duration;

use hmctr_executive::executor::Executor;
use hmctr_executive::service::{Service, Timeouts};
use hmctr_kinematics::Titan2;
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// Journal and plans live here.
    state_dir: PathBuf,
    /// Arm model (relative to this file).
    kinematics: PathBuf,
    rate_hz: f64,
    heartbeat_ms: f64,
    servo_timeout_ms: f64,
    master_timeout_ms: f64,
    /// Multiplies every move's duration (1 = as planned; the lab's demo shortens them).
    #[serde(default = "one")]
    time_scale: f64,
}

fn one() -> f64 {
    1.0
}

fn main() {
    hmctr_ipc::shutdown::init_logging();
    let mut config = PathBuf::from("config/executive.toml");
    let mut state_dir = None;
    let mut time_scale = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match (a.as_str(), args.next()) {
            ("--config", Some(v)) => config = v.into(),
            ("--state-dir", Some(v)) => state_dir = Some(PathBuf::from(v)),
            ("--time-scale", Some(v)) => match v.parse::<f64>() {
                Ok(t) if t.is_finite() && t > 0.0 => time_scale = Some(t),
                _ => {
                    eprintln!("--time-scale needs a positive number, got {v:?}");
                    std::process::exit(2);
                }
            },
            _ => {
                eprintln!(
                    "usage: hmctr-executive [--config FILE] [--state-dir DIR] [--time-scale X]"
                );
                std::process::exit(2);
            }
        }
    }
    if let Err(e) = run(&config, state_dir, time_scale) {
        tracing::error!("{e}");
        std::process::exit(1);
    }
}

fn run(
    path: &std::path::Path,
    state_dir: Option<PathBuf>,
    time_scale: Option<f64>,
) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut cfg: Config = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    for (name, v) in [
        ("rate_hz", cfg.rate_hz),
        ("heartbeat_ms", cfg.heartbeat_ms),
        ("servo_timeout_ms", cfg.servo_timeout_ms),
        ("master_timeout_ms", cfg.master_timeout_ms),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!(
                "{}: {name} must be a positive number, got {v}",
                path.display()
            ));
        }
    }
    if let Some(d) = state_dir {
        cfg.state_dir = d;
    }
    if let Some(t) = time_scale {
        cfg.time_scale = t;
    }
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    if cfg.kinematics.is_relative() {
        cfg.kinematics = dir.join(&cfg.kinematics);
    }
    let model =
        Titan2::load(&cfg.kinematics).map_err(|e| format!("{}: {e}", cfg.kinematics.display()))?;
    hmctr_ipc::shutdown::install().map_err(|e| format!("signal handlers: {e}"))?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_executive").map_err(|e| e.to_string())?;
    let (executor, notes) = Executor::new(model, cfg.state_dir.clone(), cfg.time_scale);
    for n in notes {
        tracing::warn!("{n}");
    }
    let ms = |v: f64| Duration::from_secs_f64(v / 1000.0);
    let mut service = Service::new(
        &ipc,
        executor,
        Timeouts {
            servo: ms(cfg.servo_timeout_ms),
            master: ms(cfg.master_timeout_ms),
            heartbeat: ms(cfg.heartbeat_ms),
        },
    )
    .map_err(|e| e.to_string())?;
    tracing::info!(state_dir = %cfg.state_dir.display(), "executive running");
    service.run(cfg.rate_hz);
    Ok(())
}
