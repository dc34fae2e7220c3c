//! Answers `hmctr/sensor_head/control`: pointing, ranges, the manual modeler's spots and
//! parts, the master part list and its model files, calibration.
//!
//! The manual modeler (seed 4.2.2) in two steps, as in the seed's placement windows: the
//! operator points the laser at each spot the part needs and *marks* it (a fresh range,
//! kept with where the laser was), then asks to *model* a part of a size: a pipe takes the
//! last two marks (its ends), a tee the last three (run end, run end, branch end), an
//! elbow the last three (end, bend, end). A part that fits goes into the master part list
//! and the marks are cleared; one that does not is refused with the modeler's reason and the
//! marks stay (mark again, or clear them).

use std::path::{Path, PathBuf};

use hmctr_head_frames::{Calibration, HeadGeometry};
use hmctr_parts::{
    model_elbow, model_pipe, model_tee, ModelerConfig, NominalSize, Part, PartKind, PartList,
    Schedule, Spot,
};
use nalgebra::Point3;
use shared_types::{
    fit_message, HeadControlKind, KeptReplies, ModelPartKind, SensorHeadReply, SensorHeadRequest,
    TextPart, KEPT_REPLIES,
};

use crate::calibration::{self, Targets, TargetsError};
use crate::head::{Head, Reading};

/// Most marks kept: the oldest go first.
const MAX_MARKS: usize = 8;

/// A reply whose body does not fit in one part, kept until its parts are fetched.
struct Kept {
    id: u64,
    head: SensorHeadReply,
    body: String,
    parts: u32,
}

/// What happened to a request: accepted with a message (and maybe a body and a reading),
/// or refused with the reason.
struct Answer {
    accepted: bool,
    message: String,
    body: String,
    reading: Option<Reading>,
}

impl Answer {
    fn ok(message: impl Into<String>) -> Self {
        Self {
            accepted: true,
            message: message.into(),
            body: String::new(),
            reading: None,
        }
    }

    fn refused(message: impl Into<String>) -> Self {
        Self {
            accepted: false,
            ..Self::ok(message)
        }
    }
}

/// Receives the geometry whenever a calibration changes it (the camera thread's copy).
pub type GeometrySink = Box<dyn FnMut(&HeadGeometry)>;

/// A Save or Load request without a file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("no model file named")]
pub struct NoModelFile;

/// The sensor head's request handler and what it keeps: marks, the master part list.
pub struct Service {
    pub head: Head,
    parts: PartList,
    marks: Vec<Spot>,
    targets: Result<Targets, TargetsError>,
    nominal: HeadGeometry,
    calibration: Option<Calibration>,
    calibration_file: PathBuf,
    state_dir: PathBuf,
    modeler: ModelerConfig,
    geometry_sink: Option<GeometrySink>,
    kept: KeptReplies<Kept>,
    /// The autoscan's latest temporary part list (`hmctr/autoscan/parts`), for Accept.
    temporary: Option<shared_types::PartList>,
}

impl Service {
    /// `nominal`: the geometry file's; `calibration`: the one loaded from
    /// `calibration_file` (the head already uses it); `targets`: the scene's calibration
    /// surfaces, or why there are none (calibration is then refused with that reason).
    pub fn new(
        head: Head,
        nominal: HeadGeometry,
        calibration: Option<Calibration>,
        calibration_file: PathBuf,
        state_dir: PathBuf,
        targets: Result<Targets, TargetsError>,
    ) -> Self {
        Self {
            head,
            parts: PartList::new(),
            marks: Vec::new(),
            targets,
            nominal,
            calibration,
            calibration_file,
            state_dir,
            modeler: ModelerConfig::default(),
            geometry_sink: None,
            kept: KeptReplies::default(),
            temporary: None,
        }
    }

    /// The autoscan's temporary part list as last published.
    pub fn set_temporary_parts(&mut self, list: shared_types::PartList) {
        self.temporary = Some(list);
    }

    pub fn set_geometry_sink(&mut self, sink: GeometrySink) {
        self.geometry_sink = Some(sink);
    }

    pub fn parts(&self) -> &PartList {
        &self.parts
    }

    /// Answers one request. Never panics on a peer's bytes: unknown kinds and bad values
    /// are refused with a reason. A body longer than one part is kept, and the reply is its
    /// first part (the rest: [`HeadControlKind::ReplyPart`]).
    pub fn handle(&mut self, r: &SensorHeadRequest) -> SensorHeadReply {
        let answer = match HeadControlKind::from_u8(r.kind) {
            None => Answer::refused(format!("unknown request kind {}", r.kind)),
            Some(HeadControlKind::ReplyPart) => return self.reply_part(r.reply_id, r.reply_part),
            Some(kind) => self.answer(kind, r),
        };
        let state = self.head.state();
        let (message, body) = fit_message(&answer.message, &answer.body);
        let mut reply = SensorHeadReply {
            pan: state.pan,
            tilt: state.tilt,
            message,
            accepted: u8::from(answer.accepted),
            marks: self.marks.len() as u8,
            parts: self.parts.len() as u32,
            ptu_healthy: u8::from(state.ptu_healthy),
            lrf_healthy: u8::from(state.lrf_healthy),
            calibrated: u8::from(self.calibration.is_some()),
            ..Default::default()
        };
        // Status reports the newest range as a reading too.
        let reading = answer
            .reading
            .map(|r| (r.pan, r.tilt, r.range, r.spot))
            .or_else(|| {
                (r.kind == HeadControlKind::Status as u8).then_some((
                    state.pan,
                    state.tilt,
                    state.range,
                    state.spot,
                ))
            });
        if let Some((pan, tilt, range, spot)) = reading {
            reply.pan = pan;
            reply.tilt = tilt;
            if let (Some(range), Some(spot)) = (range, spot) {
                reply.range = range;
                reply.spot = [spot.x, spot.y, spot.z];
                reply.range_valid = 1;
            }
        }
        let parts = TextPart::split(&body, 0).len() as u32;
        let id = self.kept.transfer_id(parts);
        let kept = Kept {
            id,
            head: reply,
            body,
            parts,
        };
        let first = page(&kept, 0);
        self.kept.keep(id, kept);
        first
    }

    /// Part `k` of the kept reply `id`.
    fn reply_part(&self, id: u64, k: u32) -> SensorHeadReply {
        let refused = |m: String| SensorHeadReply {
            message: fit_message(&m, "").0,
            ..Default::default()
        };
        match self.kept.get(id) {
            None => refused(format!(
                "reply {id} is not kept (only the last {KEPT_REPLIES} long replies are, and \
                 not across a restart): ask again"
            )),
            Some(kept) if k >= kept.parts => refused(format!(
                "reply {id} has {} parts, there is no part {}",
                kept.parts,
                k + 1
            )),
            Some(kept) => page(kept, k),
        }
    }

    fn answer(&mut self, kind: HeadControlKind, r: &SensorHeadRequest) -> Answer {
        match kind {
            HeadControlKind::Status => {
                let mut a = Answer::ok("sensor head status");
                a.body = self.status();
                a
            }
            HeadControlKind::Point => {
                let [pan, tilt, _] = r.values;
                if !(pan.is_finite() && tilt.is_finite()) {
                    return Answer::refused("pan and tilt must be finite numbers");
                }
                match self.head.point(pan, tilt) {
                    Ok((p, t)) => Answer::ok(format!(
                        "at pan {:.3} deg, tilt {:.3} deg",
                        p.to_degrees(),
                        t.to_degrees()
                    )),
                    Err(e) => Answer::refused(e.to_string()),
                }
            }
            HeadControlKind::Aim => self.aim(Point3::from(r.values)),
            HeadControlKind::Range => match self.head.reading() {
                Ok(reading) => {
                    let mut a = Answer::ok(describe(&reading));
                    a.reading = Some(reading);
                    a
                }
                Err(e) => Answer::refused(e.to_string()),
            },
            HeadControlKind::Mark => match self.head.reading() {
                Ok(reading) => match reading.spot {
                    Some(point) => {
                        if self.marks.len() == MAX_MARKS {
                            self.marks.remove(0);
                        }
                        self.marks.push(Spot {
                            point,
                            sensor: reading.sensor,
                        });
                        let mut a = Answer::ok(format!(
                            "spot {} marked: {}",
                            self.marks.len(),
                            describe(&reading)
                        ));
                        a.reading = Some(reading);
                        a
                    }
                    None => Answer::refused("no return: nothing marked (aim at the part)"),
                },
                Err(e) => Answer::refused(e.to_string()),
            },
            HeadControlKind::ClearMarks => {
                let n = self.marks.len();
                self.marks.clear();
                Answer::ok(format!("{n} marked spots forgotten"))
            }
            HeadControlKind::Model => self.model(r),
            HeadControlKind::Parts => {
                let mut a = Answer::ok(format!(
                    "{} parts in the master part list",
                    self.parts.len()
                ));
                a.body = self.parts.to_text();
                a
            }
            HeadControlKind::Save => match self.path(r) {
                Ok(path) => match self.parts.save(&path) {
                    Ok(()) => Answer::ok(format!(
                        "{} parts saved to {}",
                        self.parts.len(),
                        path.display()
                    )),
                    Err(e) => Answer::refused(e.to_string()),
                },
                Err(e) => Answer::refused(e.to_string()),
            },
            HeadControlKind::Load => match self.path(r) {
                Ok(path) => {
                    let before = self.parts.len();
                    match self.parts.load(&path) {
                        Ok(()) => Answer::ok(format!(
                            "{} parts loaded from {} (replacing {before})",
                            self.parts.len(),
                            path.display()
                        )),
                        Err(e) => {
                            Answer::refused(format!("{e}; the list is unchanged ({before} parts)"))
                        }
                    }
                }
                Err(e) => Answer::refused(e.to_string()),
            },
            HeadControlKind::Calibrate => self.calibrate(),
            HeadControlKind::Accept => self.accept(r.scan_id, r.part_mask),
            HeadControlKind::ReplyPart => Answer::refused("a reply part is answered by handle"),
        }
    }

    /// Inserts parts of the autoscan's temporary list: all the ones named, or none.
    fn accept(&mut self, scan_id: u64, mask: u32) -> Answer {
        let Some(list) = self.temporary.as_ref().filter(|l| l.scan_id != 0) else {
            return Answer::refused("no autoscan part list has been published (run a scan)");
        };
        if list.scan_id != scan_id {
            return Answer::refused(format!(
                "scan {scan_id} is not the latest: the temporary part list is scan {}'s",
                list.scan_id
            ));
        }
        let count = (list.count as usize).min(list.parts.len());
        if mask == 0 {
            return Answer::refused("no part named");
        }
        let mut merged = self.parts.clone();
        let mut added = Vec::new();
        for id in (0..32).filter(|k| mask & (1 << k) != 0) {
            if id >= count {
                return Answer::refused(format!(
                    "scan {scan_id} found {count} parts, there is no part {id}; nothing inserted"
                ));
            }
            let part = match Part::from_sample(&list.parts[id]) {
                Ok(p) => p,
                Err(e) => return Answer::refused(format!("part {id}: {e}; nothing inserted")),
            };
            match merged.add_clear(part) {
                Ok(index) => added.push(format!("{id} → part {index}: {part}")),
                Err(e) => {
                    return Answer::refused(format!("part {id} ({}): {e}; nothing inserted", part))
                }
            }
        }
        self.parts = merged;
        let mut a = Answer::ok(format!(
            "{} parts of scan {scan_id} inserted; the master part list has {}",
            added.len(),
            self.parts.len()
        ));
        a.body = added.join("\n");
        a
    }

    fn aim(&mut self, target: Point3<f64>) -> Answer {
        if !target.iter().all(|v| v.is_finite()) {
            return Answer::refused("the aim point must be finite");
        }
        let aim = match self.head.geometry().aim_at(&target) {
            Ok(a) => a,
            Err(e) => return Answer::refused(e.to_string()),
        };
        if let Err(e) = self.head.point(aim.pan, aim.tilt) {
            return Answer::refused(e.to_string());
        }
        match self.head.reading() {
            Ok(reading) => {
                let off = reading.spot.map_or("no return".to_string(), |s| {
                    format!("{:.1} mm from the aim point", (s - target).norm() * 1e3)
                });
                let mut a = Answer::ok(format!("aimed: {}; {off}", describe(&reading)));
                a.reading = Some(reading);
                a
            }
            Err(e) => Answer::refused(format!("aimed, but {e}")),
        }
    }

    fn model(&mut self, r: &SensorHeadRequest) -> Answer {
        let Some(kind) = ModelPartKind::from_u8(r.part_kind) else {
            return Answer::refused(format!(
                "unknown part kind {} (pipe, tee, elbow90, elbow45)",
                r.part_kind
            ));
        };
        let size = match NominalSize::from_inches(r.nominal_size_in) {
            Ok(s) => s,
            Err(e) => return Answer::refused(e.to_string()),
        };
        let schedule = match Schedule::from_number(u32::from(r.schedule)) {
            Ok(s) => s,
            Err(e) => return Answer::refused(e.to_string()),
        };
        let need = if kind == ModelPartKind::Pipe { 2 } else { 3 };
        if self.marks.len() < need {
            return Answer::refused(format!(
                "a {} needs {need} marked spots ({}), {} marked",
                kind.name().to_lowercase(),
                match kind {
                    ModelPartKind::Pipe => "its two ends",
                    ModelPartKind::Tee => "run end, run end, branch end",
                    _ => "end, bend, end",
                },
                self.marks.len()
            ));
        }
        let m = &self.marks[self.marks.len() - need..];
        let cfg = &self.modeler;
        let part = match kind {
            ModelPartKind::Pipe => model_pipe(m[0], m[1], size, schedule, cfg),
            ModelPartKind::Tee => model_tee(m[0], m[1], m[2], size, schedule, cfg),
            ModelPartKind::Elbow90 => {
                model_elbow(PartKind::Elbow90, m[0], m[1], m[2], size, schedule, cfg)
            }
            ModelPartKind::Elbow45 => {
                model_elbow(PartKind::Elbow45, m[0], m[1], m[2], size, schedule, cfg)
            }
        };
        let part = match part {
            Ok(p) => p,
            Err(e) => return Answer::refused(format!("{e} (the marks are kept)")),
        };
        match self.parts.add(part) {
            Ok(index) => {
                self.marks.clear();
                Answer::ok(format!("part {index} added: {part}"))
            }
            Err(e) => Answer::refused(e.to_string()),
        }
    }

    /// The request's path; a relative one is in the state directory.
    fn path(&self, r: &SensorHeadRequest) -> Result<PathBuf, NoModelFile> {
        let p = r.path.as_str();
        if p.is_empty() {
            return Err(NoModelFile);
        }
        let path = Path::new(p);
        Ok(if path.is_relative() {
            self.state_dir.join(path)
        } else {
            path.to_owned()
        })
    }

    fn calibrate(&mut self) -> Answer {
        let targets = match &self.targets {
            Ok(t) => t,
            Err(e) => return Answer::refused(format!("cannot calibrate: {e}")),
        };
        let before = self.head.geometry().clone();
        let outcome = match calibration::run(&mut self.head, &before, targets) {
            Ok(o) => o,
            Err(e) => return Answer::refused(format!("calibration failed: {e}")),
        };
        let geometry = self.nominal.calibrated(&outcome.calibration);
        if let Err(e) = outcome.calibration.save(&self.calibration_file) {
            return Answer::refused(format!(
                "calibration not stored (still using the previous one): {e}"
            ));
        }
        self.head.set_geometry(geometry.clone());
        if let Some(sink) = self.geometry_sink.as_mut() {
            sink(&geometry);
        }
        self.calibration = Some(outcome.calibration.clone());
        let mut a = Answer::ok(outcome.summary(&before));
        a.body = format!(
            "{}stored in {}:\n{}",
            outcome.details(),
            self.calibration_file.display(),
            outcome.calibration.to_toml()
        );
        tracing::info!("{}", a.message);
        a
    }

    fn status(&self) -> String {
        let s = self.head.state();
        let health = |ok: bool| if ok { "healthy" } else { "NOT ANSWERING" };
        let mut out = format!(
            "PTU {}: pan {:.3} deg, tilt {:.3} deg\n",
            health(s.ptu_healthy),
            s.pan.to_degrees(),
            s.tilt.to_degrees()
        );
        out += &format!("LRF {}: ", health(s.lrf_healthy));
        out += &match (s.range, s.spot) {
            (Some(r), Some(p)) => format!(
                "range {:.1} mm, spot ({:.1}, {:.1}, {:.1}) mm\n",
                r * 1e3,
                p.x * 1e3,
                p.y * 1e3,
                p.z * 1e3
            ),
            _ => "no return\n".into(),
        };
        let g = self.head.geometry();
        out += &match &self.calibration {
            Some(_) => format!(
                "geometry: calibrated ({}): LRF pan offset {:.3} deg, tilt offset {:.3} deg\n",
                self.calibration_file.display(),
                g.errors.lrf_pan_offset.to_degrees(),
                g.errors.lrf_tilt_offset.to_degrees()
            ),
            None => "geometry: nominal (not calibrated)\n".into(),
        };
        out += &format!(
            "modeler: {} spots marked; master part list: {} parts\n",
            self.marks.len(),
            self.parts.len()
        );
        out
    }
}

fn describe(r: &Reading) -> String {
    let at = format!(
        "pan {:.3} deg, tilt {:.3} deg",
        r.pan.to_degrees(),
        r.tilt.to_degrees()
    );
    match (r.range, r.spot) {
        (Some(d), Some(p)) => format!(
            "{at}: range {:.1} mm, spot ({:.1}, {:.1}, {:.1}) mm",
            d * 1e3,
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3
        ),
        _ => format!("{at}: no return"),
    }
}

/// Part `k` of a kept reply.
fn page(kept: &Kept, k: u32) -> SensorHeadReply {
    let mut body = TextPart::split(&kept.body, 0)
        .get(k as usize)
        .copied()
        .unwrap_or_default();
    body.transfer_id = kept.id;
    body.part = k;
    body.parts = kept.parts;
    SensorHeadReply { body, ..kept.head }
}
