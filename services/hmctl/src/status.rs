//! `hmctl status` / `watch`: every service of the lab — alive or not (its iceoryx2 node), the
//! age of its last sample, and what it says: servo mode, loop timing, faults and the arm
//! link; the executive's FSM, subchain, plan and step; the mini-master link; the assist
//! phase; the sensor head's devices; the autoscan's scan.
//!
//! A service that is down (the servo or the executive not running, or any other that ran in
//! this lab and was killed or crashed: [`hmctr_ipc::liveness`]) is named first, one `DOWN:`
//! line each, and makes the lab degraded. One that never ran here is only absent.
//!
//! `--json` is these report structs through serde_json: a non-finite number becomes `null`,
//! every string is escaped, and every key with a unit names it (`age_ms`, `q_rad`,
//! `tool_position_m`).

use std::time::{Duration, Instant};

use anyhow::anyhow;
use hmctr_ipc::liveness::{self, Census, Process};
use hmctr_ipc::{Ipc, NodeLiveness, TopicSubscriber};
use serde::{Serialize, Serializer};
use shared_types::*;

use crate::executive::{function_names, ExecutiveStatus};

/// One service's line.
#[derive(Debug, Clone, Serialize)]
pub struct Service {
    #[serde(skip)]
    pub name: &'static str,
    /// Its process.
    #[serde(skip)]
    pub process: Process,
    /// Its iceoryx2 node is there and its process alive.
    pub alive: bool,
    /// Not running although the lab depends on it (see the module doc).
    pub down: bool,
    /// It ran in this lab and did not stop by itself (so, down: it was killed or crashed).
    #[serde(skip)]
    pub registered: bool,
    /// Age of its last sample, ms (None: nothing received).
    pub age_ms: Option<f64>,
    /// Whether this service is needed for the arm (servo, executive); others only degrade.
    pub essential: bool,
    /// One-line summary of what it reports.
    #[serde(skip)]
    pub text: String,
    /// Something is wrong although it runs (a link down, a fault).
    pub trouble: Option<String>,
    /// What it reports, as data (None: nothing received).
    pub state: Option<ServiceState>,
}

/// What one service reports.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum ServiceState {
    Servo(ServoSummary),
    Executive(Box<ExecutiveState>),
    Master(MasterSummary),
    Assist(AssistSummary),
    Head(HeadSummary),
    Autoscan(AutoscanSummary),
}

#[derive(Debug, Clone, Serialize)]
pub struct ServoSummary {
    pub mode: &'static str,
    pub motion: &'static str,
    pub link_healthy: bool,
    pub estop_latched: bool,
    pub faults: Vec<&'static str>,
    pub overruns: u64,
    /// Inputs rejected since start, and per second while the status looked.
    pub rejected_inputs: u64,
    pub rejected_per_s: f64,
    /// The kind of the last one ([`Rejection`] name).
    pub last_rejection: &'static str,
}

/// The servo's rejected inputs per second between two of its samples (0 when they are too
/// close to tell).
fn rejection_rate(first: &ServoState, last: &ServoState) -> f64 {
    let dt = last.stamp_ns.saturating_sub(first.stamp_ns) as f64 * 1e-9;
    if dt < 0.05 {
        return 0.0;
    }
    last.rejected_inputs.saturating_sub(first.rejected_inputs) as f64 / dt
}

/// The executive: what it publishes on `hmctr/executive/mode`, and its answer to a status
/// request (None when it did not answer).
#[derive(Debug, Clone, Serialize)]
pub struct ExecutiveState {
    pub fsm: &'static str,
    pub subchain: &'static str,
    pub controller_mode: &'static str,
    pub plan_step: Option<u32>,
    pub segment_id: Option<u64>,
    pub status: Option<ExecutiveStatus>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MasterSummary {
    pub link_healthy: bool,
    pub bad_frames: u64,
    pub freeze: bool,
    /// Samples whose twist the reader scaled down to its limit, since start.
    pub twists_clipped: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct AssistSummary {
    pub phase: &'static str,
    /// What the phase waits for, as the operator reads it: `ALIGN pitch 7.3° > 3.4°`.
    pub progress: String,
    /// `Distance` (m), `Roll`, `Pitch`, `Yaw` (rad), or `None`.
    pub phase_axis: &'static str,
    /// The error on that axis and the accuracy that ends the phase, in its unit.
    pub phase_error: f64,
    pub phase_tolerance: f64,
    pub active: Vec<&'static str>,
    /// Per-axis scales in the constraint frame `[x, y, z, rx, ry, rz]`.
    pub scales: [f64; 6],
}

#[derive(Debug, Clone, Serialize)]
pub struct HeadSummary {
    pub pan_rad: f64,
    pub tilt_rad: f64,
    pub ptu_healthy: bool,
    pub lrf_healthy: bool,
    /// None: no return.
    pub range_m: Option<f64>,
    pub spot_m: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize)]
pub struct AutoscanSummary {
    /// The current or last scan (None: none since it started).
    pub scan_id: Option<u64>,
    pub stage: &'static str,
    pub parts_found: u32,
}

/// Loop timing of the servo's cycle.
#[derive(Debug, Clone, Serialize)]
pub struct TimingReport {
    pub cycles: u64,
    pub overruns: u64,
    pub period_error_ns: i64,
    pub worst_period_error_ns: i64,
    pub cycle_ns: u64,
    pub worst_cycle_ns: u64,
}

/// The servo's detail, as data.
#[derive(Debug, Clone, Serialize)]
pub struct ServoReport {
    pub mode: &'static str,
    pub motion: &'static str,
    pub link_healthy: bool,
    pub estop_latched: bool,
    pub faults: Vec<&'static str>,
    pub q_rad: [f64; 6],
    pub qd_rad_s: [f64; 6],
    pub q_cmd_rad: [f64; 6],
    pub tool_position_m: [f64; 3],
    /// Quaternion `[x, y, z, w]`.
    pub tool_orientation_xyzw: [f64; 4],
    /// At the F/T sensor, `[fx, fy, fz]` N and `[mx, my, mz]` N·m.
    pub wrench_n_nm: [f64; 6],
    /// Gripper opening, 0 closed … 1 open.
    pub gripper_fraction: f64,
    pub segment_id: u64,
    /// Progress of that segment, 0 … 1.
    pub segment_progress_fraction: f64,
    pub segment_done: bool,
    /// Resolved-rate singularity scale, 0 … 1 (1 = far from singular).
    pub singularity_scale: f64,
    pub timing: TimingReport,
    pub rejected_inputs: u64,
    pub bad_frames: u64,
}

impl ServoReport {
    pub fn from_state(s: &ServoState) -> ServoReport {
        let t = &s.timing;
        ServoReport {
            mode: name_of(s.mode, ControllerMode::from_u8, |m| m.name()),
            motion: name_of(s.motion, MotionState::from_u8, |m| m.name()),
            link_healthy: s.link_healthy == 1,
            estop_latched: s.estop_latched == 1,
            faults: ServoFaults::from_bits_retain(s.faults).names().collect(),
            q_rad: s.q,
            qd_rad_s: s.qd,
            q_cmd_rad: s.q_cmd,
            tool_position_m: s.tool_position,
            tool_orientation_xyzw: s.tool_orientation,
            wrench_n_nm: s.wrench,
            gripper_fraction: s.gripper,
            segment_id: s.segment_id,
            segment_progress_fraction: s.segment_progress,
            segment_done: s.segment_done == 1,
            singularity_scale: s.singularity_scale,
            timing: TimingReport {
                cycles: t.cycles,
                overruns: t.overruns,
                period_error_ns: t.period_error_ns,
                worst_period_error_ns: t.worst_period_error_ns,
                cycle_ns: t.cycle_ns,
                worst_cycle_ns: t.worst_cycle_ns,
            },
            rejected_inputs: s.rejected_inputs,
            bad_frames: s.bad_frames,
        }
    }
}

/// The whole lab.
pub struct Report {
    pub services: Vec<Service>,
    pub servo: Option<ServoState>,
}

impl Report {
    /// A lab with nothing running in it: the essential services, not running.
    pub fn nothing() -> Report {
        let census = Census::default();
        Report {
            services: vec![
                servo_service(&census, None, 0.0),
                executive_service(&census, None, None),
            ],
            servo: None,
        }
    }
}

/// `hmctl status --json`: the report as one object.
#[derive(Serialize)]
struct JsonReport<'a> {
    healthy: bool,
    exit_code: u8,
    /// The services that are down, as the text's `DOWN:` lines.
    down: Vec<Down>,
    /// Keyed by service name, in the order of the text view.
    #[serde(serialize_with = "by_name")]
    services: &'a [Service],
    servo: Option<ServoReport>,
}

/// One service that is down.
#[derive(Serialize)]
struct Down {
    process: &'static str,
    service: &'static str,
    /// Age of its last sample, ms (None: none received).
    age_ms: Option<f64>,
    /// Why it counts as down.
    reason: String,
}

fn by_name<S: Serializer>(services: &&[Service], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(services.iter().map(|v| (v.name, v)))
}

impl Report {
    /// 0 healthy, 2 degraded (a service down, or one in trouble), 1 when no servo runs at all.
    pub fn exit_code(&self) -> u8 {
        if self.servo.is_none() {
            return 1;
        }
        let bad = self
            .services
            .iter()
            .any(|s| s.down || (s.alive && s.trouble.is_some()));
        if bad {
            2
        } else {
            0
        }
    }

    fn down(&self) -> Vec<Down> {
        self.services
            .iter()
            .filter(|s| s.down)
            .map(|s| {
                let sample = s.age_ms.map_or("no sample".to_string(), |a| {
                    format!("last sample {:.1} s ago", a / 1e3)
                });
                let how = if s.registered {
                    "; killed or crashed"
                } else {
                    ""
                };
                Down {
                    process: s.process.binary,
                    service: s.name,
                    age_ms: s.age_ms,
                    reason: format!("no node; {sample}{how}"),
                }
            })
            .collect()
    }

    pub fn text(&self) -> String {
        let mut out = String::new();
        for d in self.down() {
            out += &format!("DOWN: {} ({})\n", d.process, d.reason);
        }
        for s in &self.services {
            let age = s
                .age_ms
                .map_or("-".to_string(), |a| format!("{a:.0} ms ago"));
            let state = match (s.down, s.alive, &s.trouble) {
                (true, _, _) => "DOWN",
                (false, false, _) => "NOT RUNNING",
                (false, true, Some(_)) => "DEGRADED",
                (false, true, None) => "ok",
            };
            out += &format!("{:<12} {:<11} {:>11}  {}\n", s.name, state, age, s.text);
            if let (true, Some(t)) = (s.alive, &s.trouble) {
                out += &format!("{:<12} ! {t}\n", "");
            }
        }
        if let Some(s) = &self.servo {
            out += &format!("\n{}\n", crate::servo::describe(s));
        }
        out
    }

    /// One JSON object (serde_json: NaN and infinities become `null`, strings are escaped).
    pub fn json(&self) -> anyhow::Result<String> {
        serde_json::to_string(&JsonReport {
            healthy: self.exit_code() == 0,
            exit_code: self.exit_code(),
            down: self.down(),
            services: &self.services,
            servo: self.servo.as_ref().map(ServoReport::from_state),
        })
        .map_err(|e| anyhow!("cannot write the report as JSON: {e}"))
    }
}

/// The newest sample of `T` seen within `window`, and its age.
fn newest<T: Topic + Copy>(ipc: &Ipc, window: Duration) -> Option<(T, f64)> {
    let mut sub: TopicSubscriber<T> = ipc.subscriber().ok()?;
    let end = Instant::now() + window;
    let mut best = None;
    while Instant::now() < end {
        if let Some(l) = sub.latest(monotonic_ns()) {
            best = Some((l.sample, l.age_ns as f64 / 1e6));
            if l.fresh {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    best
}

/// The assist's phase and what it waits for: `ALIGN pitch 7.3° > 3.4°`.
fn assist_progress(t: &AssistedTwist) -> String {
    match (
        AssistPhase::from_u8(t.phase),
        PhaseAxis::from_u8(t.phase_axis),
    ) {
        (Some(phase), Some(axis)) => phase_progress(phase, axis, t.phase_error, t.phase_tolerance),
        _ => format!("phase {}?", t.phase),
    }
}

fn name_of<E: Copy>(
    v: u8,
    f: impl Fn(u8) -> Option<E>,
    n: impl Fn(E) -> &'static str,
) -> &'static str {
    f(v).map(n).unwrap_or("?")
}

/// The servo's line; `rate`, its rejected inputs per second while the status looked.
fn servo_service(census: &Census, servo: Option<(ServoState, f64)>, rate: f64) -> Service {
    let p = liveness::SERVO;
    let why = |s: &ServoState| Rejection::from_u8(s.last_rejection).unwrap_or(Rejection::None);
    Service {
        name: "servo",
        process: p,
        alive: census.alive(&p),
        down: census.is_down(&p, false),
        registered: census.registered(&p),
        age_ms: servo.map(|(_, a)| a),
        essential: true,
        text: servo.map_or("no state".into(), |(s, _)| {
            format!(
                "{} {}, arm link {}, {} overruns",
                ControllerMode::from_u8(s.mode).map_or("?", |m| m.name()),
                MotionState::from_u8(s.motion).map_or("?", |m| m.name()),
                if s.link_healthy == 1 { "up" } else { "DOWN" },
                s.timing.overruns
            )
        }),
        state: servo.map(|(s, _)| {
            ServiceState::Servo(ServoSummary {
                mode: name_of(s.mode, ControllerMode::from_u8, |m| m.name()),
                motion: name_of(s.motion, MotionState::from_u8, |m| m.name()),
                link_healthy: s.link_healthy == 1,
                estop_latched: s.estop_latched == 1,
                faults: ServoFaults::from_bits_retain(s.faults).names().collect(),
                overruns: s.timing.overruns,
                rejected_inputs: s.rejected_inputs,
                rejected_per_s: rate,
                last_rejection: why(&s).name(),
            })
        }),
        trouble: servo.and_then(|(s, _)| {
            if s.link_healthy == 0 {
                Some("the Titan II controller link is down".into())
            } else if s.estop_latched == 1 {
                Some("e-stop latched (`hmctl reset` clears it)".into())
            } else if rate > 0.0 {
                // A burst of rejected inputs: the arm holds instead of following (issue #17).
                Some(format!(
                    "rejecting inputs, {rate:.0}/s ({} in all); the last: {}",
                    s.rejected_inputs,
                    why(&s).describe()
                ))
            } else {
                None
            }
        }),
    }
}

/// The executive's line: its mode sample, and its answer to a status request.
fn executive_service(
    census: &Census,
    mode: Option<(ExecutiveMode, f64)>,
    status: Option<ExecutiveStatus>,
) -> Service {
    let p = liveness::EXECUTIVE;
    let plan = status
        .as_ref()
        .and_then(|s| s.plan.clone())
        .unwrap_or_else(|| "none".into());
    let step = match &status {
        Some(s) => s.step_text(),
        None => mode
            .filter(|(m, _)| m.plan_step != 0)
            .map_or("-".into(), |(m, _)| m.plan_step.to_string()),
    };
    Service {
        name: "executive",
        process: p,
        alive: census.alive(&p),
        down: census.is_down(&p, false),
        registered: census.registered(&p),
        age_ms: mode.map(|(_, a)| a),
        essential: true,
        text: mode.map_or("no mode".into(), |(m, _)| {
            format!(
                "{} / {}, wants {}, plan {plan} step {step}",
                name_of(m.fsm_state, FsmState::from_u8, |s| s.name()),
                name_of(m.subchain_state, SubchainState::from_u8, |s| s.name()),
                name_of(m.controller_mode, ControllerMode::from_u8, |s| s.name()),
            )
        }),
        state: mode.map(|(m, _)| {
            ServiceState::Executive(Box::new(ExecutiveState {
                fsm: name_of(m.fsm_state, FsmState::from_u8, |s| s.name()),
                subchain: name_of(m.subchain_state, SubchainState::from_u8, |s| s.name()),
                controller_mode: name_of(m.controller_mode, ControllerMode::from_u8, |s| s.name()),
                plan_step: Some(m.plan_step).filter(|n| *n != 0),
                segment_id: Some(m.segment_id).filter(|n| *n != 0),
                status,
            }))
        }),
        // The lab cannot move while the FSM is in ESTOP, even once the servo's latch is
        // reset (issue #17: status said "ok" after `hmctl reset`).
        trouble: mode
            .filter(|(m, _)| m.fsm_state == FsmState::Estop as u8)
            .map(|_| {
                "in ESTOP: after `hmctl reset` clears the servo's latch, `hmctl idle` lets the arm move again".to_string()
            }),
    }
}

/// Looks at the lab for about `window`.
pub fn gather(ipc: &Ipc, window: Duration) -> anyhow::Result<Report> {
    // The census first: a process killed a moment ago is down, though the lab may have
    // started it again by the end of the window. A second one after the samples: a process
    // that started during the window runs, with the sample it sent.
    let nodes = hmctr_ipc::nodes(ipc.instance())?;
    let inaccessible = nodes
        .iter()
        .filter(|n| n.state == NodeLiveness::Inaccessible)
        .count();
    let census = Census::new(&nodes, hmctr_ipc::members(ipc.instance())?);
    if inaccessible > 0 && !census.alive(&liveness::SERVO) {
        return Err(anyhow!(
            "{inaccessible} services of this lab belong to another user and cannot be read: \
             run hmctl as a member of the `hmctr` group (sudo usermod -aG hmctr $USER, then log in again)"
        ));
    }
    let started = Instant::now();
    let servo = newest::<ServoState>(ipc, window);
    let exec = newest::<ExecutiveMode>(ipc, window);
    let master = newest::<MasterState>(ipc, window);
    let twist = newest::<AssistedTwist>(ipc, window);
    let config = newest::<AssistConfig>(ipc, Duration::from_millis(20));
    let head = newest::<SensorHeadState>(ipc, window);
    let scan = newest::<AutoscanState>(ipc, window);
    // A second servo sample at least a fifth of a second after the first: the rate at which
    // it rejects inputs now.
    let servo_later = servo.and_then(|_| {
        std::thread::sleep(Duration::from_millis(200).saturating_sub(started.elapsed()));
        newest::<ServoState>(ipc, window)
    });
    let rate = match (servo, servo_later) {
        (Some((a, _)), Some((b, _))) => rejection_rate(&a, &b),
        _ => 0.0,
    };
    let servo = servo_later.or(servo);
    let later = Census::take(ipc.instance()).unwrap_or_default();
    let mut services = Vec::new();

    // Node liveness decides; a sample only says what the process last reported. (Alive in
    // the later census too: added to every service at the end.)
    let alive = |p: &Process| census.alive(p);
    let down = |p: &Process| census.is_down(p, false);

    services.push(servo_service(&census, servo, rate));

    let status = if alive(&liveness::EXECUTIVE) {
        crate::executive::status(ipc).ok()
    } else {
        None
    };
    services.push(executive_service(&census, exec, status));

    services.push(Service {
        name: "minimaster",
        process: liveness::MINIMASTER,
        alive: alive(&liveness::MINIMASTER),
        down: down(&liveness::MINIMASTER),
        registered: census.registered(&liveness::MINIMASTER),
        age_ms: master.map(|(_, a)| a),
        essential: false,
        text: master.map_or("no samples".into(), |(m, _)| {
            format!(
                "master link {}, {} bad frames, {} twists clipped to the limit{}",
                if m.link_healthy == 1 { "up" } else { "DOWN" },
                m.bad_frames,
                m.twists_clipped,
                if m.freeze == 1 { ", frozen" } else { "" }
            )
        }),
        state: master.map(|(m, _)| {
            ServiceState::Master(MasterSummary {
                link_healthy: m.link_healthy == 1,
                bad_frames: m.bad_frames,
                freeze: m.freeze == 1,
                twists_clipped: m.twists_clipped,
            })
        }),
        trouble: master.and_then(|(m, _)| {
            (m.link_healthy == 0).then(|| "the mini-master does not answer".to_string())
        }),
    });

    services.push(Service {
        name: "assist",
        process: liveness::ASSIST,
        alive: alive(&liveness::ASSIST),
        down: down(&liveness::ASSIST),
        registered: census.registered(&liveness::ASSIST),
        age_ms: twist.map(|(_, a)| a),
        essential: false,
        text: match twist {
            Some((t, _)) => format!(
                "{}, functions {}",
                assist_progress(&t),
                assist_fn::names(t.active)
            ),
            None => format!(
                "no twists (definition {})",
                assist_fn::names(config.map_or(0, |(c, _)| c.functions))
            ),
        },
        state: twist.map(|(t, _)| {
            ServiceState::Assist(AssistSummary {
                phase: name_of(t.phase, AssistPhase::from_u8, |p| p.name()),
                progress: assist_progress(&t),
                phase_axis: name_of(t.phase_axis, PhaseAxis::from_u8, |a| a.name()),
                phase_error: t.phase_error,
                phase_tolerance: t.phase_tolerance,
                active: function_names(t.active),
                scales: t.scales,
            })
        }),
        trouble: None,
    });

    services.push(Service {
        name: "sensor-head",
        process: liveness::SENSOR_HEAD,
        alive: alive(&liveness::SENSOR_HEAD),
        down: down(&liveness::SENSOR_HEAD),
        registered: census.registered(&liveness::SENSOR_HEAD),
        age_ms: head.map(|(_, a)| a),
        essential: false,
        text: head.map_or("no state".into(), |(h, _)| {
            format!(
                "pan {:.2}° tilt {:.2}°, PTU {}, LRF {}{}",
                h.pan.to_degrees(),
                h.tilt.to_degrees(),
                if h.ptu_healthy == 1 { "up" } else { "DOWN" },
                if h.lrf_healthy == 1 { "up" } else { "DOWN" },
                if h.range_valid == 1 {
                    format!(", range {:.1} mm", h.range * 1e3)
                } else {
                    String::new()
                }
            )
        }),
        state: head.map(|(h, _)| {
            ServiceState::Head(HeadSummary {
                pan_rad: h.pan,
                tilt_rad: h.tilt,
                ptu_healthy: h.ptu_healthy == 1,
                lrf_healthy: h.lrf_healthy == 1,
                range_m: (h.range_valid == 1).then_some(h.range),
                spot_m: (h.range_valid == 1).then_some(h.spot),
            })
        }),
        trouble: head.and_then(|(h, _)| match (h.ptu_healthy, h.lrf_healthy) {
            (1, 1) => None,
            (0, 1) => Some("the pan/tilt unit does not answer".into()),
            (1, _) => Some("the laser range finder does not answer".into()),
            _ => Some("neither the pan/tilt unit nor the range finder answers".into()),
        }),
    });

    let stage = |s: &AutoscanState| name_of(s.stage, ScanStage::from_u8, |s| s.name());
    services.push(Service {
        name: "autoscan",
        process: liveness::AUTOSCAN,
        alive: alive(&liveness::AUTOSCAN),
        down: down(&liveness::AUTOSCAN),
        registered: census.registered(&liveness::AUTOSCAN),
        age_ms: scan.map(|(_, a)| a),
        essential: false,
        text: scan.map_or("no state".into(), |(s, _)| match s.scan_id {
            0 => "no scan yet".into(),
            id => format!("scan {id} {}, {} parts", stage(&s), s.parts_found),
        }),
        state: scan.map(|(s, _)| {
            ServiceState::Autoscan(AutoscanSummary {
                scan_id: Some(s.scan_id).filter(|n| *n != 0),
                stage: stage(&s),
                parts_found: s.parts_found,
            })
        }),
        trouble: None,
    });

    for s in &mut services {
        s.alive |= later.alive(&s.process);
    }
    Ok(Report {
        services,
        servo: servo.map(|(s, _)| s),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmctr_ipc::NodeInfo;
    use serde_json::Value;

    /// A census with `alive` nodes and `registered` processes.
    fn running(alive: &[&str], registered: &[&str]) -> Census {
        let nodes: Vec<NodeInfo> = alive
            .iter()
            .map(|n| NodeInfo {
                name: n.to_string(),
                state: NodeLiveness::Alive,
            })
            .collect();
        Census::new(&nodes, registered.iter().map(|s| s.to_string()).collect())
    }

    /// A plain line of `p` as `gather` makes it, with a sample `age_ms` old.
    fn line(census: &Census, name: &'static str, p: Process, age_ms: Option<f64>) -> Service {
        Service {
            name,
            process: p,
            alive: census.alive(&p),
            down: census.is_down(&p, false),
            registered: census.registered(&p),
            age_ms,
            essential: p.essential,
            text: String::new(),
            trouble: None,
            state: None,
        }
    }

    /// A lab of servo, executive and assist, and a mini-master that never ran here.
    fn lab(census: &Census, assist_age_ms: Option<f64>) -> Report {
        let servo = ServoState {
            link_healthy: 1,
            ..Default::default()
        };
        Report {
            services: vec![
                servo_service(census, Some((servo, 0.5)), 0.0),
                executive_service(census, None, None),
                line(census, "minimaster", liveness::MINIMASTER, None),
                line(census, "assist", liveness::ASSIST, assist_age_ms),
            ],
            servo: Some(servo),
        }
    }

    /// Issue #17: the servo rejecting 158 inputs while `status` said "ok". A servo that
    /// rejects inputs while the status looks is in trouble, with the rate and the reason.
    #[test]
    fn a_servo_rejecting_inputs_is_degraded_with_the_rate_and_the_reason() {
        let census = running(&["hmctr_servo", "hmctr_executive"], &[]);
        let first = ServoState {
            link_healthy: 1,
            stamp_ns: 1_000_000_000,
            rejected_inputs: 10,
            ..Default::default()
        };
        let last = ServoState {
            stamp_ns: 1_250_000_000,
            rejected_inputs: 23,
            last_rejection: Rejection::TwistTooFast as u8,
            ..first
        };
        let rate = rejection_rate(&first, &last);
        assert!((rate - 52.0).abs() < 1e-9, "{rate}");
        let mut report = lab(&census, None);
        report.services[0] = servo_service(&census, Some((last, 0.5)), rate);
        let text = report.text();
        assert!(
            text.contains("rejecting inputs, 52/s (23 in all); the last: an assisted twist faster than the servo's speed limit"),
            "{text}"
        );
        assert_eq!(report.exit_code(), 2, "{text}");
        let v: serde_json::Value = serde_json::from_str(&report.json().unwrap()).unwrap();
        assert_eq!(
            v["services"]["servo"]["state"]["last_rejection"],
            "TwistTooFast"
        );
        // A count that stands still is history, not trouble.
        let quiet = servo_service(&census, Some((last, 0.5)), rejection_rate(&last, &last));
        assert!(quiet.trouble.is_none());
    }

    /// Issue #17: after `hmctl reset` the servo's latch is clear but the executive is still in
    /// ESTOP: the lab cannot move, status exits 2 and says what is needed.
    #[test]
    fn an_executive_in_estop_is_degraded_and_says_idle_moves_again() {
        let census = running(&["hmctr_servo", "hmctr_executive"], &[]);
        let mode = ExecutiveMode {
            fsm_state: FsmState::Estop as u8,
            ..Default::default()
        };
        let mut report = lab(&census, None);
        report.services[1] = executive_service(&census, Some((mode, 3.0)), None);
        let text = report.text();
        assert_eq!(report.exit_code(), 2, "{text}");
        assert!(
            text.contains("`hmctl idle` lets the arm move again"),
            "{text}"
        );
        let idle = ExecutiveMode {
            fsm_state: FsmState::Idle as u8,
            ..mode
        };
        report.services[1] = executive_service(&census, Some((idle, 3.0)), None);
        assert_eq!(report.exit_code(), 0, "{}", report.text());
    }

    #[test]
    fn a_killed_service_is_named_first_and_the_lab_is_degraded() {
        let census = running(
            &["hmctr_servo", "hmctr_executive"],
            &["hmctr_servo", "hmctr_executive", "hmctr_assist"],
        );
        let report = lab(&census, Some(4210.0));
        let text = report.text();
        assert_eq!(
            text.lines().next(),
            Some("DOWN: hmctr-assist (no node; last sample 4.2 s ago; killed or crashed)"),
            "{text}"
        );
        assert_eq!(text.matches("DOWN:").count(), 1, "{text}");
        let assist = text.lines().find(|l| l.starts_with("assist")).unwrap();
        assert!(assist.contains("DOWN"), "{text}");
        // Never ran here: absent, not down.
        let master = text.lines().find(|l| l.starts_with("minimaster")).unwrap();
        assert!(master.contains("NOT RUNNING"), "{text}");
        assert_eq!(report.exit_code(), 2);

        let v: Value = serde_json::from_str(&report.json().unwrap()).unwrap();
        assert_eq!(v["exit_code"], 2);
        assert_eq!(v["down"].as_array().unwrap().len(), 1, "{v}");
        assert_eq!(v["down"][0]["process"], "hmctr-assist");
        assert_eq!(v["down"][0]["service"], "assist");
        assert_eq!(v["down"][0]["age_ms"], 4210.0);
        assert_eq!(v["services"]["assist"]["down"], true);
        assert_eq!(v["services"]["minimaster"]["down"], false);
    }

    #[test]
    fn a_missing_executive_is_down_whether_it_ran_or_not() {
        let report = lab(&running(&["hmctr_servo"], &[]), None);
        let text = report.text();
        assert_eq!(
            text.lines().next(),
            Some("DOWN: hmctr-executive (no node; no sample)"),
            "{text}"
        );
        assert_eq!(report.exit_code(), 2);
    }

    #[test]
    fn back_again_nothing_is_down() {
        let census = running(
            &["hmctr_servo", "hmctr_executive", "hmctr_assist"],
            &["hmctr_servo", "hmctr_executive", "hmctr_assist"],
        );
        let report = lab(&census, Some(2.0));
        assert!(!report.text().contains("DOWN"), "{}", report.text());
        assert_eq!(report.exit_code(), 0);
        let v: Value = serde_json::from_str(&report.json().unwrap()).unwrap();
        assert_eq!(v["down"], Value::Array(vec![]));
        assert_eq!(v["healthy"], true);
    }

    /// A lab whose servo reports a NaN tool position and whose trouble text holds control
    /// characters and quotes: the JSON still parses, the NaN is null, the text round-trips.
    #[test]
    fn json_parses_with_a_nan_and_control_characters_and_keys_name_their_units() {
        let mut s = ServoState {
            link_healthy: 1,
            ..Default::default()
        };
        s.tool_position = [f64::NAN, 0.5, f64::INFINITY];
        s.q[2] = -1.25;
        let nasty = "arm \"link\"\n\tdown \u{1b}[31m\u{7}\\ end";
        let census = running(&["hmctr_servo", "hmctr_executive"], &[]);
        let mut servo = servo_service(&census, Some((s, 1.5)), 0.0);
        servo.trouble = Some(nasty.into());
        let mode = ExecutiveMode {
            fsm_state: FsmState::Autoexec as u8,
            subchain_state: SubchainState::Pause as u8,
            plan_step: 3,
            ..Default::default()
        };
        let status = ExecutiveStatus {
            fsm: "Autoexec",
            subchain: "Pause",
            controller_mode: "Pause",
            plan: Some("odd\u{0}name\r.plan".into()),
            plan_steps: 10,
            cursor: 3,
            step_in_progress: Some(3),
            segment_id: Some(9),
            issued: 3,
            completed: 2,
            assist_in_force: vec![],
            operator_assist: vec!["planar"],
            operator_defined: vec!["planar"],
            steps: vec![],
            messages: vec!["step 3 issued\u{1}".into()],
        };
        let exec = executive_service(&census, Some((mode, f64::NAN)), Some(status));
        let report = Report {
            services: vec![servo, exec],
            servo: Some(s),
        };
        let text = report.json().unwrap();
        let v: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
        let servo = &v["servo"];
        assert!(servo["tool_position_m"][0].is_null(), "{text}");
        assert_eq!(servo["tool_position_m"][1], 0.5);
        assert!(servo["tool_position_m"][2].is_null(), "{text}");
        assert_eq!(servo["q_rad"][2], -1.25);
        for key in [
            "qd_rad_s",
            "q_cmd_rad",
            "wrench_n_nm",
            "gripper_fraction",
            "segment_progress_fraction",
        ] {
            assert!(servo.get(key).is_some(), "{key} missing: {text}");
        }
        assert_eq!(v["services"]["servo"]["trouble"], nasty);
        assert_eq!(v["services"]["servo"]["age_ms"], 1.5);
        let e = &v["services"]["executive"];
        assert!(e["age_ms"].is_null(), "NaN age: {text}");
        assert_eq!(e["state"]["fsm"], "Autoexec");
        assert_eq!(e["state"]["plan_step"], 3);
        assert_eq!(e["state"]["status"]["plan"], "odd\u{0}name\r.plan");
        assert_eq!(e["state"]["status"]["messages"][0], "step 3 issued\u{1}");
        assert_eq!(v["exit_code"], 2, "a servo in trouble is degraded");
        // Nothing raw: every control character is escaped.
        assert!(!text.chars().any(|c| c.is_control()), "{text}");
    }
}
