//! hmctr-sensor-head: reads the config, opens iceoryx2, runs the device loop (state,
//! control requests) and the stereo thread.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hmctr_scene::Scene;
use hmctr_sensor_head::calibration::Targets;
use hmctr_sensor_head::camera::{self, CameraInput};
use hmctr_sensor_head::config::{ServiceConfig, StereoBackend};
use hmctr_sensor_head::service::Service;
use hmctr_sensor_head::Head;
use shared_types::{PartList, SensorHeadControl, SensorHeadState};

/// Loop pause: LRF samples come every 20 ms, requests are answered within a few ms.
const LOOP: Duration = Duration::from_millis(2);

/// The sensor head: pan/tilt unit and laser range finder, stereo capture, calibration, the
/// manual modeler and the master part list (seed 4.1, 4.2.2, 4.3).
#[derive(Parser)]
#[command(name = "hmctr-sensor-head", version)]
struct Args {
    #[command(flatten)]
    config: hmctr_runtime::ConfigArg,
    /// Calibration and model files here instead of the config's `state_dir`.
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// The PTU's serial device instead of the config's `ptu.device`.
    #[arg(long, value_name = "PATH")]
    ptu_device: Option<PathBuf>,
    /// The LRF's serial device instead of the config's `lrf.device`.
    #[arg(long, value_name = "PATH")]
    lrf_device: Option<PathBuf>,
    /// The stereo camera's socket instead of the config's `stereo.device` (source "stream").
    #[arg(long, value_name = "PATH")]
    camera_device: Option<PathBuf>,
}

fn main() -> ExitCode {
    hmctr_runtime::main(|_| "info", run)
}

fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = ServiceConfig::load(&args.config.path("sensor-head-service.toml"))?;
    cfg.state_dir = args.state_dir.unwrap_or(cfg.state_dir);
    cfg.ptu.device = args.ptu_device.unwrap_or(cfg.ptu.device);
    cfg.lrf.device = args.lrf_device.unwrap_or(cfg.lrf.device);
    if let (Some(path), StereoBackend::Stream { device, .. }) =
        (args.camera_device, &mut cfg.stereo)
    {
        *device = path;
    }
    std::fs::create_dir_all(&cfg.state_dir)
        .with_context(|| format!("state_dir {}", cfg.state_dir.display()))?;
    let start = cfg.start_geometry()?;
    let geometry = start.current();
    let scene = Scene::load(&cfg.scene)?;
    let targets = Targets::from_scene(scene, &cfg.calibration);
    if let Err(e) = &targets {
        tracing::warn!("calibration will be refused: {e}");
    }

    let ipc = hmctr_ipc::Ipc::open("hmctr_sensor_head")?;
    let mut state_pub = ipc.publisher::<SensorHeadState>()?;
    let server = ipc.server::<SensorHeadControl>()?;
    // The autoscan's temporary part list, for Accept (latched: the current one at once).
    let mut temporary = ipc.subscriber::<PartList>()?;
    let camera_input = Arc::new(Mutex::new(CameraInput {
        pan: 0.0,
        tilt: 0.0,
        ptu_healthy: false,
        geometry: geometry.clone(),
    }));
    let source = camera::open_source(&cfg.stereo)?;
    let camera =
        camera::spawn(source, camera_input.clone(), cfg.capture).context("stereo thread")?;

    let mut head = Head::new(cfg.ptu.clone(), cfg.lrf.clone(), geometry)?;
    let input = camera_input.clone();
    // Fed from the observer, which every wait keeps calling (at least every 100 ms), so a
    // minute-long calibration does not look like a hung loop.
    let mut watchdog = hmctr_runtime::notify::Watchdog::ready("serving hmctr/sensor_head/control");
    head.set_observer(Box::new(move |s| {
        watchdog.tick();
        if let Ok(mut c) = input.lock() {
            (c.pan, c.tilt, c.ptu_healthy) = (s.pan, s.tilt, s.ptu_healthy);
        }
        if state_pub.publish(s.to_sample()).is_err() {
            tracing::debug!("state not published");
        }
    }));
    let cal_file = cfg.calibration_file();
    let mut service = Service::new(
        head,
        start.nominal,
        start.calibration,
        cal_file,
        cfg.state_dir.clone(),
        targets,
    );
    service.set_geometry_sink(Box::new(move |g| {
        if let Ok(mut c) = camera_input.lock() {
            c.geometry = g.clone();
        }
    }));
    tracing::info!(
        ptu = %cfg.ptu.device.display(),
        lrf = %cfg.lrf.device.display(),
        state_dir = %cfg.state_dir.display(),
        "sensor head running"
    );
    while !hmctr_runtime::signals::stop_requested() {
        service.head.tick();
        temporary.drain(|list| service.set_temporary_parts(*list));
        server.serve(|r| service.handle(r));
        std::thread::sleep(LOOP);
    }
    tracing::info!("sensor head stopping");
    let _ = camera.join();
    Ok(())
}
