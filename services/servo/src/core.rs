//! The servo's per-cycle decision, without I/O: inputs in, one joint setpoint out.
//!
//! Everything here runs inside the 1 kHz cycle: fixed-size arrays only, no allocation, no
//! panics on any input (every peer value is checked before it is used; see the fuzz and
//! allocation tests).
//!
//! Modes (seed B.2.2):
//! - PAUSE holds where the arm comes to rest.
//! - TELEOP is joint-to-joint from the master, position-indexed: the slave moves by the
//!   master's increments from the pose both had when indexed. Freeze holds the slave; on
//!   release it re-indexes, so the operator can re-centre the master without moving the arm.
//! - TELEOPAS is resolved rate: the assisted twist through a damped least-squares Jacobian
//!   inverse that slows down near singularities.
//! - TRAJ runs the segment the executive names with a quintic profile over its duration.
//!
//! Every command passes the same joint limiter: position with margin, velocity, acceleration,
//! and the stopping distance to the position limit. A source that goes stale brings the arm to
//! rest within `stop_time_s` and holds; motion resumes only on fresh input.
//!
//! Safety ([`Safety`], every transition in [`Safety::next`]): any e-stop latches; only an
//! explicit reset clears the latch, and then the servo is not armed; after a reset or a link
//! loss it holds until the executive asks for PAUSE or for another mode or segment than the
//! one in force when it disarmed ([`ModeRequest::rearms`]).

use hmctr_kinematics::{DlsParams, Joints, Titan2};
use hmctr_titan_link::{Feedback, Setpoint, SetpointFlags, StatusFlags};
use shared_types::{
    AssistedTwist, ControllerMode, EstopAction, ExecutiveMode, MasterButtons, MasterState,
    MotionState, Rejection, Segment, ServoFaults, ServoState,
};

use crate::config::ServoConfig;
use crate::trajectory::{min_duration, Quintic};

/// The newest sample of one input and its age, as the cycle polled it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input<T> {
    pub sample: T,
    pub age_ns: u64,
}

/// What one cycle saw.
#[derive(Debug, Clone, Copy, Default)]
pub struct Inputs {
    pub now_ns: u64,
    /// The newest valid frame the link decoded this cycle.
    pub feedback: Option<Feedback>,
    pub mode: Option<Input<ExecutiveMode>>,
    pub twist: Option<Input<AssistedTwist>>,
    pub master: Option<Input<MasterState>>,
    pub segment: Option<Input<Segment>>,
}

bitflags::bitflags! {
    /// Things worth a log line; reported by [`ServoCore::take_events`] as a set, logged
    /// outside the cycle (the supervisor's `EVENT_NAMES`).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct ServoEvents: u32 {
        const ESTOP_LATCHED = 1 << 0;
        const ESTOP_RESET = 1 << 1;
        const LINK_LOST = 1 << 2;
        const LINK_UP = 1 << 3;
        const SOURCE_STALE = 1 << 4;
        const SEGMENT_STARTED = 1 << 5;
        const SEGMENT_DONE = 1 << 6;
        const SEGMENT_REJECTED = 1 << 7;
        const SEGMENT_STRETCHED = 1 << 8;
        const INPUT_REJECTED = 1 << 9;
        const MODE_CHANGED = 1 << 10;
    }
}

/// What the executive asks for, as far as re-arming is concerned: the mode and the segment it
/// names (0 = none).
///
/// Its `seq` and stamp are deliberately not part of it: the executive republishes an unchanged
/// request as a heartbeat (every 100 ms, each with a new `seq`), and a heartbeat must not
/// re-arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModeRequest {
    pub mode: ControllerMode,
    pub segment_id: u64,
}

impl ModeRequest {
    /// What the servo assumes before the executive has said anything.
    pub const PAUSE: Self = Self {
        mode: ControllerMode::Pause,
        segment_id: 0,
    };

    /// Whether this request is fresh relative to `since`, the request in force when the servo
    /// disarmed: PAUSE always is (it moves nothing, and acknowledges the stop); anything else
    /// only if it names another mode or another segment.
    pub fn rearms(&self, since: &ModeRequest) -> bool {
        self.mode == ControllerMode::Pause || self != since
    }
}

/// The servo's safety state: exactly one holds at a time, and [`Safety::next`] is every way
/// from one to another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Safety {
    /// Drives what the executive asks for.
    Armed,
    /// An e-stop is latched: the controller is told to brake (ESTOP), whatever is asked. `since`
    /// is the request in force when the servo disarmed.
    EstopLatched { since: ModeRequest },
    /// After an e-stop reset or a link loss: holds where the arm is (fault `not-armed`) until a
    /// request that [re-arms](ModeRequest::rearms) relative to `since`.
    NotArmed { since: ModeRequest },
}

/// What moves the safety state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyEvent {
    /// Any e-stop: a stop (or unreadable) request on `hmctr/safety/estop`, the master's Estop
    /// key, the controller's own e-stop. `in_force` is the last request the servo heard.
    Estop { in_force: ModeRequest },
    /// An explicit reset on `hmctr/safety/estop`.
    Reset,
    /// The controller link went stale after it had been up.
    LinkLost { in_force: ModeRequest },
    /// The executive's request this cycle (readable, not stale), link up, no latch.
    Request(ModeRequest),
}

impl Safety {
    /// The rule, all of it:
    /// - any e-stop latches (a second one changes nothing);
    /// - only an explicit reset clears the latch, and it clears it to not-armed, never to armed;
    /// - a link loss disarms (a latched e-stop stays latched);
    /// - not-armed re-arms only on a fresh request: PAUSE, or another mode or segment than the
    ///   one in force when it disarmed. A stale or unreadable request is no request at all.
    ///
    /// Every disarm (e-stop, link loss) remembers the request in force then as `since`.
    pub fn next(self, ev: SafetyEvent) -> Safety {
        use Safety::*;
        match (self, ev) {
            (EstopLatched { .. }, SafetyEvent::Estop { .. }) => self,
            (_, SafetyEvent::Estop { in_force }) => EstopLatched { since: in_force },
            (EstopLatched { since }, SafetyEvent::Reset) => NotArmed { since },
            (_, SafetyEvent::Reset) => self,
            (EstopLatched { .. }, SafetyEvent::LinkLost { in_force }) => {
                EstopLatched { since: in_force }
            }
            (_, SafetyEvent::LinkLost { in_force }) => NotArmed { since: in_force },
            (NotArmed { since }, SafetyEvent::Request(r)) if r.rearms(&since) => Armed,
            (_, SafetyEvent::Request(_)) => self,
        }
    }

    pub fn is_latched(&self) -> bool {
        matches!(self, Safety::EstopLatched { .. })
    }

    pub fn is_armed(&self) -> bool {
        matches!(self, Safety::Armed)
    }
}

/// The controller's half of an operator reset. It latched its own e-stop with ours, so
/// RESET_FAULT goes to it until it confirms or `link.reset_confirm_ms` runs out; meanwhile its
/// ESTOP status does not re-latch ours. A controller still reporting ESTOP after that refused
/// the reset, and latches ours again.
///
/// Only feedback that arrived this cycle speaks, and before the deadline only a reply that
/// acknowledges (`ack_seq`) a RESET_FAULT frame confirms: the last frame kept from before a gap
/// in the replies, or a reply still in flight, may predate our e-stop, and taking its "no
/// ESTOP" for a confirmation stopped the reset early, so the controller's e-stop came back as a
/// spurious one of ours (issue #13: replies cut short around a reset).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ControllerReset {
    /// Nothing to clear.
    Idle,
    /// Ours was reset; the next cycle starts sending.
    Requested,
    /// Sending RESET_FAULT this cycle, at most until this time (ns); `first_seq` is the link's
    /// sequence number of the first RESET_FAULT frame written (None: none written yet).
    Sending {
        until_ns: u64,
        first_seq: Option<u16>,
    },
}

/// Whether sequence number `a` is `b` or later (16-bit, wrapping).
fn seq_at_or_after(a: u16, b: u16) -> bool {
    (a.wrapping_sub(b) as i16) >= 0
}

/// Limits, gains and timeouts in the units the cycle uses (SI, ns).
#[derive(Debug, Clone, Copy)]
struct Params {
    dt: f64,
    link_timeout_ns: u64,
    reset_confirm_ns: u64,
    mode_timeout_ns: u64,
    twist_timeout_ns: u64,
    master_timeout_ns: u64,
    stop_time: f64,
    margin: f64,
    settle_tol: f64,
    gripper_settle_tol: f64,
    /// Position gain, 1/s.
    kp: f64,
    teleop_scale: [f64; 6],
    max_lin: f64,
    max_ang: f64,
    max_segment_s: f64,
    dls: DlsParams,
}

#[derive(Debug, Clone, Copy, Default)]
struct ActiveSegment {
    id: u64,
    goal: [f64; 6],
    gripper: f64,
    /// Duration asked for, s.
    duration: f64,
    profile: [Quintic; 6],
    /// Duration of the current profile, s.
    profile_duration: f64,
    t0_ns: u64,
    /// Progress when the current profile started (a resumed move starts part-way).
    p0: f64,
    progress: f64,
    /// Stopped before the end (pause, e-stop, link, stale mode): resume toward the same goal.
    interrupted: bool,
    done: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct TeleopIndex {
    indexed: bool,
    slave: [f64; 6],
    master: [f64; 6],
}

/// What the cycle is asked to do with the joints this cycle.
enum Desire {
    Hold,
    Velocity([f64; 6]),
    Position { q: [f64; 6], qd: [f64; 6] },
}

/// The servo's state machine.
pub struct ServoCore {
    model: Titan2,
    p: Params,
    // Commanded joint state: the limiter integrates it; the setpoint sends it.
    /// The command state starts from the measured pose (false at start-up and after a link loss).
    initialized: bool,
    q_cmd: [f64; 6],
    qd_cmd: [f64; 6],
    gripper_cmd: f64,
    motion: MotionState,
    stop_decel: [f64; 6],
    // Last valid controller feedback, and when it arrived (None: never).
    fb: Feedback,
    fb_stamp_ns: Option<u64>,
    link_healthy: bool,
    /// Times the link was lost since start (ServoState::link_losses).
    link_losses: u32,
    // Safety latch and re-arming.
    safety: Safety,
    controller_reset: ControllerReset,
    /// The executive's last readable, non-stale request.
    requested: ModeRequest,
    mode_in_force: ControllerMode,
    teleop: TeleopIndex,
    seg: ActiveSegment,
    rejected_segment: u64,
    singularity_scale: f64,
    faults: ServoFaults,
    events: ServoEvents,
    rejected_inputs: u64,
    last_rejection: Rejection,
}

/// Closer than this to a still target counts as there (rad).
const SNAP_RAD: f64 = 1e-6;

fn finite6(v: &[f64; 6]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl ServoCore {
    pub fn new(model: Titan2, cfg: &ServoConfig) -> Self {
        let ms = |v: f64| (v * 1e6) as u64;
        let p = Params {
            dt: 1.0 / cfg.rate_hz,
            link_timeout_ns: ms(cfg.link.timeout_ms),
            reset_confirm_ns: ms(cfg.link.reset_confirm_ms),
            mode_timeout_ns: ms(cfg.timeouts.mode_ms),
            twist_timeout_ns: ms(cfg.timeouts.twist_ms),
            master_timeout_ns: ms(cfg.timeouts.master_ms),
            stop_time: cfg.motion.stop_time_s,
            margin: cfg.motion.position_margin_deg.to_radians(),
            settle_tol: cfg.motion.settle_tolerance_deg.to_radians(),
            gripper_settle_tol: cfg.motion.gripper_settle_tolerance,
            kp: cfg.motion.position_gain,
            teleop_scale: cfg.motion.teleop_scale,
            max_lin: cfg.motion.max_linear_speed,
            max_ang: cfg.motion.max_angular_speed,
            max_segment_s: cfg.motion.max_segment_s,
            dls: cfg.dls.params(),
        };
        Self {
            model,
            p,
            initialized: false,
            q_cmd: [0.0; 6],
            qd_cmd: [0.0; 6],
            gripper_cmd: 0.0,
            motion: MotionState::Holding,
            stop_decel: [0.0; 6],
            fb: Feedback::default(),
            fb_stamp_ns: None,
            link_healthy: false,
            link_losses: 0,
            safety: Safety::Armed,
            controller_reset: ControllerReset::Idle,
            requested: ModeRequest::PAUSE,
            mode_in_force: ControllerMode::Pause,
            teleop: TeleopIndex::default(),
            seg: ActiveSegment::default(),
            rejected_segment: 0,
            singularity_scale: 1.0,
            faults: ServoFaults::empty(),
            events: ServoEvents::empty(),
            rejected_inputs: 0,
            last_rejection: Rejection::None,
        }
    }

    pub fn model(&self) -> &Titan2 {
        &self.model
    }

    /// An e-stop request from `hmctr/safety/estop`, in arrival order. Anything unreadable on
    /// the safety topic counts as rejected input and is treated as a stop: when in doubt, stop.
    pub fn estop_request(&mut self, action: u8) {
        match EstopAction::from_u8(action) {
            Some(EstopAction::Reset) => self.on(SafetyEvent::Reset),
            Some(EstopAction::Stop) => self.estop(),
            None => {
                self.reject(Rejection::Estop);
                self.estop();
            }
        }
    }

    fn estop(&mut self) {
        self.on(SafetyEvent::Estop {
            in_force: self.requested,
        });
    }

    /// Applies one [`SafetyEvent`] and reports what changed.
    fn on(&mut self, ev: SafetyEvent) {
        let before = self.safety;
        self.safety = before.next(ev);
        if self.safety.is_latched() && !before.is_latched() {
            self.events |= ServoEvents::ESTOP_LATCHED;
        } else if before.is_latched() && !self.safety.is_latched() {
            self.events |= ServoEvents::ESTOP_RESET;
            // The controller latched its e-stop with ours; clear it along with ours.
            self.controller_reset = ControllerReset::Requested;
        }
    }

    fn reject(&mut self, why: Rejection) {
        self.rejected_inputs += 1;
        self.last_rejection = why;
        self.faults |= ServoFaults::INPUT_REJECTED;
        self.events |= ServoEvents::INPUT_REJECTED;
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> ServoEvents {
        core::mem::replace(&mut self.events, ServoEvents::empty())
    }

    /// The link wrote `sp` to the controller as frame `seq`: the reset handshake waits for a
    /// reply acknowledging its first RESET_FAULT frame.
    pub fn sent(&mut self, sp: &Setpoint, seq: u16) {
        if let ControllerReset::Sending {
            first_seq: first @ None,
            ..
        } = &mut self.controller_reset
        {
            if sp.flags.contains(SetpointFlags::RESET_FAULT) {
                *first = Some(seq);
            }
        }
    }

    /// One cycle: decide the setpoint to send.
    pub fn step(&mut self, inp: &Inputs) -> Setpoint {
        self.faults = ServoFaults::empty();
        // 1. Controller feedback: only finite frames count; the controller's own state.
        let link_ok = self.read_feedback(inp);
        self.watch_controller(inp.now_ns, link_ok);
        // 2. The master's Estop key latches like any e-stop request.
        let master = self.poll_master(inp);
        // 3. What the executive asks for (absent if stale).
        let requested = self.requested_mode(inp);
        if !link_ok {
            return self.brake_without_link();
        }
        self.start_from_measured_pose();
        if self.safety.is_latched() {
            return self.hold_estopped();
        }
        // 4. Re-arm after an e-stop reset or a link recovery; the mode in force.
        let mode = self.select_mode(requested);
        // 5. The mode's wish, then the limiter.
        self.drive(mode, inp, master)
    }

    /// (1) Keeps the newest finite feedback frame; the link is up while one arrived within
    /// `link.timeout_ms`.
    fn read_feedback(&mut self, inp: &Inputs) -> bool {
        let now = inp.now_ns;
        if let Some(fb) = inp.feedback {
            if finite6(&fb.q) && finite6(&fb.qd) && fb.gripper.is_finite() && finite6(&fb.wrench) {
                self.fb = fb;
                self.fb_stamp_ns = Some(now);
            } else {
                self.reject(Rejection::Feedback);
            }
        }
        let link_ok = self
            .fb_stamp_ns
            .is_some_and(|t| now.saturating_sub(t) <= self.p.link_timeout_ns);
        if link_ok != self.link_healthy {
            self.events |= if link_ok {
                ServoEvents::LINK_UP
            } else {
                self.link_losses = self.link_losses.wrapping_add(1);
                ServoEvents::LINK_LOST
            };
            self.link_healthy = link_ok;
        }
        link_ok
    }

    /// (1) The controller's status: its own e-stop is ours too (except while it is being reset,
    /// see [`ControllerReset`]); its faults are reported.
    fn watch_controller(&mut self, now: u64, link_ok: bool) {
        let st = self.fb.status;
        let its_estop = st.contains(StatusFlags::ESTOP);
        if self.controller_reset == ControllerReset::Requested {
            self.controller_reset = ControllerReset::Sending {
                until_ns: now.saturating_add(self.p.reset_confirm_ns),
                first_seq: None,
            };
        }
        if let ControllerReset::Sending {
            until_ns,
            first_seq,
        } = self.controller_reset
        {
            let fresh = self.fb_stamp_ns == Some(now);
            let acked = first_seq.is_some_and(|s| seq_at_or_after(self.fb.ack_seq, s));
            let decided = if now < until_ns {
                acked && !its_estop
            } else {
                true
            };
            if fresh && decided {
                self.controller_reset = ControllerReset::Idle;
            }
        }
        if link_ok && its_estop && self.controller_reset == ControllerReset::Idle {
            self.estop();
        }
        if st.contains(StatusFlags::FAULT)
            || st.contains(StatusFlags::SETPOINT_TIMEOUT)
            || st.contains(StatusFlags::JOINT_LIMIT)
        {
            self.faults |= ServoFaults::CONTROLLER;
        }
    }

    /// (2) The master's sample if fresh and its link healthy; its Estop key latches.
    fn poll_master(&mut self, inp: &Inputs) -> Option<Input<MasterState>> {
        let m = inp
            .master
            .filter(|m| m.age_ns <= self.p.master_timeout_ns && m.sample.link_healthy == 1)?;
        if MasterButtons::from_bits_retain(m.sample.buttons).contains(MasterButtons::ESTOP) {
            self.estop();
        }
        Some(m)
    }

    /// (3) The executive's request, if readable and not stale; remembered as the one in force.
    fn requested_mode(&mut self, inp: &Inputs) -> Option<ModeRequest> {
        let m = inp.mode?;
        if m.age_ns > self.p.mode_timeout_ns {
            return None;
        }
        match ControllerMode::from_u8(m.sample.controller_mode) {
            Some(mode) => {
                self.requested = ModeRequest {
                    mode,
                    segment_id: m.sample.segment_id,
                };
                Some(self.requested)
            }
            None => {
                self.reject(Rejection::Mode);
                None
            }
        }
    }

    /// No link: nothing can be driven. Ask the controller to brake and forget the command
    /// state, so it restarts from the measured pose when the link returns. Losing a link that
    /// was up disarms.
    fn brake_without_link(&mut self) -> Setpoint {
        self.faults |= ServoFaults::LINK_STALE;
        if self.initialized {
            self.initialized = false;
            self.interrupt_motion();
            self.on(SafetyEvent::LinkLost {
                in_force: self.requested,
            });
        }
        if self.safety.is_latched() {
            self.faults |= ServoFaults::ESTOP;
        }
        self.mode_in_force = ControllerMode::Pause;
        self.motion = MotionState::Holding;
        self.setpoint_brake()
    }

    /// With the link (back) up, the command state starts at rest where the arm is measured.
    fn start_from_measured_pose(&mut self) {
        if self.initialized {
            return;
        }
        self.q_cmd = self.fb.q;
        self.qd_cmd = [0.0; 6];
        self.gripper_cmd = self.fb.gripper.clamp(0.0, 1.0);
        self.motion = MotionState::Holding;
        self.initialized = true;
    }

    /// E-stop latched: brake, and follow the measured pose so a reset starts from where the
    /// arm is.
    fn hold_estopped(&mut self) -> Setpoint {
        self.faults |= ServoFaults::ESTOP;
        self.interrupt_motion();
        self.mode_in_force = ControllerMode::Pause;
        self.q_cmd = self.fb.q;
        self.qd_cmd = [0.0; 6];
        self.motion = MotionState::Holding;
        self.setpoint_estop()
    }

    /// (4) The mode in force this cycle: the request once armed (a fresh one re-arms), PAUSE
    /// otherwise. Leaving TRAJ interrupts the segment; any change drops the teleop index.
    fn select_mode(&mut self, requested: Option<ModeRequest>) -> ControllerMode {
        if let Some(r) = requested {
            self.on(SafetyEvent::Request(r));
        }
        if !self.safety.is_armed() {
            self.faults |= ServoFaults::NOT_ARMED;
        }
        let mode = match requested {
            Some(r) if self.safety.is_armed() => r.mode,
            _ => ControllerMode::Pause,
        };
        if requested.is_none() && self.mode_in_force != ControllerMode::Pause {
            self.faults |= ServoFaults::SOURCE_STALE;
            self.events |= ServoEvents::SOURCE_STALE;
        }
        if mode != self.mode_in_force {
            if self.mode_in_force == ControllerMode::Traj {
                self.interrupt_motion();
            }
            self.teleop.indexed = false;
            self.events |= ServoEvents::MODE_CHANGED;
            self.mode_in_force = mode;
        }
        mode
    }

    /// (5) The mode's wish through the joint limiter, and the setpoint that drives it.
    fn drive(
        &mut self,
        mode: ControllerMode,
        inp: &Inputs,
        master: Option<Input<MasterState>>,
    ) -> Setpoint {
        let desire = match mode {
            ControllerMode::Pause => Desire::Hold,
            ControllerMode::Teleop => self.teleop_desire(master),
            ControllerMode::Teleopas => self.teleopas_desire(inp, master),
            ControllerMode::Traj => self.traj_desire(inp),
        };
        match desire {
            Desire::Hold => self.stop_and_hold(),
            Desire::Velocity(qd) => self.follow_velocity(&qd),
            Desire::Position { q, qd } => self.follow_position(&q, &qd),
        }
        if self.seg.id != 0 && !self.seg.done && !self.seg.interrupted {
            self.check_segment_done();
        }
        self.setpoint_drive()
    }

    fn teleop_desire(&mut self, master: Option<Input<MasterState>>) -> Desire {
        let Some(m) = master.filter(|m| finite6(&m.sample.joints)) else {
            if master.is_some() {
                self.reject(Rejection::MasterJoints);
            }
            if self.teleop.indexed {
                self.faults |= ServoFaults::SOURCE_STALE;
                self.events |= ServoEvents::SOURCE_STALE;
            }
            self.teleop.indexed = false;
            return Desire::Hold;
        };
        let m = m.sample;
        if m.freeze != 0 {
            self.teleop.indexed = false;
            return Desire::Hold;
        }
        if !self.teleop.indexed {
            // Index only once at rest, so the slave does not swing back to where it was.
            if self.motion != MotionState::Holding {
                return Desire::Hold;
            }
            self.teleop = TeleopIndex {
                indexed: true,
                slave: self.q_cmd,
                master: m.joints,
            };
        }
        if m.gripper.is_finite() {
            self.gripper_cmd = m.gripper.clamp(0.0, 1.0);
        }
        let mut q = [0.0; 6];
        for (i, qi) in q.iter_mut().enumerate() {
            *qi = self.teleop.slave[i]
                + self.p.teleop_scale[i] * (m.joints[i] - self.teleop.master[i]);
        }
        Desire::Position { q, qd: [0.0; 6] }
    }

    fn teleopas_desire(&mut self, inp: &Inputs, master: Option<Input<MasterState>>) -> Desire {
        let Some(t) = inp.twist.filter(|t| t.age_ns <= self.p.twist_timeout_ns) else {
            if self.motion == MotionState::Following {
                self.faults |= ServoFaults::SOURCE_STALE;
                self.events |= ServoEvents::SOURCE_STALE;
            }
            return Desire::Hold;
        };
        let tw = t.sample.twist;
        let lin = (tw[0] * tw[0] + tw[1] * tw[1] + tw[2] * tw[2]).sqrt();
        let ang = (tw[3] * tw[3] + tw[4] * tw[4] + tw[5] * tw[5]).sqrt();
        if !finite6(&tw) || lin > self.p.max_lin || ang > self.p.max_ang {
            self.reject(if finite6(&tw) {
                Rejection::TwistTooFast
            } else {
                Rejection::TwistNotFinite
            });
            return Desire::Hold;
        }
        if let Some(m) = master {
            if m.sample.gripper.is_finite() {
                self.gripper_cmd = m.sample.gripper.clamp(0.0, 1.0);
            }
        }
        let q = Joints::from(self.q_cmd);
        let sol = self
            .model
            .resolved_rate(&q, &nalgebra::Vector6::from(tw), &self.p.dls);
        self.singularity_scale = sol.scale;
        if sol.scale < 1.0 {
            self.faults |= ServoFaults::NEAR_SINGULAR;
        }
        let mut qd = [0.0; 6];
        for (i, v) in qd.iter_mut().enumerate() {
            *v = sol.qd[i];
        }
        if !finite6(&qd) {
            return Desire::Hold;
        }
        Desire::Velocity(qd)
    }

    fn traj_desire(&mut self, inp: &Inputs) -> Desire {
        let wanted = self.requested.segment_id;
        let Some(seg) = inp
            .segment
            .map(|s| s.sample)
            .filter(|s| s.segment_id == wanted && wanted != 0)
        else {
            // The executive names a segment that has not arrived (yet): hold.
            return Desire::Hold;
        };
        if seg.segment_id != self.seg.id {
            if seg.segment_id == self.rejected_segment {
                self.faults |= ServoFaults::SEGMENT_REJECTED;
                return Desire::Hold;
            }
            if !self.segment_valid(&seg) {
                self.rejected_segment = seg.segment_id;
                self.reject(Rejection::Segment);
                self.faults |= ServoFaults::SEGMENT_REJECTED;
                self.events |= ServoEvents::SEGMENT_REJECTED;
                return Desire::Hold;
            }
            self.seg = ActiveSegment {
                id: seg.segment_id,
                goal: seg.q_goal,
                gripper: seg.gripper,
                duration: seg.duration_s,
                ..ActiveSegment::default()
            };
            self.start_profile(inp.now_ns, 0.0);
            self.events |= ServoEvents::SEGMENT_STARTED;
        } else if self.seg.interrupted && !self.seg.done {
            // Resume the same move from wherever the arm stopped, with the time it had left.
            if self.motion != MotionState::Holding {
                return Desire::Hold;
            }
            let p0 = self.seg.progress;
            self.start_profile(inp.now_ns, p0);
        }
        if self.seg.done {
            return Desire::Position {
                q: self.seg.goal,
                qd: [0.0; 6],
            };
        }
        let t = inp.now_ns.saturating_sub(self.seg.t0_ns) as f64 * 1e-9;
        let frac = (t / self.seg.profile_duration).clamp(0.0, 1.0);
        self.seg.progress = self.seg.p0 + (1.0 - self.seg.p0) * frac;
        let mut q = [0.0; 6];
        let mut qd = [0.0; 6];
        for i in 0..6 {
            (q[i], qd[i]) = self.seg.profile[i].sample(t);
        }
        Desire::Position { q, qd }
    }

    fn segment_valid(&self, s: &Segment) -> bool {
        let d = s.duration_s;
        if !(d.is_finite() && d > 0.0 && d <= self.p.max_segment_s) {
            return false;
        }
        if !(s.gripper.is_finite() && (0.0..=1.0).contains(&s.gripper)) {
            return false;
        }
        self.model.limits.iter().zip(&s.q_goal).all(|(l, q)| {
            q.is_finite() && *q >= l.min + self.p.margin && *q <= l.max - self.p.margin
        })
    }

    fn start_profile(&mut self, now_ns: u64, p0: f64) {
        let remaining = self.seg.duration * (1.0 - p0);
        let mut t = remaining;
        for (i, l) in self.model.limits.iter().enumerate() {
            // 5 % headroom so the limiter never has to cut a planned profile.
            t = t.max(1.05 * min_duration(self.seg.goal[i] - self.q_cmd[i], l.max_vel, l.max_acc));
        }
        if t > remaining * (1.0 + 1e-9) {
            self.events |= ServoEvents::SEGMENT_STRETCHED;
        }
        let t = t.max(self.p.dt);
        for i in 0..6 {
            self.seg.profile[i] = Quintic::new(self.q_cmd[i], self.qd_cmd[i], self.seg.goal[i], t);
        }
        self.seg.profile_duration = t;
        self.seg.t0_ns = now_ns;
        self.seg.p0 = p0;
        self.seg.interrupted = false;
        self.gripper_cmd = self.seg.gripper;
    }

    fn check_segment_done(&mut self) {
        if self.seg.progress < 1.0 {
            return;
        }
        let settled = self
            .seg
            .goal
            .iter()
            .zip(&self.fb.q)
            .all(|(g, q)| (g - q).abs() <= self.p.settle_tol)
            && (self.fb.gripper - self.seg.gripper).abs() <= self.p.gripper_settle_tol;
        if settled {
            self.seg.done = true;
            self.events |= ServoEvents::SEGMENT_DONE;
        }
    }

    fn interrupt_motion(&mut self) {
        if self.seg.id != 0 && !self.seg.done {
            self.seg.interrupted = true;
        }
        self.teleop.indexed = false;
    }

    /// Decelerate every joint to rest within `stop_time`, all together, then hold.
    fn stop_and_hold(&mut self) {
        let moving = self.qd_cmd.iter().any(|v| *v != 0.0);
        if !moving {
            self.motion = MotionState::Holding;
            return;
        }
        if self.motion != MotionState::Stopping {
            for i in 0..6 {
                self.stop_decel[i] = self.qd_cmd[i].abs() / self.p.stop_time;
            }
            self.motion = MotionState::Stopping;
        }
        let dt = self.p.dt;
        let q_prev = self.q_cmd;
        for i in 0..6 {
            let v0 = self.qd_cmd[i];
            let dv = self.stop_decel[i] * dt;
            let v1 = if v0.abs() <= dv {
                0.0
            } else {
                v0 - dv * v0.signum()
            };
            self.q_cmd[i] += 0.5 * (v0 + v1) * dt;
            self.qd_cmd[i] = v1;
        }
        self.clamp_positions(&q_prev);
    }

    /// Track a joint velocity within the velocity, acceleration and stopping-distance limits.
    fn follow_velocity(&mut self, qd_des: &[f64; 6]) {
        let dt = self.p.dt;
        let q_prev = self.q_cmd;
        // One scale for every joint, so the joint velocity keeps its direction and the tool its
        // path: clamping joints one by one would bend a teleoperated straight line, and an
        // assist's "stay in this plane" with it. The most constrained joint decides.
        let mut k = 1.0_f64;
        for (i, l) in self.model.limits.iter().enumerate() {
            let (lo, hi) = (l.min + self.p.margin, l.max - self.p.margin);
            // Never faster toward a limit than can still stop before it.
            let q = self.q_cmd[i];
            let v_hi = (2.0 * l.max_acc * (hi - q).max(0.0)).sqrt();
            let v_lo = (2.0 * l.max_acc * (q - lo).max(0.0)).sqrt();
            let v = qd_des[i];
            if v > v_hi || v < -v_lo {
                self.faults |= ServoFaults::JOINT_LIMIT;
            }
            let cap = if v > 0.0 {
                l.max_vel.min(v_hi)
            } else {
                l.max_vel.min(v_lo)
            };
            if v.abs() > cap {
                k = k.min(cap / v.abs());
            }
        }
        // Then one blend from the present velocity toward the target, as far as the joint
        // with the least acceleration to spare allows this cycle.
        let mut a = 1.0_f64;
        for (i, l) in self.model.limits.iter().enumerate() {
            let change = (qd_des[i] * k - self.qd_cmd[i]).abs();
            let dv = l.max_acc * dt;
            if change > dv {
                a = a.min(dv / change);
            }
        }
        for ((q, qd), want) in self.q_cmd.iter_mut().zip(&mut self.qd_cmd).zip(qd_des) {
            let v0 = *qd;
            let v1 = v0 + a * (want * k - v0);
            *q += 0.5 * (v0 + v1) * dt;
            *qd = v1;
        }
        self.motion = MotionState::Following;
        self.clamp_positions(&q_prev);
    }

    /// Track a joint position (with velocity feed-forward). A still target (no feed-forward)
    /// is approached no faster than the joint can stop at it, so it is never overshot.
    fn follow_position(&mut self, q_des: &[f64; 6], qd_ff: &[f64; 6]) {
        // `motion.position_gain`: the default closes the error in about five cycles at 1 kHz.
        let kp = self.p.kp;
        let mut v = [0.0; 6];
        let mut arrived = [false; 6];
        for (i, l) in self.model.limits.iter().enumerate() {
            let e = q_des[i] - self.q_cmd[i];
            if qd_ff[i] == 0.0 {
                if e.abs() < SNAP_RAD {
                    arrived[i] = true;
                    continue;
                }
                let cap = (2.0 * l.max_acc * e.abs()).sqrt().min(e.abs() / self.p.dt);
                v[i] = (kp * e).clamp(-cap, cap);
            } else {
                v[i] = qd_ff[i] + kp * e;
            }
        }
        self.follow_velocity(&v);
        for i in 0..6 {
            if arrived[i] && self.qd_cmd[i] == 0.0 {
                self.q_cmd[i] = q_des[i];
            }
        }
        if arrived
            .iter()
            .zip(&self.qd_cmd)
            .all(|(a, v)| *a && *v == 0.0)
        {
            self.motion = MotionState::Holding;
        }
    }

    /// Keeps commands inside each joint's range less the margin. A joint that is already
    /// outside (measured there at start-up or after a link loss) is held where it is and may
    /// only move back in: snapping it to the limit would be a jump.
    fn clamp_positions(&mut self, q_prev: &[f64; 6]) {
        for (i, l) in self.model.limits.iter().enumerate() {
            let lo = (l.min + self.p.margin).min(q_prev[i]);
            let hi = (l.max - self.p.margin).max(q_prev[i]);
            let q = self.q_cmd[i];
            if q < lo || q > hi {
                self.q_cmd[i] = q.clamp(lo, hi);
                self.qd_cmd[i] = 0.0;
                self.faults |= ServoFaults::JOINT_LIMIT;
            }
            if !self.q_cmd[i].is_finite() {
                // Unreachable by construction; if it ever happens, hold where the arm is.
                self.q_cmd[i] = self.fb.q[i];
                self.qd_cmd[i] = 0.0;
            }
        }
    }

    fn setpoint_drive(&self) -> Setpoint {
        let mut flags = SetpointFlags::DRIVE;
        if matches!(self.controller_reset, ControllerReset::Sending { .. }) {
            flags |= SetpointFlags::RESET_FAULT;
        }
        Setpoint {
            flags,
            q: self.q_cmd,
            qd: self.qd_cmd,
            gripper: self.gripper_cmd,
        }
    }

    fn setpoint_brake(&self) -> Setpoint {
        let mut flags = SetpointFlags::BRAKE;
        if self.safety.is_latched() {
            flags |= SetpointFlags::ESTOP;
        }
        Setpoint {
            flags,
            q: self.fb.q,
            qd: [0.0; 6],
            gripper: self.fb.gripper,
        }
    }

    fn setpoint_estop(&self) -> Setpoint {
        Setpoint {
            flags: SetpointFlags::ESTOP | SetpointFlags::BRAKE,
            q: self.fb.q,
            qd: [0.0; 6],
            gripper: self.fb.gripper,
        }
    }

    /// Fills the motion part of `servo/state` (timing and link counters are the caller's).
    pub fn fill_state(&self, s: &mut ServoState) {
        s.q = self.fb.q;
        s.qd = self.fb.qd;
        s.q_cmd = self.q_cmd;
        s.wrench = self.fb.wrench;
        s.gripper = self.fb.gripper;
        let pose = self.model.fk(&Joints::from(self.fb.q));
        let t = pose.translation.vector;
        s.tool_position = [t.x, t.y, t.z];
        let c = pose.rotation.coords;
        s.tool_orientation = [c.x, c.y, c.z, c.w];
        s.segment_id = self.seg.id;
        s.segment_progress = self.seg.progress;
        s.segment_done = self.seg.done as u8;
        s.singularity_scale = self.singularity_scale;
        s.faults = self.faults.bits();
        s.mode = self.mode_in_force as u8;
        s.motion = self.motion as u8;
        s.estop_latched = self.safety.is_latched() as u8;
        s.link_healthy = self.link_healthy as u8;
        s.link_losses = self.link_losses;
        s.rejected_inputs = self.rejected_inputs;
        s.last_rejection = self.last_rejection as u8;
    }

    pub fn estop_latched(&self) -> bool {
        self.safety.is_latched()
    }
    pub fn safety(&self) -> Safety {
        self.safety
    }
    pub fn link_healthy(&self) -> bool {
        self.link_healthy
    }
    pub fn link_losses(&self) -> u32 {
        self.link_losses
    }
    pub fn faults(&self) -> ServoFaults {
        self.faults
    }
    pub fn motion(&self) -> MotionState {
        self.motion
    }
    pub fn mode_in_force(&self) -> ControllerMode {
        self.mode_in_force
    }
    pub fn commanded(&self) -> ([f64; 6], [f64; 6]) {
        (self.q_cmd, self.qd_cmd)
    }
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected_inputs
    }
    pub fn segment(&self) -> (u64, f64, bool) {
        (self.seg.id, self.seg.progress, self.seg.done)
    }
}
