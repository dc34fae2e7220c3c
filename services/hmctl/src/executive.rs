//! Talking to the executive over `hmctr/executive/control`.

use std::path::Path;
use std::time::Duration;

use hmctr_ipc::Ipc;
use shared_types::{
    request_flag, ControlKind, ExecutiveControl, ExecutiveReply, ExecutiveRequest, RequestSource,
    Stimulus, Text, PLAN_TEXT_MAX,
};

fn ask(ipc: &Ipc, mut r: ExecutiveRequest) -> Result<ExecutiveReply, String> {
    r.source = RequestSource::Hmctl as u8;
    let mut client = ipc
        .client::<ExecutiveControl>()
        .map_err(|e| e.to_string())?;
    client
        .request(r, Duration::from_secs(2))
        .map_err(|e| match e {
            hmctr_ipc::RequestError::NoServer(_) | hmctr_ipc::RequestError::Timeout(..) => {
                format!("{e}. Is hmctr-executive running? (`hmctl up` starts the simulated lab)")
            }
            e => e.to_string(),
        })
}

/// Sends a stimulus and prints the answer; Ok(false) when refused.
pub fn stimulus(ipc: &Ipc, s: Stimulus) -> Result<bool, String> {
    let a = ask(
        ipc,
        ExecutiveRequest {
            kind: ControlKind::Stimulus as u8,
            stimulus: s as u8,
            ..Default::default()
        },
    )?;
    let verdict = if a.accepted == 1 {
        "accepted"
    } else {
        "refused"
    };
    println!(
        "{}: {verdict}: {}",
        s.name().to_uppercase(),
        a.message.as_str()
    );
    Ok(a.accepted == 1)
}

/// Checks (and with `load`, loads) a plan file; prints the per-step report.
pub fn plan(ipc: &Ipc, file: &Path, legacy: bool, load: bool) -> Result<bool, String> {
    let text = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    if text.len() > PLAN_TEXT_MAX {
        return Err(format!(
            "{}: {} bytes, the most a request carries is {PLAN_TEXT_MAX}",
            file.display(),
            text.len()
        ));
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let a = ask(
        ipc,
        ExecutiveRequest {
            kind: if load {
                ControlKind::LoadPlan
            } else {
                ControlKind::CheckPlan
            } as u8,
            text: Text::new(&text),
            name: Text::new(&name),
            flags: if legacy {
                request_flag::LEGACY_TYPOS
            } else {
                0
            },
            ..Default::default()
        },
    )?;
    if !a.body.as_str().is_empty() {
        println!("{}", a.body.as_str());
    }
    println!("{}", a.message.as_str());
    Ok(a.accepted == 1)
}

/// Prints the executive's answer to a show/status request.
pub fn show(ipc: &Ipc, kind: ControlKind) -> Result<bool, String> {
    let a = ask(
        ipc,
        ExecutiveRequest {
            kind: kind as u8,
            ..Default::default()
        },
    )?;
    println!("{}", a.message.as_str());
    if !a.body.as_str().is_empty() {
        println!("{}", a.body.as_str());
    }
    Ok(a.accepted == 1)
}
