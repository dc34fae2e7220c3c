//! `hmctl scan …` and `hmctl model accept`: scans over `hmctr/autoscan/control`, followed on
//! `hmctr/autoscan/state`; the temporary part list (the latched `hmctr/autoscan/parts`, seed
//! 4.2.2's temporary C-list) and the operator's accept of its parts into the master part list
//! (Accept on `hmctr/sensor_head/control`).

use std::time::{Duration, Instant};

use anyhow::anyhow;
use clap::Subcommand;
use hmctr_ipc::Ipc;
use shared_types::{
    monotonic_ns, AutoscanControl, AutoscanControlKind, AutoscanReply, AutoscanRequest,
    AutoscanState, HeadControlKind, PartList, ScanStage, SensorHeadRequest, MAX_PARTS,
    MAX_SCAN_VIEWS,
};

#[derive(Subcommand)]
pub enum ScanCmd {
    /// Start a scan and follow it to its end: the head is pointed at each view (degrees;
    /// none: where it looks now), the pairs fused, the parts found.
    Start {
        /// A view: pan and tilt, degrees (repeat for more views).
        #[arg(long = "view", num_args = 2, value_names = ["PAN", "TILT"], allow_negative_numbers = true)]
        views: Vec<f64>,
        /// Only what is seen in this region of the left image, pixels.
        #[arg(long, num_args = 4, value_names = ["X", "Y", "W", "H"])]
        roi: Vec<u32>,
        /// Look only for this part: KIND SIZE (e.g. `tee 3`).
        #[arg(long, num_args = 2, value_names = ["KIND", "SIZE"])]
        part: Vec<String>,
        /// Return once started instead of following the scan.
        #[arg(long)]
        no_wait: bool,
    },
    /// Where the current (or last) scan is.
    Status,
    /// Stop the running scan; the temporary part list stays as it was.
    Cancel,
    /// The temporary part list of the latest scan: id, part, score.
    Parts,
}

/// Sends one request to the autoscan.
fn ask(ipc: &Ipc, mut r: AutoscanRequest) -> anyhow::Result<AutoscanReply> {
    r.source = shared_types::RequestSource::Hmctl as u8;
    let mut client = ipc.client::<AutoscanControl>()?;
    client
        .request(r, Duration::from_secs(5))
        .map_err(|e| anyhow!("{e}. Is hmctr-autoscan running?"))
}

/// Follows `scan_id` on `hmctr/autoscan/state` until it ends; whether it found its parts.
fn follow(ipc: &Ipc, scan_id: u64) -> anyhow::Result<bool> {
    let mut state = ipc.subscriber::<AutoscanState>()?;
    let mut last = String::new();
    let mut heard = Instant::now();
    loop {
        if let Some(l) = state.latest(monotonic_ns()).filter(|l| l.fresh) {
            heard = Instant::now();
            let s = l.sample;
            if s.scan_id == scan_id {
                let stage = ScanStage::from_u8(s.stage).unwrap_or(ScanStage::Idle);
                let line = format!(
                    "{:>6.1} s  {} view {}/{}  {}",
                    s.elapsed_s,
                    stage.name(),
                    s.view,
                    s.views,
                    s.message.as_str()
                );
                if line != last {
                    println!("{line}");
                    last = line;
                }
                match stage {
                    ScanStage::Done => {
                        if let Some(list) = latest(ipc)?.filter(|l| l.scan_id == scan_id) {
                            print!("{}", describe(&list));
                        }
                        return Ok(true);
                    }
                    ScanStage::Failed | ScanStage::Cancelled => return Ok(false),
                    _ => {}
                }
            }
        }
        // The state comes at 2 Hz: five silent seconds mean the autoscan went away.
        if heard.elapsed() > Duration::from_secs(5) {
            return Err(anyhow!(
                "hmctr-autoscan stopped publishing its state during scan {scan_id} (did it crash?)"
            ));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[derive(Subcommand)]
pub enum ModelCmd {
    /// Insert parts of the temporary list (by id, from `hmctl scan parts`) into the master
    /// part list: all of them, or none if one collides with a part already there.
    Accept {
        /// Part ids from `hmctl scan parts`.
        #[arg(required = true)]
        ids: Vec<u32>,
        /// The scan the ids are from (default: the latest).
        #[arg(long)]
        scan: Option<u64>,
    },
}

/// The latest temporary part list, if any scan has published one.
fn latest(ipc: &Ipc) -> anyhow::Result<Option<PartList>> {
    let mut sub = ipc.subscriber::<PartList>()?;
    // Latched: a published list arrives at once; give a loaded machine a moment.
    let deadline = Instant::now() + Duration::from_millis(500);
    loop {
        if let Some(l) = sub.latest(monotonic_ns()) {
            return Ok(Some(l.sample).filter(|s| s.scan_id != 0));
        }
        if Instant::now() > deadline {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The list as the operator reads it, one line per part.
pub fn describe(list: &PartList) -> String {
    let n = (list.count as usize).min(MAX_PARTS);
    let mut out = format!("scan {}: {n} parts found\n", list.scan_id);
    for (id, p) in list.parts[..n].iter().enumerate() {
        let line = match hmctr_parts::Part::from_sample(p) {
            Ok(part) => format!("{part}"),
            Err(e) => format!("(unreadable: {e})"),
        };
        out += &format!("{id:>3}  {line}  score {:.2}\n", p.score);
    }
    out
}

pub fn scan(ipc: &Ipc, cmd: ScanCmd) -> anyhow::Result<bool> {
    let simple = |kind: AutoscanControlKind| AutoscanRequest {
        kind: kind as u8,
        ..Default::default()
    };
    match cmd {
        ScanCmd::Start {
            views,
            roi,
            part,
            no_wait,
        } => {
            let mut r = simple(AutoscanControlKind::Start);
            if views.len() / 2 > MAX_SCAN_VIEWS {
                return Err(anyhow!("at most {MAX_SCAN_VIEWS} views"));
            }
            for (slot, v) in r.views.iter_mut().zip(views.chunks(2)) {
                *slot = [v[0].to_radians(), v[1].to_radians()];
            }
            r.view_count = (views.len() / 2) as u32;
            if let [x, y, w, h] = roi[..] {
                r.roi = [x, y, w, h];
            }
            r.part_kind = match &part[..] {
                [kind, size] => {
                    let kind = hmctr_parts::PartKind::parse(kind)?;
                    let inches: f64 = size
                        .trim_end_matches("in")
                        .parse()
                        .map_err(|_| anyhow!("part size {size:?}: nominal inches"))?;
                    let size = hmctr_parts::NominalSize::from_inches(inches)?;
                    hmctr_parts::Catalogue::index(kind, size, hmctr_parts::Schedule::Sch40)
                }
                _ => u32::MAX,
            };
            let a = ask(ipc, r)?;
            println!(
                "{}{}",
                if a.accepted == 1 { "" } else { "refused: " },
                a.message.as_str()
            );
            if a.accepted != 1 {
                return Ok(false);
            }
            if no_wait {
                return Ok(true);
            }
            follow(ipc, a.scan_id)
        }
        ScanCmd::Status => {
            let a = ask(ipc, simple(AutoscanControlKind::Status))?;
            println!("{}", a.message.as_str());
            Ok(a.accepted == 1)
        }
        ScanCmd::Cancel => {
            let a = ask(ipc, simple(AutoscanControlKind::Cancel))?;
            println!(
                "{}{}",
                if a.accepted == 1 { "" } else { "refused: " },
                a.message.as_str()
            );
            Ok(a.accepted == 1)
        }
        ScanCmd::Parts => match latest(ipc)? {
            Some(list) => {
                print!("{}", describe(&list));
                Ok(true)
            }
            None => {
                println!("no scan has published a part list (is hmctr-autoscan running?)");
                Ok(false)
            }
        },
    }
}

pub fn model(ipc: &Ipc, cmd: ModelCmd) -> anyhow::Result<bool> {
    match cmd {
        ModelCmd::Accept { ids, scan } => {
            let scan_id = match scan {
                Some(s) => s,
                None => latest(ipc)?
                    .map(|l| l.scan_id)
                    .ok_or_else(|| anyhow!("no scan has published a part list to accept from"))?,
            };
            let mut mask = 0u32;
            for id in ids {
                if id as usize >= MAX_PARTS {
                    return Err(anyhow!(
                        "part id {id}: a scan lists at most {MAX_PARTS} parts"
                    ));
                }
                mask |= 1 << id;
            }
            let r = SensorHeadRequest {
                kind: HeadControlKind::Accept as u8,
                scan_id,
                part_mask: mask,
                ..Default::default()
            };
            let (a, body) = crate::head::ask(ipc, r, Duration::from_secs(5))?;
            let verdict = if a.accepted == 1 { "" } else { "refused: " };
            println!("{verdict}{}", a.message.as_str());
            if !body.is_empty() {
                println!("{body}");
            }
            Ok(a.accepted == 1)
        }
    }
}
