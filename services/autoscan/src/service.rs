//! The control side: `hmctr/autoscan/control` requests (start, cancel, status) and the
//! `hmctr/autoscan/state` samples, from the worker's shared progress.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::Instant;

use hmctr_autoscan::{Entry, Roi};
use hmctr_parts::{Catalogue, PartKind};
use shared_types::{
    AutoscanControlKind, AutoscanReply, AutoscanRequest, AutoscanState, ScanStage, Text,
    MAX_SCAN_VIEWS, STEREO_HEIGHT, STEREO_WIDTH,
};

use crate::scan::{Progress, ScanJob, SharedProgress};

/// Answers requests; hands accepted scans to the worker.
pub struct Control {
    progress: SharedProgress,
    cancel: Arc<AtomicBool>,
    jobs: Sender<ScanJob>,
    next_id: u64,
}

impl Control {
    pub fn new(progress: SharedProgress, cancel: Arc<AtomicBool>, jobs: Sender<ScanJob>) -> Self {
        Self {
            progress,
            cancel,
            jobs,
            // From the clock: a restarted process never reuses a scan id.
            next_id: shared_types::monotonic_ns() / 1_000_000,
        }
    }

    fn progress(&self) -> Progress {
        self.progress
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    pub fn handle(&mut self, r: &AutoscanRequest) -> AutoscanReply {
        let p = self.progress();
        let (accepted, scan_id, message) = match AutoscanControlKind::from_u8(r.kind) {
            None => (false, p.scan_id, format!("unknown request kind {}", r.kind)),
            Some(AutoscanControlKind::Status) => (true, p.scan_id, status_line(&p)),
            Some(AutoscanControlKind::Cancel) if p.running() => {
                self.cancel.store(true, Ordering::Relaxed);
                (
                    true,
                    p.scan_id,
                    format!("scan {} is being cancelled", p.scan_id),
                )
            }
            Some(AutoscanControlKind::Cancel) => (false, p.scan_id, "no scan is running".into()),
            Some(AutoscanControlKind::Start) if p.running() => (
                false,
                p.scan_id,
                format!("scan {} is running: cancel it first", p.scan_id),
            ),
            Some(AutoscanControlKind::Start) => match job(r, self.next_id + 1) {
                Err(why) => (false, p.scan_id, why),
                Ok(job) => {
                    self.next_id += 1;
                    let (id, views) = (job.id, job.views.len().max(1));
                    self.cancel.store(false, Ordering::Relaxed);
                    *self.progress.lock().unwrap_or_else(|e| e.into_inner()) = Progress {
                        scan_id: id,
                        stage: ScanStage::Capturing,
                        views: views as u32,
                        message: "starting".into(),
                        started: Some(Instant::now()),
                        ..Progress::default()
                    };
                    match self.jobs.send(job) {
                        Ok(()) => (true, id, format!("scan {id} started: {views} views")),
                        Err(_) => (false, id, "the scan worker has stopped".into()),
                    }
                }
            },
        };
        AutoscanReply {
            scan_id,
            message: Text::new(&message),
            accepted: u8::from(accepted),
            ..Default::default()
        }
    }

    /// The state sample of the progress now.
    pub fn state(&self, volume_cap_bytes: u64) -> AutoscanState {
        let p = self.progress();
        AutoscanState {
            scan_id: p.scan_id,
            elapsed_s: p.elapsed().as_secs_f64(),
            volume_bytes: p.volume_bytes,
            volume_cap_bytes,
            message: Text::new(&p.message),
            view: p.view,
            views: p.views,
            parts_found: p.parts_found,
            stage: p.stage as u8,
            ..Default::default()
        }
    }
}

fn status_line(p: &Progress) -> String {
    if p.scan_id == 0 {
        return "no scan since the autoscan started".into();
    }
    format!(
        "scan {}: {} (view {} of {}, {:.1} s): {}",
        p.scan_id,
        p.stage.name(),
        p.view,
        p.views,
        p.elapsed().as_secs_f64(),
        p.message
    )
}

/// The scan a Start request asks for, or why it cannot be.
fn job(r: &AutoscanRequest, id: u64) -> Result<ScanJob, String> {
    let n = r.view_count as usize;
    if n > MAX_SCAN_VIEWS {
        return Err(format!("{n} views: at most {MAX_SCAN_VIEWS}"));
    }
    let views: Vec<(f64, f64)> = r.views[..n].iter().map(|v| (v[0], v[1])).collect();
    if let Some(k) = views
        .iter()
        .position(|(p, t)| !(p.is_finite() && t.is_finite()))
    {
        return Err(format!(
            "view {}: pan and tilt must be finite numbers",
            k + 1
        ));
    }
    let [x, y, width, height] = r.roi;
    let roi = (width > 0 || height > 0)
        .then_some(Roi {
            x: x as usize,
            y: y as usize,
            width: width as usize,
            height: height as usize,
        })
        .map(|roi| {
            let inside = roi.width > 0
                && roi.height > 0
                && roi.x + roi.width <= STEREO_WIDTH
                && roi.y + roi.height <= STEREO_HEIGHT;
            if inside {
                Ok(roi)
            } else {
                Err(format!(
                    "region {x} {y} {width} {height} is not inside the {STEREO_WIDTH}×{STEREO_HEIGHT} image"
                ))
            }
        })
        .transpose()?;
    let wanted = match r.part_kind {
        u32::MAX => None,
        index => {
            let (kind, size, _) = Catalogue::entry(index).map_err(|e| e.to_string())?;
            if kind == PartKind::Pipe {
                return Err(
                    "pipes are not recognised by autoscan yet: model them with hmctl head model"
                        .into(),
                );
            }
            Some(vec![Entry { kind, size }])
        }
    };
    Ok(ScanJob {
        id,
        views,
        roi,
        wanted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmctr_parts::{NominalSize, Schedule};

    fn control() -> (Control, std::sync::mpsc::Receiver<ScanJob>) {
        let (tx, rx) = std::sync::mpsc::channel();
        let c = Control::new(Default::default(), Default::default(), tx);
        (c, rx)
    }

    fn start(views: &[(f64, f64)]) -> AutoscanRequest {
        let mut r = AutoscanRequest {
            kind: AutoscanControlKind::Start as u8,
            view_count: views.len() as u32,
            part_kind: u32::MAX,
            ..Default::default()
        };
        for (slot, v) in r.views.iter_mut().zip(views) {
            *slot = [v.0, v.1];
        }
        r
    }

    #[test]
    fn start_hands_a_job_over_and_a_second_is_refused_while_it_runs() {
        let (mut c, jobs) = control();
        let a = c.handle(&start(&[(0.1, -0.2), (0.3, -0.2)]));
        assert_eq!(a.accepted, 1, "{}", a.message.as_str());
        let job = jobs.try_recv().unwrap();
        assert_eq!((job.id, job.views.len(), job.wanted), (a.scan_id, 2, None));
        let b = c.handle(&start(&[]));
        assert_eq!(b.accepted, 0);
        assert!(
            b.message.as_str().contains("is running"),
            "{}",
            b.message.as_str()
        );
        let s = c.state(1 << 20);
        assert_eq!(
            (s.scan_id, s.views, s.stage),
            (a.scan_id, 2, ScanStage::Capturing as u8)
        );
        let cancel = c.handle(&AutoscanRequest {
            kind: AutoscanControlKind::Cancel as u8,
            ..Default::default()
        });
        assert_eq!(cancel.accepted, 1);
        assert!(c.cancel.load(Ordering::Relaxed));
    }

    #[test]
    fn bad_requests_are_refused_naming_what_is_wrong() {
        let (mut c, jobs) = control();
        let mut r = start(&[(f64::NAN, 0.0)]);
        assert!(c
            .handle(&r)
            .message
            .as_str()
            .contains("view 1: pan and tilt"));
        r = start(&[]);
        r.view_count = 99;
        assert!(c.handle(&r).message.as_str().contains("at most 32"));
        r = start(&[]);
        r.roi = [600, 0, 100, 100];
        assert!(c.handle(&r).message.as_str().contains("not inside"));
        r = start(&[]);
        r.part_kind = 9999;
        assert!(c.handle(&r).message.as_str().contains("catalogue index"));
        r.part_kind = Catalogue::index(PartKind::Tee, NominalSize::Nps3, Schedule::Sch40);
        let ok = c.handle(&r);
        assert_eq!(ok.accepted, 1, "{}", ok.message.as_str());
        let job = jobs.try_recv().unwrap();
        assert_eq!(
            job.wanted,
            Some(vec![Entry {
                kind: PartKind::Tee,
                size: NominalSize::Nps3
            }])
        );
        let k = c.handle(&AutoscanRequest {
            kind: 77,
            ..Default::default()
        });
        assert!(k.message.as_str().contains("unknown request kind 77"));
    }
}
