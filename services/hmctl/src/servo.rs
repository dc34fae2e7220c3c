//! Talking to the servo: its state, e-stop and reset, and a stand-in executive that runs one
//! joint-space segment (until the executive service exists).

use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::Ipc;
use shared_types::{
    monotonic_ns, ControllerMode, EstopAction, EstopRequest, EstopSource, ExecutiveMode, FsmState,
    MotionState, Segment, ServoFaults, ServoState, Text,
};

/// Waits up to `timeout` for a servo state sample no older than 100 ms.
pub fn wait_state(ipc: &Ipc, timeout: Duration) -> anyhow::Result<ServoState> {
    let mut sub = ipc.subscriber::<ServoState>()?;
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(l) = sub.latest(monotonic_ns()) {
            if l.age_ns < 100_000_000 {
                return Ok(l.sample);
            }
        }
        if Instant::now() > deadline {
            return Err(anyhow!("no servo is running in this lab (no fresh hmctr/servo/state). Start the lab with `hmctl up`, or check `HMCTR_INSTANCE`."));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn deg(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{:7.2}", x.to_degrees()))
        .collect::<Vec<_>>()
        .join(" ")
}

fn fault_names(f: u32) -> String {
    let v: Vec<&str> = ServoFaults::from_bits_retain(f).names().collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(",")
    }
}

fn mode_name(m: u8) -> &'static str {
    ControllerMode::from_u8(m).map(|m| m.name()).unwrap_or("?")
}
fn motion_name(m: u8) -> &'static str {
    MotionState::from_u8(m).map(|m| m.name()).unwrap_or("?")
}

/// The servo's state as an operator reads it.
pub fn describe(s: &ServoState) -> String {
    format!(
        "servo: mode {} ({}), link {}, e-stop {}, faults {}\n  q      [deg] {}\n  q_cmd  [deg] {}\n  tool   [mm]  {:8.1} {:8.1} {:8.1}\n  segment {} progress {:5.1}% {}\n  timing: {} cycles, {} overruns, period error {:.1} µs (worst {:.1}), cycle {:.1} µs (worst {:.1})\n  counters: {} inputs rejected, {} bad frames, {} link losses",
        mode_name(s.mode),
        motion_name(s.motion),
        if s.link_healthy == 1 { "up" } else { "DOWN" },
        if s.estop_latched == 1 { "LATCHED" } else { "clear" },
        fault_names(s.faults),
        deg(&s.q),
        deg(&s.q_cmd),
        s.tool_position[0] * 1e3,
        s.tool_position[1] * 1e3,
        s.tool_position[2] * 1e3,
        crate::executive::short_segment(s.segment_id),
        s.segment_progress * 100.0,
        if s.segment_done == 1 { "done" } else { "" },
        s.timing.cycles,
        s.timing.overruns,
        s.timing.period_error_ns as f64 / 1e3,
        s.timing.worst_period_error_ns as f64 / 1e3,
        s.timing.cycle_ns as f64 / 1e3,
        s.timing.worst_cycle_ns as f64 / 1e3,
        s.rejected_inputs,
        s.bad_frames,
        s.link_losses,
    )
}

/// Sends an e-stop request (or a reset) straight to the servo.
pub fn estop(ipc: &Ipc, action: EstopAction, reason: &str) -> anyhow::Result<()> {
    let mut p = ipc.publisher::<EstopRequest>()?;
    // A subscriber that connects late would miss it; give the servo's connection a moment.
    std::thread::sleep(Duration::from_millis(50));
    p.publish(EstopRequest {
        action: action as u8,
        source: EstopSource::Hmctl as u8,
        reason: Text::new(reason),
        ..Default::default()
    })
    .map_err(|e| anyhow!("send e-stop request: {e:?}"))?;
    std::thread::sleep(Duration::from_millis(50));
    Ok(())
}

/// Progress of a segment run, for reports.
#[derive(Debug, Default, Clone, Copy)]
pub struct SegmentRun {
    pub elapsed: Duration,
    pub worst_tracking_rad: f64,
    pub final_error_rad: f64,
    pub overruns: u64,
    pub done: bool,
}

/// Runs one joint-space segment as the executive would: TRAJ mode with a heartbeat, the
/// segment latched, until the servo reports it done (or `timeout`). Ends in PAUSE.
pub fn run_segment(
    ipc: &Ipc,
    segment_id: u64,
    q_goal: [f64; 6],
    duration_s: f64,
    timeout: Duration,
    report: &mut dyn FnMut(&ServoState),
) -> anyhow::Result<SegmentRun> {
    let mut mode = ipc.publisher::<ExecutiveMode>()?;
    let mut seg = ipc.publisher::<Segment>()?;
    let mut state = ipc.subscriber::<ServoState>()?;
    let traj = ExecutiveMode {
        segment_id,
        controller_mode: ControllerMode::Traj as u8,
        fsm_state: FsmState::Autoexec as u8,
        ..Default::default()
    };
    seg.publish(Segment {
        segment_id,
        q_goal,
        duration_s,
        gripper: 0.7,
        ..Default::default()
    })
    .map_err(|e| anyhow!("{e:?}"))?;
    let start = Instant::now();
    let mut run = SegmentRun::default();
    let mut first_overruns = None;
    let mut last_beat = Instant::now() - Duration::from_secs(1);
    let mut last_report = Instant::now() - Duration::from_secs(1);
    while start.elapsed() < timeout {
        if last_beat.elapsed() >= Duration::from_millis(50) {
            mode.publish(traj).map_err(|e| anyhow!("{e:?}"))?;
            last_beat = Instant::now();
        }
        if let Some(l) = state.latest(monotonic_ns()).filter(|l| l.fresh) {
            let s = l.sample;
            let o = *first_overruns.get_or_insert(s.timing.overruns);
            run.overruns = s.timing.overruns - o;
            if s.segment_id == segment_id {
                let track =
                    s.q.iter()
                        .zip(&s.q_cmd)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                run.worst_tracking_rad = run.worst_tracking_rad.max(track);
                run.final_error_rad =
                    s.q.iter()
                        .zip(&q_goal)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                if last_report.elapsed() >= Duration::from_millis(500) {
                    report(&s);
                    last_report = Instant::now();
                }
                if s.segment_done == 1 {
                    report(&s);
                    run.done = true;
                    break;
                }
            }
            if s.estop_latched == 1 {
                break;
            }
            if ServoFaults::from_bits_retain(s.faults).contains(ServoFaults::NOT_ARMED)
                && s.link_healthy == 1
            {
                // A link glitch interrupted the move: acknowledge with PAUSE, then continue.
                let pause = ExecutiveMode {
                    controller_mode: ControllerMode::Pause as u8,
                    ..traj
                };
                mode.publish(pause).map_err(|e| anyhow!("{e:?}"))?;
                std::thread::sleep(Duration::from_millis(5));
                mode.publish(traj).map_err(|e| anyhow!("{e:?}"))?;
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    run.elapsed = start.elapsed();
    let pause = ExecutiveMode {
        controller_mode: ControllerMode::Pause as u8,
        fsm_state: FsmState::Idle as u8,
        ..Default::default()
    };
    let _ = mode.publish(pause);
    std::thread::sleep(Duration::from_millis(20));
    Ok(run)
}
