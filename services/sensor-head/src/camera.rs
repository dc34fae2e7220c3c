//! The stereo stream (seed 4.1.5): a thread that captures a pair at the configured rate
//! straight into a loaned `hmctr/sensor_head/stereo` sample, with the pan/tilt at exposure
//! and the camera pose from the (calibrated) geometry.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hmctr_head_frames::HeadGeometry;
use hmctr_ipc::PublishError;
use hmctr_scene::Scene;
use hmctr_stereo::{CaptureError, FileSource, Playback, SimCamera, SimConfig, StereoSource};
use shared_types::{StereoFrame, STEREO_HEIGHT, STEREO_WIDTH};

use crate::config::StereoBackend;

/// What the capture needs from the rest of the service, updated as it changes.
#[derive(Debug, Clone)]
pub struct CameraInput {
    pub pan: f64,
    pub tilt: f64,
    /// Whether `pan`/`tilt` are current (the PTU answers).
    pub ptu_healthy: bool,
    pub geometry: HeadGeometry,
}

/// Shared between the device loop (writer) and the camera thread (reader).
pub type SharedInput = Arc<Mutex<CameraInput>>;

/// The configured directory of PGM pairs cannot be played back.
// The capture error is in the message, not a `source`: `{:#}` would print it twice.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("stereo files: {0}")]
pub struct SourceError(pub CaptureError);

/// The stereo source the config names: the scene rendered, or PGM pairs played back.
pub fn open_source(
    backend: &StereoBackend,
    scene: Scene,
) -> Result<Box<dyn StereoSource + Send>, SourceError> {
    Ok(match backend {
        StereoBackend::Sim { threads } => Box::new(SimCamera::new(
            scene,
            SimConfig {
                threads: *threads,
                ..SimConfig::default()
            },
        )),
        StereoBackend::Files(dir) => Box::new(
            FileSource::open(dir, Playback::Loop, STEREO_WIDTH, STEREO_HEIGHT)
                .map_err(SourceError)?,
        ),
    })
}

/// Starts the stream's thread: its own iceoryx2 node publishing `hmctr/sensor_head/stereo`
/// from `source` every `interval` until the process is asked to stop.
pub fn spawn(
    source: Box<dyn StereoSource + Send>,
    input: SharedInput,
    interval: Duration,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("stereo".into())
        .spawn(move || {
            // The node lives as long as the thread's publisher.
            let ipc = match hmctr_ipc::Ipc::open("hmctr_sensor_head_stereo") {
                Ok(ipc) => ipc,
                Err(e) => return tracing::error!("stereo: {e}"),
            };
            let mut publisher = match ipc.publisher::<StereoFrame>() {
                Ok(p) => p,
                Err(e) => return tracing::error!("stereo: {e}"),
            };
            run(
                source,
                input,
                interval,
                |fill| publisher.publish_in_place(|f| fill(f)),
                hmctr_runtime::signals::stop_requested,
            );
        })
}

/// Captures and publishes pairs every `interval` until `stop()` says so. A pair whose pan/tilt
/// is not known (PTU not answering) or whose capture failed goes out with NaN pan and tilt:
/// a loaned sample cannot be taken back. A file source that ended stops the stream.
pub fn run(
    mut source: Box<dyn StereoSource>,
    input: SharedInput,
    interval: Duration,
    mut publish: impl FnMut(&mut dyn FnMut(&mut StereoFrame)) -> Result<u64, PublishError>,
    stop: impl Fn() -> bool,
) {
    let mut next = Instant::now();
    let mut frames = 0u64;
    let mut last_error: Option<String> = None;
    while !stop() {
        let now = Instant::now();
        if now < next {
            std::thread::sleep((next - now).min(Duration::from_millis(50)));
            continue;
        }
        // A slow render drops frames rather than bunching them.
        next = (next + interval).max(now);
        let CameraInput {
            pan,
            tilt,
            ptu_healthy,
            geometry,
        } = input.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let pose = geometry.camera_pose(pan, tilt);
        let mut failure: Option<CaptureError> = None;
        let sent = publish(&mut |frame: &mut StereoFrame| {
            let known = ptu_healthy;
            frame.pan = if known { pan } else { f64::NAN };
            frame.tilt = if known { tilt } else { f64::NAN };
            if let Err(e) = source.capture(&pose, &mut frame.left, &mut frame.right) {
                frame.pan = f64::NAN;
                frame.tilt = f64::NAN;
                failure = Some(e);
            }
        });
        match (sent, failure) {
            (_, Some(e)) => {
                let text = e.to_string();
                if last_error.as_deref() != Some(text.as_str()) {
                    tracing::error!("stereo capture: {text}");
                    last_error = Some(text);
                }
                if matches!(e, CaptureError::Ended { .. }) {
                    tracing::warn!("stereo stream stopped after {frames} pairs");
                    return;
                }
            }
            (Err(e), None) => tracing::warn!("stereo pair not published: {e:?}"),
            (Ok(_), None) => {
                frames += 1;
                last_error = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmctr_stereo::{write_pair, FileSource, Playback};
    use shared_types::{PlacementDefault, STEREO_HEIGHT, STEREO_WIDTH};

    fn geometry() -> HeadGeometry {
        HeadGeometry::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/sensor-head.toml"
        ))
        .unwrap()
    }

    /// The file backend through the stream: each pair lands in the sample as it is on disk,
    /// with the pan/tilt given; unknown pan/tilt goes out as NaN; a played-out source stops
    /// the stream.
    #[test]
    fn file_pairs_stream_with_their_pan_tilt_and_stop_at_the_end() {
        let dir = std::env::temp_dir().join(format!("hmctr-camera-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let n = STEREO_WIDTH * STEREO_HEIGHT;
        for k in 0..2u8 {
            let left: Vec<u8> = (0..n).map(|i| (i as u8).wrapping_add(k)).collect();
            let right: Vec<u8> = (0..n).map(|i| (i as u8).wrapping_mul(3) ^ k).collect();
            write_pair(
                &dir,
                u64::from(k),
                STEREO_WIDTH,
                STEREO_HEIGHT,
                &left,
                &right,
            )
            .unwrap();
        }
        let source = FileSource::open(&dir, Playback::Once, STEREO_WIDTH, STEREO_HEIGHT).unwrap();
        let input = Arc::new(Mutex::new(CameraInput {
            pan: 0.25,
            tilt: -0.5,
            ptu_healthy: true,
            geometry: geometry(),
        }));
        let mut sent: Vec<(f64, f64, u8, u8)> = Vec::new();
        let mut frame: Box<StereoFrame> = {
            // 600 KiB: built in place on the heap, as a loaned sample would be.
            let mut b = Box::<StereoFrame>::new_uninit();
            // SAFETY: placement_default initialises every byte of the allocation.
            unsafe {
                StereoFrame::placement_default(b.as_mut_ptr());
                b.assume_init()
            }
        };
        let flip = input.clone();
        let t0 = Instant::now();
        run(
            Box::new(source),
            input,
            Duration::from_millis(10),
            |fill| {
                fill(&mut frame);
                sent.push((frame.pan, frame.tilt, frame.left[1], frame.right[1]));
                // The PTU stops answering after the first pair.
                flip.lock().unwrap().ptu_healthy = false;
                Ok(sent.len() as u64)
            },
            || t0.elapsed() > Duration::from_secs(10),
        );
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the ended source did not stop it"
        );
        // Two pairs, then the Ended capture (NaN, sent because a loan cannot be undone).
        assert_eq!(sent.len(), 3, "{sent:?}");
        assert_eq!(
            (sent[0].0, sent[0].1, sent[0].2, sent[0].3),
            (0.25, -0.5, 1, 3)
        );
        assert!(sent[1].0.is_nan() && sent[1].1.is_nan(), "{:?}", sent[1]);
        assert_eq!((sent[1].2, sent[1].3), (2, 2));
        assert!(sent[2].0.is_nan());
    }
}
