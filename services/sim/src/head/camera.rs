//! The Bumblebee on the simulated head (seed 4.1.5): a camera process of its own kind, as a
//! real camera is a device of its own. When the host triggers it, it renders the scene from
//! the camera's *true* pose — the unit's true angles through the true geometry — and sends
//! the pair on its stream socket (protocol: `hmctr_stereo::stream`). Nothing is rendered
//! unless someone asks, so an idle lab costs no rendering.
//!
//! One thread, one client at a time (the sensor-head service); the render itself uses the
//! configured number of threads. The I/O loop of the PTU and LRF never waits for it.

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hmctr_runtime::signals;
use hmctr_scene::Scene;
use hmctr_stereo::stream::{encode_failure, PairHeader, TRIGGER};
use hmctr_stereo::{now_ns, SimCamera, SimConfig};
use nalgebra::Isometry3;
use tracing::{info, warn};

/// How often a waiting thread looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);
/// Longest a write of one pair may block on a client that does not read.
const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// Shared with the head's I/O loop: the camera's true pose now, and what the camera did.
#[derive(Debug, Default)]
pub struct CameraShared {
    pub pose: Mutex<Isometry3<f64>>,
    pub frames: AtomicU64,
    pub clients: AtomicU64,
}

/// The socket cannot be set up.
#[derive(Debug, thiserror::Error)]
#[error("camera socket {}: {error}", path.display())]
pub struct CameraError {
    pub path: PathBuf,
    pub error: std::io::Error,
}

/// Binds the camera's socket at `link` (replacing a stale one) and starts its thread.
pub fn spawn(
    link: &Path,
    scene: Scene,
    config: SimConfig,
    shared: Arc<CameraShared>,
) -> Result<std::thread::JoinHandle<()>, CameraError> {
    let fail = |error| CameraError {
        path: link.to_path_buf(),
        error,
    };
    match std::fs::remove_file(link) {
        Ok(()) => {}
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => return Err(fail(e)),
    }
    let listener = UnixListener::bind(link).map_err(fail)?;
    listener.set_nonblocking(true).map_err(fail)?;
    let path = link.to_path_buf();
    std::thread::Builder::new()
        .name("camera".into())
        .spawn(move || {
            let camera = SimCamera::new(scene, config);
            serve(&listener, camera, &shared);
            let _ = std::fs::remove_file(&path);
        })
        .map_err(fail)
}

fn serve(listener: &UnixListener, mut camera: SimCamera, shared: &CameraShared) {
    let k = camera.config().rig.intrinsics;
    let (mut left, mut right) = (vec![0u8; k.pixels()], vec![0u8; k.pixels()]);
    while !signals::stop_requested() {
        let stream = match listener.accept() {
            Ok((s, _)) => s,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(POLL);
                continue;
            }
            Err(e) => {
                warn!("camera: accept: {e}");
                std::thread::sleep(POLL);
                continue;
            }
        };
        shared.clients.fetch_add(1, Ordering::Relaxed);
        info!("camera: client connected");
        if let Err(e) = client(stream, &mut camera, shared, &mut left, &mut right) {
            info!("camera: client gone: {e}");
        }
    }
}

/// Serves one connection until it closes, errs or the process stops.
fn client(
    mut s: UnixStream,
    camera: &mut SimCamera,
    shared: &CameraShared,
    left: &mut [u8],
    right: &mut [u8],
) -> std::io::Result<()> {
    s.set_nonblocking(false)?;
    s.set_read_timeout(Some(POLL))?;
    s.set_write_timeout(Some(WRITE_TIMEOUT))?;
    let k = camera.config().rig.intrinsics;
    let mut trigger = [0u8; 4];
    let mut have = 0;
    while !signals::stop_requested() {
        match s.read(&mut trigger[have..]) {
            Ok(0) => return Ok(()),
            Ok(n) => have += n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
        if have < trigger.len() {
            continue;
        }
        have = 0;
        if trigger != TRIGGER {
            s.write_all(&encode_failure(&format!(
                "expected a trigger, got {trigger:?}"
            )))?;
            return Ok(());
        }
        let pose = *shared.pose.lock().unwrap_or_else(|e| e.into_inner());
        let stamp_ns = now_ns();
        match camera.capture(&pose, left, right) {
            Ok(info) => {
                let header = PairHeader {
                    width: k.width as u32,
                    height: k.height as u32,
                    frame: info.frame,
                    stamp_ns,
                };
                s.write_all(&header.encode())?;
                s.write_all(left)?;
                s.write_all(right)?;
                shared.frames.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => s.write_all(&encode_failure(&e.to_string()))?,
        }
    }
    Ok(())
}
