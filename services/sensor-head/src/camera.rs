//! The stereo stream (seed 4.1.5): a thread that takes a pair straight into a loaned
//! `hmctr/sensor_head/stereo` sample, with the pan/tilt and camera pose at exposure — at the configured rate
//! while anyone subscribes, at the idle rate (by default none) while nobody does.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hmctr_head_frames::HeadGeometry;
use hmctr_ipc::{PublishError, TopicPublisher};
use hmctr_stereo::{CaptureError, FileSource, Playback, StereoSource, StreamCamera};
use shared_types::{StereoFrame, STEREO_HEIGHT, STEREO_WIDTH};

use crate::config::{CaptureRate, StereoBackend};

/// How often a stream with nobody to send to looks again.
const IDLE_POLL: Duration = Duration::from_millis(50);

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

/// The stereo source the config names: a camera process's socket, or PGM pairs played back.
pub fn open_source(backend: &StereoBackend) -> Result<Box<dyn StereoSource + Send>, SourceError> {
    Ok(match backend {
        StereoBackend::Stream { device, timeout } => Box::new(StreamCamera::new(
            device,
            STEREO_WIDTH,
            STEREO_HEIGHT,
            *timeout,
        )),
        StereoBackend::Files(dir) => Box::new(
            FileSource::open(dir, Playback::Loop, STEREO_WIDTH, STEREO_HEIGHT)
                .map_err(SourceError)?,
        ),
    })
}

/// Where pairs go: the topic, or a test's buffer.
pub trait PairSink {
    /// How many subscribers want pairs now.
    fn listeners(&self) -> usize;
    /// Fills and sends one pair.
    fn publish(&mut self, fill: &mut dyn FnMut(&mut StereoFrame)) -> Result<u64, PublishError>;
}

impl PairSink for TopicPublisher<StereoFrame> {
    fn listeners(&self) -> usize {
        self.subscribers()
    }
    fn publish(&mut self, fill: &mut dyn FnMut(&mut StereoFrame)) -> Result<u64, PublishError> {
        self.publish_in_place(|f| fill(f))
    }
}

/// Starts the stream's thread: its own iceoryx2 node publishing `hmctr/sensor_head/stereo`
/// from `source` at `rate` until the process is asked to stop.
pub fn spawn(
    source: Box<dyn StereoSource + Send>,
    input: SharedInput,
    rate: CaptureRate,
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
                rate,
                &mut publisher,
                hmctr_runtime::signals::stop_requested,
            );
        })
}

/// Takes and publishes pairs at `rate` until `stop()` says so. A pair whose pan/tilt is not
/// known (PTU not answering) or whose capture failed goes out with NaN pan and tilt: a
/// loaned sample cannot be taken back. A file source that ended stops the stream.
pub fn run(
    mut source: Box<dyn StereoSource>,
    input: SharedInput,
    rate: CaptureRate,
    sink: &mut dyn PairSink,
    stop: impl Fn() -> bool,
) {
    let mut next = Instant::now();
    let mut frames = 0u64;
    let mut last_error: Option<String> = None;
    while !stop() {
        let interval = if sink.listeners() > 0 {
            Some(rate.interval)
        } else {
            rate.idle_interval
        };
        let now = Instant::now();
        let Some(interval) = interval else {
            // The first subscriber gets a pair at once.
            next = now;
            std::thread::sleep(IDLE_POLL);
            continue;
        };
        if now < next {
            std::thread::sleep((next - now).min(IDLE_POLL));
            continue;
        }
        // A slow camera drops frames rather than bunching them.
        next = (next + interval).max(now);
        let CameraInput {
            pan,
            tilt,
            ptu_healthy,
            geometry,
        } = input.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let pose = geometry.camera_pose(pan, tilt);
        let mut failure: Option<CaptureError> = None;
        let sent = sink.publish(&mut |frame: &mut StereoFrame| {
            let unknown = |frame: &mut StereoFrame| {
                frame.pan = f64::NAN;
                frame.tilt = f64::NAN;
                frame.camera_position = [f64::NAN; 3];
                frame.camera_orientation = [f64::NAN; 4];
            };
            frame.pan = pan;
            frame.tilt = tilt;
            frame.camera_position = pose.translation.vector.into();
            frame.camera_orientation = pose.rotation.coords.into();
            if !ptu_healthy {
                unknown(frame);
            }
            match source.capture(&mut frame.left, &mut frame.right) {
                Ok(info) => frame.exposure_ns = info.stamp_ns,
                Err(e) => {
                    unknown(frame);
                    failure = Some(e);
                }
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
                if last_error.take().is_some() {
                    tracing::info!("stereo capture recovered");
                }
                frames += 1;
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

    /// A sink that keeps what each pair carried; `listeners` says who wants pairs.
    struct Recorder {
        frame: Box<StereoFrame>,
        sent: Vec<(f64, f64, u8, u8)>,
        listeners: usize,
        input: SharedInput,
    }

    impl PairSink for Recorder {
        fn listeners(&self) -> usize {
            self.listeners
        }
        fn publish(&mut self, fill: &mut dyn FnMut(&mut StereoFrame)) -> Result<u64, PublishError> {
            fill(&mut self.frame);
            let f = &self.frame;
            self.sent.push((f.pan, f.tilt, f.left[1], f.right[1]));
            if f.pan.is_finite() {
                // The camera where the geometry puts it at the pair's pan/tilt.
                let g = geometry().camera_pose(f.pan, f.tilt);
                let p = nalgebra::Vector3::from(f.camera_position);
                assert!((p - g.translation.vector).norm() < 1e-12);
                assert!(f.exposure_ns > 0);
            } else {
                assert!(f.camera_position[0].is_nan() && f.camera_orientation[3].is_nan());
            }
            // The PTU stops answering after the first pair.
            self.input.lock().unwrap().ptu_healthy = false;
            Ok(self.sent.len() as u64)
        }
    }

    fn pairs_on_disk(tag: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hmctr-camera-{tag}-{}", std::process::id()));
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
        dir
    }

    fn recorder(listeners: usize) -> Recorder {
        // 600 KiB: built in place on the heap, as a loaned sample would be.
        let mut b = Box::<StereoFrame>::new_uninit();
        // SAFETY: placement_default initialises every byte of the allocation.
        let frame = unsafe {
            StereoFrame::placement_default(b.as_mut_ptr());
            b.assume_init()
        };
        Recorder {
            frame,
            sent: Vec::new(),
            listeners,
            input: Arc::new(Mutex::new(CameraInput {
                pan: 0.25,
                tilt: -0.5,
                ptu_healthy: true,
                geometry: geometry(),
            })),
        }
    }

    const RATE: CaptureRate = CaptureRate {
        interval: Duration::from_millis(10),
        idle_interval: None,
    };

    /// The file backend through the stream: each pair lands in the sample as it is on disk,
    /// with the pan/tilt given; unknown pan/tilt goes out as NaN; a played-out source stops
    /// the stream.
    #[test]
    fn file_pairs_stream_with_their_pan_tilt_and_stop_at_the_end() {
        let dir = pairs_on_disk("stream");
        let source = FileSource::open(&dir, Playback::Once, STEREO_WIDTH, STEREO_HEIGHT).unwrap();
        let mut sink = recorder(1);
        let input = sink.input.clone();
        let t0 = Instant::now();
        run(Box::new(source), input, RATE, &mut sink, || {
            t0.elapsed() > Duration::from_secs(10)
        });
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the ended source did not stop it"
        );
        let sent = sink.sent;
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

    /// Nobody subscribed and no idle rate: no pair is taken (the camera is never
    /// triggered); at an idle rate, pairs come at that rate.
    #[test]
    fn no_subscriber_no_pairs_unless_an_idle_rate_is_set() {
        let dir = pairs_on_disk("idle");
        let open = || FileSource::open(&dir, Playback::Loop, STEREO_WIDTH, STEREO_HEIGHT).unwrap();
        let mut sink = recorder(0);
        let t0 = Instant::now();
        let input = sink.input.clone();
        run(Box::new(open()), input, RATE, &mut sink, || {
            t0.elapsed() > Duration::from_millis(300)
        });
        assert!(sink.sent.is_empty(), "{} pairs", sink.sent.len());

        let idle = CaptureRate {
            idle_interval: Some(Duration::from_millis(100)),
            ..RATE
        };
        let t0 = Instant::now();
        let input = sink.input.clone();
        run(Box::new(open()), input, idle, &mut sink, || {
            t0.elapsed() > Duration::from_millis(350)
        });
        let _ = std::fs::remove_dir_all(&dir);
        // 0, 100, 200, 300 ms; a loaded machine may take fewer, never more.
        assert!(
            (1..=4).contains(&sink.sent.len()),
            "{} pairs",
            sink.sent.len()
        );
    }
}
