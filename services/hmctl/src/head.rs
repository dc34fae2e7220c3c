//! `hmctl head …`: the sensor head over `hmctr/sensor_head/control` (and its state topic).
//! Degrees and millimetres here; the service speaks SI.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use clap::Subcommand;
use hmctr_ipc::Ipc;
use shared_types::{
    monotonic_ns, HeadControlKind, ModelPartKind, RequestSource, SensorHeadControl,
    SensorHeadReply, SensorHeadRequest, SensorHeadState, Text, TextAssembly, HEAD_PATH_MAX,
};

#[derive(Subcommand)]
pub enum HeadCmd {
    /// Pan/tilt, range and spot (from hmctr/sensor_head/state), link health, calibration,
    /// marks and parts.
    Status,
    /// Point the head (degrees; positive pan looks left, positive tilt up).
    Point {
        /// Pan, degrees (positive looks left).
        #[arg(allow_negative_numbers = true)]
        pan_deg: f64,
        /// Tilt, degrees (positive looks up).
        #[arg(allow_negative_numbers = true)]
        tilt_deg: f64,
    },
    /// Aim the laser at a world point (mm), with the calibrated geometry.
    Aim {
        /// World x, mm.
        #[arg(allow_negative_numbers = true)]
        x_mm: f64,
        /// World y, mm.
        #[arg(allow_negative_numbers = true)]
        y_mm: f64,
        /// World z, mm.
        #[arg(allow_negative_numbers = true)]
        z_mm: f64,
    },
    /// One fresh range reading and its spot.
    Range,
    /// Record the spot the laser is on for the modeler (a pipe needs its two ends; a tee run
    /// end, run end, branch end; an elbow end, bend, end).
    Mark,
    /// Forget the marked spots.
    Clear,
    /// Model a part from the marked spots and add it to the master part list:
    /// KIND pipe|tee|elbow90|elbow45, SIZE nominal inches (1, 2, 2.5, 3, 4; "3in" too).
    Model {
        /// pipe, tee, elbow90 or elbow45.
        kind: String,
        /// Nominal size, inches: 1, 2, 2.5, 3, 4 ("3in" too).
        size: String,
        /// Pipe schedule.
        #[arg(long, default_value_t = 40)]
        schedule: u8,
    },
    /// The master part list (model file format).
    Parts,
    /// Save the master part list to a model file (a relative path is from here).
    Save {
        /// The model file to write.
        file: String,
    },
    /// Load a model file (a relative path is from here); it replaces the list only if all of
    /// it is good.
    Load {
        /// The model file to read.
        file: String,
    },
    /// Run the calibration procedure (about a minute) and store the result.
    Calibrate,
}

/// `file` as an absolute path, a relative one taken from the working directory.
fn from_here(file: &str) -> anyhow::Result<String> {
    let p = std::path::Path::new(file);
    if p.is_absolute() {
        return Ok(file.to_string());
    }
    let here = std::env::current_dir()
        .map_err(|e| anyhow!("{file}: cannot tell the working directory: {e}"))?;
    Ok(here.join(p).to_string_lossy().into_owned())
}

/// Sends `r` and returns the reply with its whole body (a long one, such as a big part list,
/// is fetched part by part).
pub(crate) fn ask(
    ipc: &Ipc,
    mut r: SensorHeadRequest,
    timeout: Duration,
) -> anyhow::Result<(SensorHeadReply, String)> {
    r.source = RequestSource::Hmctl as u8;
    let mut client = ipc.client::<SensorHeadControl>()?;
    let mut send = |r: SensorHeadRequest, timeout: Duration| {
        client.request(r, timeout).map_err(|e| match e {
            hmctr_ipc::RequestError::NoServer(_) | hmctr_ipc::RequestError::Timeout(..) => {
                anyhow!("{e}. Is hmctr-sensor-head running?")
            }
            e => anyhow!(e),
        })
    };
    let first = send(r, timeout)?;
    let broken = |e: &dyn std::fmt::Display| anyhow!("the sensor head's reply came apart: {e}");
    let mut body = TextAssembly::start(&first.body).map_err(|e| broken(&e))?;
    for k in 1..first.body.count() {
        let part = send(
            SensorHeadRequest {
                reply_id: first.body.transfer_id,
                reply_part: k,
                source: RequestSource::Hmctl as u8,
                ..request(HeadControlKind::ReplyPart)
            },
            Duration::from_secs(5),
        )?;
        if part.accepted != 1 {
            return Err(broken(&part.message.as_str()));
        }
        body.push(&part.body).map_err(|e| broken(&e))?;
    }
    Ok((first, body.into_text()))
}

fn request(kind: HeadControlKind) -> SensorHeadRequest {
    SensorHeadRequest {
        kind: kind as u8,
        ..Default::default()
    }
}

/// "3", "3in", "3\"", "2.5", "2-1/2", "2½" → inches.
fn parse_size(s: &str) -> anyhow::Result<f64> {
    let t = s
        .trim()
        .trim_end_matches("in")
        .trim_end_matches('"')
        .replace("-1/2", ".5")
        .replace('½', ".5");
    t.parse::<f64>()
        .map_err(|_| anyhow!("size {s:?}: give the nominal size in inches (1, 2, 2.5, 3, 4)"))
}

fn part_kind(s: &str) -> anyhow::Result<ModelPartKind> {
    match s.to_ascii_lowercase().as_str() {
        "pipe" => Ok(ModelPartKind::Pipe),
        "tee" => Ok(ModelPartKind::Tee),
        "elbow90" | "elbow" => Ok(ModelPartKind::Elbow90),
        "elbow45" => Ok(ModelPartKind::Elbow45),
        other => Err(anyhow!(
            "part kind {other:?}: one of pipe, tee, elbow90, elbow45"
        )),
    }
}

fn mm(v: &[f64; 3]) -> String {
    format!(
        "({:.1}, {:.1}, {:.1}) mm",
        v[0] * 1e3,
        v[1] * 1e3,
        v[2] * 1e3
    )
}

/// Prints the newest state sample, or says there is none.
fn print_state(ipc: &Ipc) -> anyhow::Result<()> {
    let mut sub = ipc.subscriber::<SensorHeadState>()?;
    let deadline = Instant::now() + Duration::from_secs(1);
    loop {
        if let Some(l) = sub.latest(monotonic_ns()) {
            let s = l.sample;
            let health = |h: u8| if h == 1 { "healthy" } else { "NOT ANSWERING" };
            println!(
                "state (age {:.0} ms): pan {:.3} deg, tilt {:.3} deg; PTU {}, LRF {}",
                l.age_ns as f64 / 1e6,
                s.pan.to_degrees(),
                s.tilt.to_degrees(),
                health(s.ptu_healthy),
                health(s.lrf_healthy)
            );
            if s.range_valid == 1 {
                println!("  range {:.1} mm, spot {}", s.range * 1e3, mm(&s.spot));
            } else {
                println!("  no range");
            }
            return Ok(());
        }
        if Instant::now() > deadline {
            println!("state: no hmctr/sensor_head/state sample within 1 s");
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs one `hmctl head` command; Ok(false) when the service refused it.
pub fn run(ipc: &Ipc, cmd: HeadCmd) -> anyhow::Result<bool> {
    // The service has its own working directory: a relative path is the caller's (issue #17:
    // `hmctl head load config/models/mockup.model` from the checkout was refused).
    let cmd = match cmd {
        HeadCmd::Save { file } => HeadCmd::Save {
            file: from_here(&file)?,
        },
        HeadCmd::Load { file } => HeadCmd::Load {
            file: from_here(&file)?,
        },
        other => other,
    };
    const SHORT: Duration = Duration::from_secs(5);
    let (r, timeout) = match cmd {
        HeadCmd::Status => {
            print_state(ipc)?;
            (request(HeadControlKind::Status), SHORT)
        }
        HeadCmd::Point { pan_deg, tilt_deg } => (
            SensorHeadRequest {
                values: [pan_deg.to_radians(), tilt_deg.to_radians(), 0.0],
                ..request(HeadControlKind::Point)
            },
            Duration::from_secs(40),
        ),
        HeadCmd::Aim { x_mm, y_mm, z_mm } => (
            SensorHeadRequest {
                values: [x_mm * 1e-3, y_mm * 1e-3, z_mm * 1e-3],
                ..request(HeadControlKind::Aim)
            },
            Duration::from_secs(40),
        ),
        HeadCmd::Range => (request(HeadControlKind::Range), SHORT),
        HeadCmd::Mark => (request(HeadControlKind::Mark), SHORT),
        HeadCmd::Clear => (request(HeadControlKind::ClearMarks), SHORT),
        HeadCmd::Model {
            kind,
            size,
            schedule,
        } => (
            SensorHeadRequest {
                part_kind: part_kind(&kind)? as u8,
                nominal_size_in: parse_size(&size)?,
                schedule,
                ..request(HeadControlKind::Model)
            },
            SHORT,
        ),
        HeadCmd::Parts => (request(HeadControlKind::Parts), SHORT),
        HeadCmd::Save { file } | HeadCmd::Load { file } if file.len() > HEAD_PATH_MAX => {
            return Err(anyhow!(
                "{file}: the path is {} bytes, at most {HEAD_PATH_MAX} fit in a request",
                file.len()
            ))
        }
        HeadCmd::Save { file } => (
            SensorHeadRequest {
                path: Text::new(&file),
                ..request(HeadControlKind::Save)
            },
            SHORT,
        ),
        HeadCmd::Load { file } => (
            SensorHeadRequest {
                path: Text::new(&file),
                ..request(HeadControlKind::Load)
            },
            SHORT,
        ),
        HeadCmd::Calibrate => (
            request(HeadControlKind::Calibrate),
            Duration::from_secs(900),
        ),
    };
    let kind = HeadControlKind::from_u8(r.kind);
    let (a, body) = ask(ipc, r, timeout)?;
    let list = matches!(kind, Some(HeadControlKind::Parts | HeadControlKind::Status));
    if list && !body.is_empty() {
        print!("{body}");
    }
    println!(
        "{}{}",
        if a.accepted == 1 { "" } else { "refused: " },
        a.message.as_str()
    );
    if !list && !body.is_empty() {
        println!("{body}");
    }
    Ok(a.accepted == 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_kinds() {
        assert_eq!(parse_size("3").unwrap(), 3.0);
        assert_eq!(parse_size("3in").unwrap(), 3.0);
        assert_eq!(parse_size("2-1/2").unwrap(), 2.5);
        assert_eq!(parse_size("2½\"").unwrap(), 2.5);
        assert!(parse_size("big")
            .unwrap_err()
            .to_string()
            .contains("inches"));
        assert_eq!(part_kind("Pipe").unwrap(), ModelPartKind::Pipe);
        assert_eq!(part_kind("elbow45").unwrap(), ModelPartKind::Elbow45);
        assert!(part_kind("flange")
            .unwrap_err()
            .to_string()
            .contains("flange"));
    }
}
