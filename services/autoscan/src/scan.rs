//! One scan (seed 4.2.2's autoscan server, 4.2.3's pipeline): for each view, point the head,
//! take the first pair exposed after it settled, fuse it; then find the parts. The worker
//! thread owns its own iceoryx2 node: the sensor head's client, the stereo subscription
//! (only while scanning: pairs are taken on demand) and the temporary part list's publisher.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hmctr_autoscan::{Entry, LibrarySource, Recognised, Recogniser, Roi, ViewFusion};
use hmctr_ipc::{Ipc, TopicPublisher};
use hmctr_stereo::StereoRig;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use shared_types::{
    monotonic_ns, HeadControlKind, PartList, RequestSource, ScanStage, SensorHeadControl,
    SensorHeadRequest, StereoFrame, MAX_PARTS,
};

use crate::config::AutoscanConfig;

/// What the operator asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanJob {
    pub id: u64,
    /// Pan, tilt of each view, rad; empty: the head's current view.
    pub views: Vec<(f64, f64)>,
    pub roi: Option<Roi>,
    /// The entries to look for; `None`: the config's.
    pub wanted: Option<Vec<Entry>>,
}

/// Where the scan is, for the state topic and Status.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub scan_id: u64,
    pub stage: ScanStage,
    pub view: u32,
    pub views: u32,
    pub parts_found: u32,
    pub message: String,
    pub started: Option<Instant>,
    pub took: Option<Duration>,
    pub volume_bytes: u64,
}

impl Default for Progress {
    fn default() -> Self {
        Self {
            scan_id: 0,
            stage: ScanStage::Idle,
            view: 0,
            views: 0,
            parts_found: 0,
            message: "no scan yet".into(),
            started: None,
            took: None,
            volume_bytes: 0,
        }
    }
}

impl Progress {
    pub fn running(&self) -> bool {
        !matches!(
            self.stage,
            ScanStage::Idle | ScanStage::Done | ScanStage::Failed | ScanStage::Cancelled
        )
    }

    pub fn elapsed(&self) -> Duration {
        self.took
            .or_else(|| self.started.map(|s| s.elapsed()))
            .unwrap_or_default()
    }
}

pub type SharedProgress = Arc<Mutex<Progress>>;

/// Why a scan stopped early.
#[derive(Debug)]
enum Stop {
    Cancelled,
    Failed(String),
}

impl<E: std::fmt::Display> From<E> for Stop {
    fn from(e: E) -> Self {
        Stop::Failed(e.to_string())
    }
}

fn update(progress: &SharedProgress, f: impl FnOnce(&mut Progress)) {
    f(&mut progress.lock().unwrap_or_else(|e| e.into_inner()));
}

/// The worker: runs jobs from `jobs` one at a time until the process stops.
pub struct Worker {
    config: AutoscanConfig,
    progress: SharedProgress,
    cancel: Arc<AtomicBool>,
    recogniser: Option<Recogniser>,
}

impl Worker {
    pub fn new(config: AutoscanConfig, progress: SharedProgress, cancel: Arc<AtomicBool>) -> Self {
        Self {
            config,
            progress,
            cancel,
            recogniser: None,
        }
    }

    pub fn run(mut self, jobs: Receiver<ScanJob>) -> anyhow::Result<()> {
        let ipc = Ipc::open("hmctr_autoscan_worker")?;
        let mut parts = ipc.publisher::<PartList>()?;
        while !hmctr_runtime::signals::stop_requested() {
            let job = match jobs.recv_timeout(Duration::from_millis(100)) {
                Ok(job) => job,
                Err(RecvTimeoutError::Timeout) => {
                    parts.deliver_history();
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => break,
            };
            let result = self.scan(&ipc, &job);
            let took = self
                .progress
                .lock()
                .map(|p| p.elapsed())
                .unwrap_or_default();
            match result {
                Ok(found) => {
                    publish(&mut parts, job.id, &found);
                    let n = found.len().min(MAX_PARTS);
                    tracing::info!(scan = job.id, parts = n, "scan done in {took:.1?}");
                    update(&self.progress, |p| {
                        p.stage = ScanStage::Done;
                        p.parts_found = n as u32;
                        p.message = format!("{n} parts found in {:.1} s", took.as_secs_f64());
                        p.took = Some(took);
                    });
                }
                Err(stop) => {
                    let (stage, message) = match stop {
                        Stop::Cancelled => (
                            ScanStage::Cancelled,
                            "cancelled; the temporary part list is unchanged".to_string(),
                        ),
                        Stop::Failed(why) => (
                            ScanStage::Failed,
                            format!("{why}; the temporary part list is unchanged"),
                        ),
                    };
                    tracing::warn!(scan = job.id, "scan stopped: {message}");
                    update(&self.progress, |p| {
                        p.stage = stage;
                        p.message = message;
                        p.took = Some(took);
                    });
                }
            }
        }
        Ok(())
    }

    fn check_cancel(&self) -> Result<(), Stop> {
        if self.cancel.load(Ordering::Relaxed) || hmctr_runtime::signals::stop_requested() {
            Err(Stop::Cancelled)
        } else {
            Ok(())
        }
    }

    fn scan(&mut self, ipc: &Ipc, job: &ScanJob) -> Result<Vec<Recognised>, Stop> {
        let c = self.config.clone();
        let mut head = ipc.client::<SensorHeadControl>()?;
        // Subscribed only while scanning: the head takes pairs only for a subscriber.
        let mut pairs = ipc.subscriber::<StereoFrame>()?;
        let mut fusion = ViewFusion::new(StereoRig::bumblebee(), c.sgm, c.fusion)?;
        // The pair's images, copied out of shared memory (a frame is 600 KB: never on the
        // stack).
        let n = shared_types::STEREO_WIDTH * shared_types::STEREO_HEIGHT;
        let mut pair = (vec![0u8; n], vec![0u8; n]);
        let views: Vec<Option<(f64, f64)>> = if job.views.is_empty() {
            vec![None]
        } else {
            job.views.iter().copied().map(Some).collect()
        };
        for (k, view) in views.iter().enumerate() {
            self.check_cancel()?;
            update(&self.progress, |p| {
                p.stage = ScanStage::Capturing;
                p.view = k as u32 + 1;
                p.message = match view {
                    Some((pan, tilt)) => format!(
                        "view {} of {}: pointing at pan {:.1}°, tilt {:.1}°",
                        k + 1,
                        views.len(),
                        pan.to_degrees(),
                        tilt.to_degrees()
                    ),
                    None => "taking the head's current view".into(),
                };
            });
            if let Some((pan, tilt)) = view {
                point(&mut head, *pan, *tilt, c.point_timeout)?;
            }
            let after = monotonic_ns() + c.settle.as_nanos() as u64;
            let pose = self.next_pair(&mut pairs, after, c.pair_timeout, &mut pair)?;
            let failed =
                |e: hmctr_autoscan::ScanError| Stop::Failed(format!("view {}: {e}", k + 1));
            update(&self.progress, |p| p.stage = ScanStage::Ranging);
            let range = fusion.range(&pair.0, &pair.1, job.roi).map_err(failed)?;
            update(&self.progress, |p| p.stage = ScanStage::Merging);
            let report = fusion.fuse(&range, &pose).map_err(failed)?;
            if report.memory_capped {
                tracing::warn!(
                    "view {}: the surface reached its memory cap ({} MB); part of it was not fused",
                    k + 1,
                    c.fusion.max_bytes >> 20
                );
            }
            let bytes = fusion.volume_bytes() as u64;
            update(&self.progress, |p| p.volume_bytes = bytes);
        }
        drop(pairs);
        self.check_cancel()?;
        update(&self.progress, |p| {
            p.stage = ScanStage::Recognising;
            p.message = "finding parts in the merged surface".into();
        });
        let surface = fusion.surface();
        if surface.is_empty() {
            return Err(Stop::Failed("no surface was seen in the views".into()));
        }
        // The merged surface as a standard file (MeshLab, CloudCompare, Open3D).
        let ply = self.config.state_dir.join(format!("scan-{}.ply", job.id));
        let mut bytes = Vec::new();
        let written = hmctr_surface::ply::write_mesh(&surface, &mut bytes)
            .map_err(|e| e.to_string())
            .and_then(|()| {
                std::fs::create_dir_all(&self.config.state_dir).map_err(|e| e.to_string())?;
                hmctr_runtime::fs::write_atomic(&ply, &bytes).map_err(|e| e.to_string())
            });
        match written {
            Ok(()) => tracing::info!(
                vertices = surface.vertices.len(),
                "merged surface in {}",
                ply.display()
            ),
            Err(e) => tracing::warn!("merged surface not written to {}: {e}", ply.display()),
        }
        let wanted = job.wanted.clone().unwrap_or_else(|| c.entries.clone());
        let cancel = self.cancel.clone();
        let recogniser = self.recogniser(&wanted)?;
        let found = recogniser.find(&surface, Some(&wanted), &|| {
            cancel.load(Ordering::Relaxed) || hmctr_runtime::signals::stop_requested()
        })?;
        self.check_cancel()?;
        Ok(found)
    }

    /// The first pair exposed after `after_ns` with a known camera pose: its images into
    /// `pair`, its camera pose returned.
    fn next_pair(
        &self,
        pairs: &mut hmctr_ipc::TopicSubscriber<StereoFrame>,
        after_ns: u64,
        timeout: Duration,
        pair: &mut (Vec<u8>, Vec<u8>),
    ) -> Result<Isometry3<f64>, Stop> {
        let deadline = Instant::now() + timeout;
        loop {
            self.check_cancel()?;
            let mut got = None;
            pairs.drain_ref(|f| {
                if got.is_some() || f.exposure_ns < after_ns {
                    return;
                }
                if let Some(pose) = camera_pose(f) {
                    pair.0.copy_from_slice(&f.left);
                    pair.1.copy_from_slice(&f.right);
                    got = Some(pose);
                }
            });
            if let Some(pose) = got {
                return Ok(pose);
            }
            if Instant::now() > deadline {
                return Err(Stop::Failed(format!(
                    "no stereo pair within {timeout:?} (is hmctr-sensor-head running, its camera connected?)"
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The recogniser for `wanted`, built (or read from the cache) the first time an entry
    /// is wanted.
    fn recogniser(&mut self, wanted: &[Entry]) -> Result<&Recogniser, Stop> {
        let have = self
            .recogniser
            .as_ref()
            .map(|r| r.entries())
            .unwrap_or_default();
        if wanted.iter().any(|e| !have.contains(e)) {
            let mut all = have;
            all.extend(
                wanted
                    .iter()
                    .filter(|e| !all.contains(e))
                    .copied()
                    .collect::<Vec<_>>(),
            );
            let dir = self.config.state_dir.join("libraries");
            let (rec, notes) =
                Recogniser::new(&all, self.config.recogniser, &|key| read_cached(&dir, key))?;
            if let Err(e) = std::fs::create_dir_all(&dir) {
                tracing::warn!("library cache {}: {e}", dir.display());
            }
            for note in &notes {
                match note.source {
                    LibrarySource::Cached => {
                        tracing::info!("library {note}");
                        continue;
                    }
                    LibrarySource::Built => tracing::info!("library {note}"),
                    LibrarySource::Rebuilt(_) => tracing::warn!("library {note}"),
                }
                let (m, l) = cache_paths(&dir, &note.key);
                let Some((mesh, lib)) = rec.cache_entry(&note.key) else {
                    continue;
                };
                for (path, bytes) in [(m, mesh), (l, lib)] {
                    if let Err(e) = hmctr_runtime::fs::write_atomic(&path, &bytes) {
                        tracing::warn!("library cache {}: {e}", path.display());
                    }
                }
            }
            self.recogniser = Some(rec);
        }
        self.recogniser
            .as_ref()
            .ok_or_else(|| Stop::Failed("no recogniser".into()))
    }
}

fn cache_paths(dir: &Path, key: &str) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{key}.ply")),
        dir.join(format!("{key}.lib")),
    )
}

fn read_cached(dir: &Path, key: &str) -> Option<(Vec<u8>, Vec<u8>)> {
    let (m, l) = cache_paths(dir, key);
    Some((std::fs::read(m).ok()?, std::fs::read(l).ok()?))
}

/// Points the head and waits for its answer (it answers once there).
fn point(
    head: &mut hmctr_ipc::ServiceClient<SensorHeadControl>,
    pan: f64,
    tilt: f64,
    timeout: Duration,
) -> Result<(), Stop> {
    let r = SensorHeadRequest {
        kind: HeadControlKind::Point as u8,
        values: [pan, tilt, 0.0],
        source: RequestSource::Autoscan as u8,
        ..Default::default()
    };
    let reply = head
        .request(r, timeout)
        .map_err(|e| Stop::Failed(format!("pointing the head: {e}")))?;
    if reply.accepted != 1 {
        return Err(Stop::Failed(format!(
            "the sensor head refused to point: {}",
            reply.message.as_str()
        )));
    }
    Ok(())
}

/// The camera frame in the world at the pair's exposure, if known.
pub fn camera_pose(f: &StereoFrame) -> Option<Isometry3<f64>> {
    let [x, y, z] = f.camera_position;
    let [i, j, k, w] = f.camera_orientation;
    let finite = [x, y, z, i, j, k, w].iter().all(|v| v.is_finite());
    let q = Quaternion::new(w, i, j, k);
    (finite && (q.norm() - 1.0).abs() < 1e-6).then(|| {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(q),
        )
    })
}

/// The scan's result as the temporary part list.
fn publish(parts: &mut TopicPublisher<PartList>, scan_id: u64, found: &[Recognised]) {
    let mut list = PartList {
        scan_id,
        count: found.len().min(MAX_PARTS) as u32,
        ..Default::default()
    };
    for (slot, r) in list.parts.iter_mut().zip(found) {
        *slot = r.part.to_sample(r.score);
    }
    if parts.publish(list).is_err() {
        tracing::warn!("the temporary part list of scan {scan_id} was not published");
    }
}
