//! `hmctl scan parts` and `hmctl model accept`: the autoscan's temporary part list (the
//! latched `hmctr/autoscan/parts`, seed 4.2.2's temporary C-list) and the operator's accept of
//! its parts into the master part list (Accept on `hmctr/sensor_head/control`).

use std::time::{Duration, Instant};

use anyhow::anyhow;
use clap::Subcommand;
use hmctr_ipc::Ipc;
use shared_types::{monotonic_ns, HeadControlKind, PartList, SensorHeadRequest, MAX_PARTS};

#[derive(Subcommand)]
pub enum ScanCmd {
    /// The temporary part list of the latest scan: id, part, score.
    Parts,
}

#[derive(Subcommand)]
pub enum ModelCmd {
    /// Insert parts of the temporary list (by id, from `hmctl scan parts`) into the master
    /// part list: all of them, or none if one collides with a part already there.
    Accept {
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
    match cmd {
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
