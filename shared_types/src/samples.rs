//! Sample layouts, one per topic of DESIGN.md §3.
//!
//! Field order puts 8-byte fields first and pads explicitly, so the layout is the same for
//! every compiler and visible in the source.
//!
//! Every sample also derives zerocopy's `FromBytes`, `IntoBytes` and `Immutable`: the
//! compiler checks that a layout has no implicit padding (an `_pad` forgotten fails the
//! build) and that any bytes are a valid value, so byte views of samples (recordings) need
//! no `unsafe`.

use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};
use zerocopy::{FromBytes, Immutable, IntoBytes};

/// Fixed-capacity, NUL-padded UTF-8 text (a reason, a message) that fits in a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, PlacementDefault)]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct Text<const N: usize> {
    bytes: [u8; N],
}

impl<const N: usize> Default for Text<N> {
    fn default() -> Self {
        Self { bytes: [0; N] }
    }
}

impl<const N: usize> Text<N> {
    /// Copies `s`, cut at a character boundary if longer than `N` bytes.
    pub fn new(s: &str) -> Self {
        let mut end = s.len().min(N);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; N];
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Self { bytes }
    }
    /// The text up to the first NUL; invalid UTF-8 from a peer is cut at the first bad byte.
    pub fn as_str(&self) -> &str {
        let len = self.bytes.iter().position(|&b| b == 0).unwrap_or(N);
        match core::str::from_utf8(&self.bytes[..len]) {
            Ok(s) => s,
            Err(e) => core::str::from_utf8(&self.bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }
}

// The plain definitions (`hmctr-domain`, no iceoryx2) that the samples use, re-exported here
// so that `shared_types::assist_fn` and the others name the one definition.
use hmctr_domain::wire_enum;
pub use hmctr_domain::{
    assist_fn, force_axis, phase_progress, AssistDefinition, AssistPhase, PhaseAxis,
};

wire_enum!(
    /// The controller modes of seed B.2.2 (ActivateMode).
    ControllerMode {
        /// Hold the arm where it is.
        Pause = 0,
        /// Joint-to-joint from the mini-master, position-indexed.
        Teleop = 1,
        /// Resolved rate from the assisted twist.
        Teleopas = 2,
        /// Joint-space trajectory to the current segment's goal.
        Traj = 3,
    }
);

wire_enum!(
    /// The main FSM of seed B.2.3.
    FsmState { Idle = 0, Autoexec = 1, ManualTeleop = 2, Estop = 3 }
);

wire_enum!(
    /// The AUTOEXEC subchain of seed B.2.3.1 (`None` outside AUTOEXEC).
    SubchainState {
        None = 0, Start = 1, Pause = 2, Exec = 3, UnplanTeleop = 4, EndPlan = 5, End = 6, Error = 7,
    }
);

wire_enum!(
    /// The stimuli of the main FSM and the AUTOEXEC subchain (seed B.2.3, B.2.3.1).
    Stimulus {
        Autoexec = 1, ManualTeleop = 2, Idle = 3, Estop = 4, Execute = 5, Pause = 6,
        Continue = 7, Teleop = 8, Quit = 9, Next = 10,
    }
);

wire_enum!(
    /// What an `hmctr/executive/control` request asks for.
    ControlKind {
        /// Send `stimulus` to the FSM.
        Stimulus = 1,
        /// Check and load the plan in `text` (in parts when long); the report in the body.
        LoadPlan = 2,
        /// Check the plan in `text` only.
        CheckPlan = 3,
        /// The loaded plan's steps with their progress (the reply's `steps`).
        ShowPlan = 4,
        /// FSM, plan and step state as the reply's fields and steps; recent messages in the
        /// body, one a line.
        Status = 5,
        /// Choose the assist functions (`assist_functions`) for operator teleoperation.
        SelectAssist = 6,
        /// Define the operator's assist geometry from `text` (the keys of a `teleop_assist`
        /// step, mm) and select its functions; empty `text` clears it.
        DefineAssist = 7,
        /// The operator's assist definition and what is in force, in the reply's body.
        ShowAssist = 8,
        /// The loaded plan as plan-file text in the reply's body, its name in the message
        /// (`hmctl plan edit`).
        PlanText = 9,
        /// Part `reply_part` of the long reply `reply_id`.
        ReplyPart = 10,
    }
);

wire_enum!(
    /// Who sent a control request.
    RequestSource { Master = 1, Hmctl = 2, Test = 3, Autoscan = 4 }
);

wire_enum!(
    /// What an e-stop request asks for.
    EstopAction {
        /// Latch the e-stop: brake and hold until reset.
        Stop = 1,
        /// Clear a latched e-stop (an explicit operator act).
        Reset = 2,
    }
);

wire_enum!(
    /// Which input the servo rejected last (`ServoState::last_rejection`), so the operator
    /// reads why and not only how many.
    Rejection {
        None = 0,
        /// A controller feedback frame with a non-finite value.
        Feedback = 1,
        /// An executive mode request with an unknown mode.
        Mode = 2,
        /// A master sample with non-finite joints (TELEOP).
        MasterJoints = 3,
        /// An assisted twist with a non-finite component (TELEOPAS).
        TwistNotFinite = 4,
        /// An assisted twist faster than `motion.max_linear_speed` / `max_angular_speed`.
        TwistTooFast = 5,
        /// A segment the servo cannot run (non-finite, out of the joint range, too long).
        Segment = 6,
        /// An unreadable e-stop request (treated as a stop).
        Estop = 7,
    }
);

impl Rejection {
    /// What the operator reads.
    pub fn describe(self) -> &'static str {
        match self {
            Rejection::None => "none",
            Rejection::Feedback => "non-finite controller feedback",
            Rejection::Mode => "an unknown mode request",
            Rejection::MasterJoints => "non-finite master joints",
            Rejection::TwistNotFinite => "a non-finite assisted twist",
            Rejection::TwistTooFast => "an assisted twist faster than the servo's speed limit",
            Rejection::Segment => "a segment it cannot run",
            Rejection::Estop => "an unreadable e-stop request (taken as a stop)",
        }
    }

    /// The same in a few capitals, for the mini-master's 40-column LCD.
    pub fn short(self) -> &'static str {
        match self {
            Rejection::None => "",
            Rejection::Feedback => "FEEDBACK",
            Rejection::Mode => "MODE",
            Rejection::MasterJoints => "JOINTS",
            Rejection::TwistNotFinite => "TWIST NAN",
            Rejection::TwistTooFast => "TWIST FAST",
            Rejection::Segment => "SEGMENT",
            Rejection::Estop => "ESTOP MSG",
        }
    }
}

wire_enum!(
    /// Who sent an e-stop request.
    EstopSource { Master = 1, Hmctl = 2, Executive = 3, Test = 4 }
);

wire_enum!(
    /// What the servo's joint command is doing this cycle.
    MotionState {
        /// At rest, holding a position.
        Holding = 0,
        /// Following the selected source.
        Following = 1,
        /// The source went stale, the link failed or an e-stop latched: coming to rest.
        Stopping = 2,
    }
);

bitflags::bitflags! {
    /// [`ServoState::faults`] as a set: why the servo is not simply following its source.
    ///
    /// The wire field stays a `u32` (the sample layout is pinned); code reads it with
    /// `ServoFaults::from_bits_retain(s.faults)` (bits a newer servo sets are kept, unnamed)
    /// and writes it with [`ServoFaults::bits`]. Operators read [`ServoFaults::names`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct ServoFaults: u32 {
        /// No valid feedback frame from the arm controller within `link_timeout`.
        const LINK_STALE = 1 << 0;
        /// The input the mode selects (twist, master, segment, mode itself) is older than its
        /// timeout.
        const SOURCE_STALE = 1 << 1;
        /// The e-stop is latched.
        const ESTOP = 1 << 2;
        /// An input was rejected this cycle (non-finite or out of range).
        const INPUT_REJECTED = 1 << 3;
        /// A joint command was clamped at its position limit (with margin).
        const JOINT_LIMIT = 1 << 4;
        /// The controller reported a fault, a hard stop or a setpoint timeout.
        const CONTROLLER = 1 << 5;
        /// The segment's goal was refused (non-finite, outside limits, too fast for its
        /// duration).
        const SEGMENT_REJECTED = 1 << 6;
        /// Resolved rate is scaling down near a singularity.
        const NEAR_SINGULAR = 1 << 7;
        /// Holding after an e-stop reset or a link loss: motion resumes only when the
        /// executive asks for PAUSE, or for another mode or segment than the one interrupted.
        const NOT_ARMED = 1 << 8;
    }
}

impl ServoFaults {
    /// Every fault with the name an operator reads (`hmctl status`, `hmctl servo`), in bit
    /// order.
    pub const NAMES: [(ServoFaults, &'static str); 9] = [
        (Self::LINK_STALE, "link-stale"),
        (Self::SOURCE_STALE, "source-stale"),
        (Self::ESTOP, "estop"),
        (Self::INPUT_REJECTED, "input-rejected"),
        (Self::JOINT_LIMIT, "joint-limit"),
        (Self::CONTROLLER, "controller"),
        (Self::SEGMENT_REJECTED, "segment-rejected"),
        (Self::NEAR_SINGULAR, "near-singular"),
        (Self::NOT_ARMED, "not-armed"),
    ];

    /// The operator names of the faults set, in bit order (a bit this build does not know
    /// has no name).
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .filter(move |(bit, _)| self.contains(*bit))
            .map(|(_, name)| name)
    }

    /// The fault an operator name stands for.
    pub fn from_operator_name(name: &str) -> Option<ServoFaults> {
        Self::NAMES
            .into_iter()
            .find(|(_, n)| *n == name)
            .map(|(bit, _)| bit)
    }
}

bitflags::bitflags! {
    /// [`MasterState::buttons`] as a set: the mini-master's 12 function keys, key `k` at bit
    /// `k` ([`MasterButtons::key`]). The wire field stays a `u16`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct MasterButtons: u16 {
        /// The Estop key (right column, bottom row, on every screen of seed B.3.3).
        const ESTOP = 1 << 11;
        /// Every key is a defined bit, named or not.
        const _ = (1 << 12) - 1;
    }
}

impl MasterButtons {
    /// How many function keys the mini-master has.
    pub const COUNT: u32 = 12;

    /// Function key `k` (0-based, below [`MasterButtons::COUNT`]); no key for a larger `k`.
    pub const fn key(k: u32) -> MasterButtons {
        if k < Self::COUNT {
            MasterButtons::from_bits_retain(1 << k)
        } else {
            MasterButtons::empty()
        }
    }
}

/// `hmctr/master/state`: the mini-master as the host reads it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.MasterState.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct MasterState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Master joint angles, rad (encoder counts through config, filtered).
    pub joints: [f64; 6],
    /// Operator's handle twist in the slave base frame, scaled to the slave workspace.
    pub twist: [f64; 6],
    /// Gripper command from the squeeze bands: target opening, 0 (closed) … 1 (open).
    pub gripper: f64,
    /// Master frames that failed their checksum or framing, since start.
    pub bad_frames: u64,
    /// Samples whose handle twist was faster than the reader's bound (`twist_limit` in
    /// `minimaster.toml`) and was scaled down to it, since start: motion no hand makes (a
    /// glitch, a jump of the encoders) never reaches the servo as a command.
    pub twists_clipped: u64,
    /// Function keys held, bit per key ([`MasterButtons`] bits).
    pub buttons: u16,
    /// 1 while the handle's freeze button is held.
    pub freeze: u8,
    /// 1 while the RS-232 link answers within its timeout.
    pub link_healthy: u8,
    pub _pad: [u8; 4],
}

/// `hmctr/assist/twist`: the operator's twist after the assist chain.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.AssistedTwist.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct AssistedTwist {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The master sample this twist was computed from.
    pub source_master_seq: u64,
    /// Assisted twist, world frame.
    pub twist: [f64; 6],
    /// Per-axis scales applied, constraint frame `[x, y, z, rx, ry, rz]`.
    pub scales: [f64; 6],
    /// How far the phase is from its goal on `phase_axis`: m for the approach's distance to
    /// the plane or line, rad for an angle being aligned (magnitude); 0 when it waits for
    /// nothing.
    pub phase_error: f64,
    /// The accuracy that ends the phase, in the same unit.
    pub phase_tolerance: f64,
    /// Active functions ([`assist_fn`] bits).
    pub active: u8,
    /// [`AssistPhase`] as u8.
    pub phase: u8,
    /// [`PhaseAxis`] as u8: what the phase waits for.
    pub phase_axis: u8,
    pub _pad: [u8; 5],
}

/// `hmctr/assist/config`: the active assist definition (latched).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.AssistConfig.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct AssistConfig {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Goal point GP (planar) or task location (velocity), m.
    pub goal: [f64; 3],
    /// PP1 (planar) or LP1 (linear), m.
    pub p1: [f64; 3],
    /// PP2 (planar) or LP2 (linear), m.
    pub p2: [f64; 3],
    /// Reference wrench in the constraint frame (force assist).
    pub reference_wrench: [f64; 6],
    /// Velocity assist safe distance, m.
    pub safe_distance: f64,
    /// Scale of the constrained linear axes (seed: 0.1).
    pub linear_scale: f64,
    /// Scale of the constrained rotations (seed: 0.1).
    pub angular_scale: f64,
    /// Position accuracy of the approach phase, m.
    pub position_accuracy: f64,
    /// Rotation accuracy of the alignment phase, rad (seed: 0.06).
    pub rotation_accuracy: f64,
    /// [`assist_fn`] bits; 0 = no assist.
    pub functions: u8,
    /// [`force_axis`] bits: the axes force assist scales (v2).
    pub force_axes: u8,
    pub _pad: [u8; 6],
}

/// The sample's definition as the assist math reads it (`hmctr_assist::AssistChain`).
impl From<&AssistConfig> for AssistDefinition {
    fn from(c: &AssistConfig) -> Self {
        AssistDefinition {
            functions: c.functions,
            goal: c.goal,
            p1: c.p1,
            p2: c.p2,
            reference_wrench: c.reference_wrench,
            force_axes: c.force_axes,
            safe_distance: c.safe_distance,
            linear_scale: c.linear_scale,
            angular_scale: c.angular_scale,
            position_accuracy: c.position_accuracy,
            rotation_accuracy: c.rotation_accuracy,
        }
    }
}

/// `hmctr/executive/mode`: what the executive wants, on change and as a heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ExecutiveMode.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct ExecutiveMode {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The segment the servo should run in TRAJ (0 = none).
    pub segment_id: u64,
    /// Step number of the plan action in progress (0 = none).
    pub plan_step: u32,
    /// [`ControllerMode`] as u8.
    pub controller_mode: u8,
    /// [`FsmState`] as u8.
    pub fsm_state: u8,
    /// [`SubchainState`] as u8.
    pub subchain_state: u8,
    pub _pad: u8,
}

/// `hmctr/executive/segment`: a joint-space goal of a plan move (IK already solved).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.Segment.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct Segment {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Unique per executive run; the servo reports progress against it.
    pub segment_id: u64,
    /// Goal joint angles, rad.
    pub q_goal: [f64; 6],
    /// Time for the move, s (the plan's TimeDur).
    pub duration_s: f64,
    /// Gripper target opening 0 … 1 at the end of the move.
    pub gripper: f64,
    /// Plan step this segment belongs to.
    pub plan_step: u32,
    pub _pad: [u8; 4],
}

/// Timing of a fixed-rate loop, as the loop measured it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct LoopTiming {
    /// Cycles run since start.
    pub cycles: u64,
    /// Cycles that woke more than one period late.
    pub overruns: u64,
    /// Wake-up lateness of this cycle, ns.
    pub period_error_ns: i64,
    /// Worst wake-up lateness since start, ns.
    pub worst_period_error_ns: i64,
    /// Compute time of the previous cycle, ns.
    pub cycle_ns: u64,
    /// Worst compute time since start, ns.
    pub worst_cycle_ns: u64,
}

/// `hmctr/servo/state`: the arm as the servo sees it, every cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ServoState.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct ServoState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Measured joint angles, rad.
    pub q: [f64; 6],
    /// Measured joint rates, rad/s.
    pub qd: [f64; 6],
    /// Joint setpoint sent this cycle, rad.
    pub q_cmd: [f64; 6],
    /// Tool point position in the world frame, m (forward kinematics of `q`).
    pub tool_position: [f64; 3],
    /// Tool orientation in the world frame, quaternion `[x, y, z, w]`.
    pub tool_orientation: [f64; 4],
    /// Measured wrench at the F/T sensor.
    pub wrench: [f64; 6],
    /// Measured gripper opening 0 … 1.
    pub gripper: f64,
    /// Segment being run or last run (0 = none).
    pub segment_id: u64,
    /// Progress of that segment, 0 … 1 (time-based).
    pub segment_progress: f64,
    /// Resolved-rate singularity scale 0 … 1 (1 = far from singular).
    pub singularity_scale: f64,
    /// Loop timing of the cycle that published this sample.
    pub timing: LoopTiming,
    /// Inputs rejected (non-finite, out of range) since start.
    pub rejected_inputs: u64,
    /// Link frames that failed CRC or framing, since start.
    pub bad_frames: u64,
    /// [`ServoFaults`] bits.
    pub faults: u32,
    /// Times the arm link was lost (feedback older than the link timeout) since start.
    pub link_losses: u32,
    /// [`ControllerMode`] actually in force (PAUSE while stopping or e-stopped).
    pub mode: u8,
    /// [`MotionState`] as u8.
    pub motion: u8,
    /// 1 while the e-stop is latched.
    pub estop_latched: u8,
    /// 1 when `segment_id`'s move has finished (reached and settled).
    pub segment_done: u8,
    /// 1 while controller feedback is fresh.
    pub link_healthy: u8,
    /// [`Rejection`] as u8: the last input rejected (kind of `rejected_inputs`' last one).
    pub last_rejection: u8,
    pub _pad: [u8; 2],
}

/// `hmctr/safety/estop`: an e-stop or reset request; skips the executive.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.EstopRequest.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct EstopRequest {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Why, for the log and the operator.
    pub reason: Text<48>,
    /// [`EstopAction`] as u8.
    pub action: u8,
    /// [`EstopSource`] as u8.
    pub source: u8,
    pub _pad: [u8; 6],
}

/// `hmctr/sensor_head/state`: pan/tilt and laser range.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.SensorHeadState.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct SensorHeadState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Pan angle, rad.
    pub pan: f64,
    /// Tilt angle, rad.
    pub tilt: f64,
    /// LRF range, m (meaningful when `range_valid`).
    pub range: f64,
    /// LRF spot in the world frame, m.
    pub spot: [f64; 3],
    /// 1 when the LRF returned a range.
    pub range_valid: u8,
    /// 1 while the PTU link is healthy.
    pub ptu_healthy: u8,
    /// 1 while the LRF link is healthy.
    pub lrf_healthy: u8,
    pub _pad: [u8; 5],
}

/// Stereo image width, pixels (Bumblebee, seed 4.1.5).
pub const STEREO_WIDTH: usize = 640;
/// Stereo image height, pixels.
pub const STEREO_HEIGHT: usize = 480;

/// `hmctr/sensor_head/stereo`: one stereo pair, 8-bit grey. Large: loan it and fill in place.
/// It carries where the camera was (the head's calibrated frames at the pan/tilt of
/// exposure), so a consumer needs no head geometry of its own.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.StereoFrame.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct StereoFrame {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Pan at exposure, rad.
    pub pan: f64,
    /// Tilt at exposure, rad.
    pub tilt: f64,
    /// The camera frame (on the right lens, seed 4.1.1) in the world frame at exposure:
    /// position, m, and orientation `[x, y, z, w]`; NaN when pan/tilt are not known.
    pub camera_position: [f64; 3],
    pub camera_orientation: [f64; 4],
    /// CLOCK_MONOTONIC at exposure, ns (the camera's stamp; `stamp_ns` is publication).
    pub exposure_ns: u64,
    pub left: [u8; STEREO_WIDTH * STEREO_HEIGHT],
    pub right: [u8; STEREO_WIDTH * STEREO_HEIGHT],
}

/// Most parts one scan reports.
pub const MAX_PARTS: usize = 32;

/// One recognised part.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct Part {
    /// Size (part-kind specific: diameter, length, …), m.
    pub size: [f64; 3],
    /// Position in the world frame, m.
    pub position: [f64; 3],
    /// Orientation, quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Match score 0 … 1.
    pub score: f64,
    /// Part kind (catalogue index).
    pub kind: u32,
    pub _pad: [u8; 4],
}

/// `hmctr/autoscan/parts`: the temporary part list of one scan (seed 4.2.2's "temporary
/// C-list"), latched until the next scan's. A part is named by its index here and `scan_id`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.PartList.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct PartList {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The scan that found these parts (0: none yet).
    pub scan_id: u64,
    pub parts: [Part; MAX_PARTS],
    /// How many of `parts` are filled.
    pub count: u32,
    pub _pad: [u8; 4],
}

/// Most pan/tilt views one scan request names.
pub const MAX_SCAN_VIEWS: usize = 32;

wire_enum!(
    /// What an `hmctr/autoscan/control` request asks for.
    AutoscanControlKind {
        /// Scan: the `views` (or the head's current view when `view_count` is 0), looking for
        /// `part_kind` (or any) inside `roi` of each left image (or all of it).
        Start = 1,
        /// Stop the running scan; the temporary list stays as it was.
        Cancel = 2,
        /// The state and the last scan's result, in the reply's message.
        Status = 3,
    }
);

wire_enum!(
    /// Where a scan is (`hmctr/autoscan/state`).
    ScanStage {
        /// No scan running.
        Idle = 0,
        /// Pointing the head at a view and taking its pair.
        Capturing = 1,
        /// Dense stereo and the view's surface mesh.
        Ranging = 2,
        /// Fusing the view into the site's surface.
        Merging = 3,
        /// Finding catalogue parts in the merged surface.
        Recognising = 4,
        /// Finished: the temporary part list is the scan's.
        Done = 5,
        /// Stopped by an error (the message says which and why); the list is unchanged.
        Failed = 6,
        /// Stopped by a Cancel; the list is unchanged.
        Cancelled = 7,
    }
);

/// Bytes of the autoscan's state message.
pub const SCAN_MESSAGE_MAX: usize = 256;

/// `hmctr/autoscan/state`: progress of the current (or last) scan, on change and at 2 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.AutoscanState.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct AutoscanState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The current or last scan (0: none since start).
    pub scan_id: u64,
    /// Since the scan started (or how long it took), s.
    pub elapsed_s: f64,
    /// Memory the merged surface holds now, bytes, and its configured cap.
    pub volume_bytes: u64,
    pub volume_cap_bytes: u64,
    /// What is happening or, when failed, why.
    pub message: Text<SCAN_MESSAGE_MAX>,
    /// View being worked on (1-based) of `views`.
    pub view: u32,
    pub views: u32,
    /// Parts found so far.
    pub parts_found: u32,
    /// [`ScanStage`] as u8.
    pub stage: u8,
    pub _pad: [u8; 3],
}

/// A request on `hmctr/autoscan/control`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.AutoscanRequest.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct AutoscanRequest {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Start: pan, tilt of each view, rad.
    pub views: [[f64; 2]; MAX_SCAN_VIEWS],
    /// Start: the region of interest on the left image, pixels `[x, y, width, height]`
    /// (width 0: the whole image).
    pub roi: [u32; 4],
    /// Start: the catalogue index of the part to find, or `u32::MAX` for any part.
    pub part_kind: u32,
    /// Start: how many of `views` are used.
    pub view_count: u32,
    /// [`AutoscanControlKind`] as u8.
    pub kind: u8,
    /// [`RequestSource`] as u8.
    pub source: u8,
    pub _pad: [u8; 6],
}

/// The autoscan's answer to one [`AutoscanRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.AutoscanReply.v1")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct AutoscanReply {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Start: the new scan's id; otherwise the current or last one.
    pub scan_id: u64,
    pub message: Text<1024>,
    /// 1 when the request was carried out.
    pub accepted: u8,
    pub _pad: [u8; 7],
}

/// Bytes of text one request or reply carries. A longer text (a plan, a check report, a part
/// list) travels in several parts, each a [`TextPart`]; nothing is cut.
pub const TEXT_PART_MAX: usize = 8 * 1024;

/// Most bytes a text sent in parts may have in all (a receiver refuses more).
pub const TEXT_TOTAL_MAX: usize = 4 * 1024 * 1024;

/// One part of a text that may be longer than a sample: part `part` (0-based) of `parts`,
/// all with the same `transfer_id`.
///
/// The protocol, both ways: a text of up to [`TEXT_PART_MAX`] bytes goes in one part
/// (`parts` 1, or 0 in a request built with `Default`). A longer one is cut at character
/// boundaries ([`TextPart::split`]) and sent as parts 0, 1, … n-1 in order under one
/// non-zero `transfer_id`. `len` is the byte length of this part's text, so a part that
/// was cut (or is not UTF-8, or holds a NUL) is refused rather than read short. A receiver
/// ([`TextAssembly`]) refuses a part that arrives out of order, twice, or without the parts
/// before it, and drops the transfer: the sender starts again from part 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct TextPart {
    /// Which text the part belongs to (the sender's choice for a request; the reply id for a
    /// reply); 0 for a text in one part.
    pub transfer_id: u64,
    /// This part's text, UTF-8.
    pub text: Text<TEXT_PART_MAX>,
    /// Bytes of `text`.
    pub len: u32,
    /// Index of this part, from 0.
    pub part: u32,
    /// How many parts the whole text has (0 counts as 1).
    pub parts: u32,
    pub _pad: [u8; 4],
}

impl TextPart {
    /// `s` as parts of at most [`TEXT_PART_MAX`] bytes, cut at character boundaries (one
    /// part for an empty or short text). A text in several parts gets `transfer_id`, which
    /// must then be non-zero.
    pub fn split(s: &str, transfer_id: u64) -> Vec<TextPart> {
        let mut pieces = Vec::new();
        let mut rest = s;
        loop {
            let mut end = rest.len().min(TEXT_PART_MAX);
            while !rest.is_char_boundary(end) {
                end -= 1;
            }
            pieces.push(&rest[..end]);
            rest = &rest[end..];
            if rest.is_empty() {
                break;
            }
        }
        let n = pieces.len() as u32;
        pieces
            .into_iter()
            .enumerate()
            .map(|(k, p)| TextPart {
                transfer_id: if n > 1 { transfer_id } else { 0 },
                text: Text::new(p),
                len: p.len() as u32,
                part: k as u32,
                parts: n,
                _pad: [0; 4],
            })
            .collect()
    }

    /// A text that fits in one part, or `None`.
    pub fn whole(s: &str) -> Option<TextPart> {
        (s.len() <= TEXT_PART_MAX).then(|| TextPart::split(s, 0).remove(0))
    }

    /// How many parts the whole text has.
    pub fn count(&self) -> u32 {
        self.parts.max(1)
    }

    /// Whether more parts follow this one.
    pub fn more(&self) -> bool {
        self.part + 1 < self.count()
    }

    /// The part's text, refused when it is not `len` bytes (cut, not UTF-8, or a NUL in it).
    pub fn checked(&self) -> Result<&str, PartError> {
        let s = self.text.as_str();
        if s.len() == self.len as usize {
            Ok(s)
        } else {
            Err(PartError::Cut {
                part: self.part,
                parts: self.count(),
                said: self.len,
                got: s.len() as u32,
            })
        }
    }
}

/// Why a part of a text was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PartError {
    /// The part's text is not as long as it says.
    Cut {
        part: u32,
        parts: u32,
        said: u32,
        got: u32,
    },
    /// The header makes no sense: part ≥ parts, or several parts without a transfer id.
    BadHeader {
        part: u32,
        parts: u32,
        transfer_id: u64,
    },
    /// A part came that is not the next one of the transfer in progress.
    OutOfOrder {
        transfer_id: u64,
        part: u32,
        expected: u32,
        parts: u32,
    },
    /// A part after the first came, but its transfer is not in progress (its first part
    /// never arrived, or the receiver restarted or dropped it).
    Unknown {
        transfer_id: u64,
        part: u32,
        parts: u32,
    },
    /// The parts disagree on how many there are.
    CountChanged {
        transfer_id: u64,
        was: u32,
        now: u32,
    },
    /// The whole text would be longer than [`TEXT_TOTAL_MAX`].
    TooLong { bytes: usize },
}

impl core::fmt::Display for PartError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        const AGAIN: &str = "send the text again from its first part";
        match *self {
            PartError::Cut { part, parts, said, got } => write!(
                f,
                "part {} of {parts} says {said} bytes but carries {got} (cut, not UTF-8, or a NUL in it)",
                part + 1
            ),
            PartError::BadHeader { part, parts, transfer_id } => write!(
                f,
                "part {} of {parts} (transfer {transfer_id}) is not a valid part header",
                part + 1
            ),
            PartError::OutOfOrder { transfer_id, part, expected, parts } => write!(
                f,
                "transfer {transfer_id}: part {} of {parts} arrived where part {} was expected \
                 (a part is missing, repeated or out of order); the transfer is dropped: {AGAIN}",
                part + 1,
                expected + 1
            ),
            PartError::Unknown { transfer_id, part, parts } => write!(
                f,
                "transfer {transfer_id}: part {} of {parts} arrived, but no such transfer is in \
                 progress (its first part never arrived, or the receiver restarted): {AGAIN}",
                part + 1
            ),
            PartError::CountChanged { transfer_id, was, now } => write!(
                f,
                "transfer {transfer_id}: a part says {now} parts, the first said {was}; the \
                 transfer is dropped: {AGAIN}"
            ),
            PartError::TooLong { bytes } => write!(
                f,
                "the text is longer than {TEXT_TOTAL_MAX} bytes ({bytes} so far); refused"
            ),
        }
    }
}

impl std::error::Error for PartError {}

/// Long replies a server keeps for their later parts.
pub const KEPT_REPLIES: usize = 8;

/// The server's side of a reply sent in [`TextPart`]s: a reply whose text needs several
/// parts is kept under its transfer id until the client has fetched the rest; past
/// [`KEPT_REPLIES`] the oldest goes. Ids start from the clock, so a restarted server never
/// hands out an id a client still holds.
#[derive(Debug, Clone)]
pub struct KeptReplies<T> {
    kept: std::collections::VecDeque<(u64, T)>,
    last_id: u64,
}

impl<T> Default for KeptReplies<T> {
    fn default() -> Self {
        Self {
            kept: Default::default(),
            last_id: crate::monotonic_ns() | 1,
        }
    }
}

impl<T> KeptReplies<T> {
    /// The transfer id of a text in `parts` parts: 0 for one part, a fresh one otherwise.
    pub fn transfer_id(&mut self, parts: u32) -> u64 {
        if parts > 1 {
            self.last_id += 1;
            self.last_id
        } else {
            0
        }
    }

    /// Keeps `reply` under `id` (a reply in one part, id 0, is not kept).
    pub fn keep(&mut self, id: u64, reply: T) {
        if id == 0 {
            return;
        }
        if self.kept.len() == KEPT_REPLIES {
            self.kept.pop_front();
        }
        self.kept.push_back((id, reply));
    }

    /// The reply kept under `id`.
    pub fn get(&self, id: u64) -> Option<&T> {
        self.kept
            .iter()
            .find(|(k, _)| id != 0 && *k == id)
            .map(|(_, r)| r)
    }
}

/// Puts a text sent in [`TextPart`]s back together, in order, refusing gaps, repeats and
/// parts of another transfer.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TextAssembly {
    transfer_id: u64,
    parts: u32,
    next: u32,
    text: String,
}

impl TextAssembly {
    /// Starts a transfer with its first part.
    pub fn start(p: &TextPart) -> Result<TextAssembly, PartError> {
        if p.part != 0 {
            return Err(PartError::Unknown {
                transfer_id: p.transfer_id,
                part: p.part,
                parts: p.count(),
            });
        }
        let mut a = TextAssembly {
            transfer_id: p.transfer_id,
            parts: p.count(),
            next: 0,
            text: String::new(),
        };
        a.push(p)?;
        Ok(a)
    }

    /// Adds the next part; `Ok(true)` once the text is whole.
    pub fn push(&mut self, p: &TextPart) -> Result<bool, PartError> {
        if p.part >= p.count() || (p.count() > 1 && p.transfer_id == 0) {
            return Err(PartError::BadHeader {
                part: p.part,
                parts: p.count(),
                transfer_id: p.transfer_id,
            });
        }
        if p.transfer_id != self.transfer_id {
            return Err(PartError::Unknown {
                transfer_id: p.transfer_id,
                part: p.part,
                parts: p.count(),
            });
        }
        if p.count() != self.parts {
            return Err(PartError::CountChanged {
                transfer_id: p.transfer_id,
                was: self.parts,
                now: p.count(),
            });
        }
        if p.part != self.next {
            return Err(PartError::OutOfOrder {
                transfer_id: p.transfer_id,
                part: p.part,
                expected: self.next,
                parts: self.parts,
            });
        }
        let s = p.checked()?;
        if self.text.len() + s.len() > TEXT_TOTAL_MAX {
            return Err(PartError::TooLong {
                bytes: self.text.len() + s.len(),
            });
        }
        self.text.push_str(s);
        self.next += 1;
        Ok(self.is_whole())
    }

    /// The transfer this assembles.
    pub fn transfer_id(&self) -> u64 {
        self.transfer_id
    }

    /// The part expected next (0-based).
    pub fn next_part(&self) -> u32 {
        self.next
    }

    /// How many parts the text has.
    pub fn parts(&self) -> u32 {
        self.parts
    }

    /// Every part has arrived.
    pub fn is_whole(&self) -> bool {
        self.next == self.parts
    }

    /// The text (whole once [`TextAssembly::is_whole`]).
    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn into_text(self) -> String {
        self.text
    }
}

/// A one-line `message` that fits in `Text<N>`, and the body to send with it: a message too
/// long for its field is cut there with "…" and carried whole at the top of the body, so an
/// operator still reads all of it.
pub fn fit_message<const N: usize>(message: &str, body: &str) -> (Text<N>, String) {
    if message.len() <= N {
        return (Text::new(message), body.to_string());
    }
    const MORE: &str = " …";
    let mut end = N.saturating_sub(MORE.len());
    while !message.is_char_boundary(end) {
        end -= 1;
    }
    let full = if body.is_empty() {
        message.to_string()
    } else {
        format!("{message}\n{body}")
    };
    (Text::new(&format!("{}{MORE}", &message[..end])), full)
}

/// A request on `hmctr/executive/control`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ExecutiveRequest.v3")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct ExecutiveRequest {
    pub seq: u64,
    pub stamp_ns: u64,
    /// ReplyPart: the reply whose part is wanted (its `body.transfer_id`).
    pub reply_id: u64,
    /// LoadPlan, CheckPlan: the plan text; DefineAssist: the definition. A text longer than
    /// [`TEXT_PART_MAX`] is sent as several requests of the same kind, one part each
    /// ([`TextPart`]); the executive answers the last one.
    pub text: TextPart,
    /// The plan's file name, for messages (LoadPlan, CheckPlan; read from the first part).
    pub name: Text<64>,
    /// ReplyPart: which part of reply `reply_id` (0-based).
    pub reply_part: u32,
    /// [`ControlKind`] as u8.
    pub kind: u8,
    /// [`Stimulus`] as u8 (kind Stimulus).
    pub stimulus: u8,
    /// [`RequestSource`] as u8.
    pub source: u8,
    /// [`assist_fn`] bits (kind SelectAssist).
    pub assist_functions: u8,
    /// [`RequestFlags`] bits.
    pub flags: u8,
    pub _pad: [u8; 7],
}

bitflags::bitflags! {
    /// [`ExecutiveRequest::flags`] as a set. The wire field stays a `u8`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct RequestFlags: u8 {
        /// Accept the seed's known typos (`teleoop_assist`) when parsing a plan.
        const LEGACY_TYPOS = 1 << 0;
    }
}

wire_enum!(
    /// What a plan step does ([`StepStatus::action`]).
    StepAction { Move = 1, TeleopManual = 2, TeleopAssist = 3 }
);

wire_enum!(
    /// Where a plan step is ([`StepStatus::state`]).
    StepState {
        /// Not reached yet in this run.
        Pending = 0,
        /// The action in progress, the plan running.
        Running = 1,
        /// Finished in this run.
        Done = 2,
        /// The action in progress, but the plan is paused (or interrupted): it waits for
        /// Continue.
        Paused = 3,
    }
);

/// One plan step's progress, as the executive reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, PlacementDefault)]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct StepStatus {
    /// The plan's step number.
    pub number: u32,
    /// [`StepAction`] as u8.
    pub action: u8,
    /// [`StepState`] as u8.
    pub state: u8,
    pub _pad: [u8; 2],
}

/// Plan steps one reply carries; a longer plan's steps come page by page, with the body's
/// parts (reply part k holds steps `k·STEP_PAGE …`).
pub const STEP_PAGE: usize = 256;

/// The executive's answer to one [`ExecutiveRequest`]. Every answer carries the executive's
/// state after the request as fields; Status and ShowPlan add the plan's steps.
///
/// Long output (a check report, the plan text, messages) is in `body`. When it does not fit
/// (`body.parts` > 1), or the steps do not ([`STEP_PAGE`]), the reply is part 0 of
/// `body.parts`; ask for the others with ControlKind::ReplyPart, `reply_id` =
/// `body.transfer_id`, `reply_part` = 1, 2, …. The executive keeps the last few long
/// replies for that.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ExecutiveReply.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct ExecutiveReply {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The segment of the move in progress (0 = none).
    pub segment_id: u64,
    /// Longer output (check report, plan text, status messages), one part of it.
    pub body: TextPart,
    /// One line for the operator: what happened or why not. A longer one ends in "…" and is
    /// whole at the top of the body.
    pub message: Text<160>,
    /// The loaded plan's file name (empty: none loaded).
    pub plan_name: Text<64>,
    /// Steps `steps_first …` of the loaded plan (Status, ShowPlan): `steps_len` are filled.
    pub steps: [StepStatus; STEP_PAGE],
    /// Steps in the loaded plan (0 = none loaded).
    pub plan_steps: u32,
    /// Index in the plan of `steps[0]`.
    pub steps_first: u32,
    /// Entries of `steps` filled.
    pub steps_len: u32,
    /// Index of the next action FetchandParse issues.
    pub cursor: u32,
    /// Step number of the action in progress (0 = none).
    pub step_in_progress: u32,
    /// Actions issued and completed in this run of the plan (the journal's).
    pub issued: u32,
    pub completed: u32,
    /// 1 accepted, 0 refused.
    pub accepted: u8,
    /// [`FsmState`] after the request.
    pub fsm_state: u8,
    /// [`SubchainState`] after the request.
    pub subchain_state: u8,
    /// [`ControllerMode`] the executive asks the servo for.
    pub controller_mode: u8,
    /// [`assist_fn`] bits the assist service was last given.
    pub assist_in_force: u8,
    /// [`assist_fn`] bits the operator chose for teleoperation.
    pub operator_assist: u8,
    /// [`assist_fn`] bits of the operator's definition (0 = none defined).
    pub operator_defined: u8,
    pub _pad: [u8; 5],
}

impl Default for ExecutiveReply {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            segment_id: 0,
            body: TextPart::default(),
            message: Text::default(),
            plan_name: Text::default(),
            steps: [StepStatus::default(); STEP_PAGE],
            plan_steps: 0,
            steps_first: 0,
            steps_len: 0,
            cursor: 0,
            step_in_progress: 0,
            issued: 0,
            completed: 0,
            accepted: 0,
            fsm_state: 0,
            subchain_state: 0,
            controller_mode: 0,
            assist_in_force: 0,
            operator_assist: 0,
            operator_defined: 0,
            _pad: [0; 5],
        }
    }
}

impl ExecutiveReply {
    /// The filled entries of `steps`.
    pub fn step_page(&self) -> &[StepStatus] {
        &self.steps[..(self.steps_len as usize).min(STEP_PAGE)]
    }
}

wire_enum!(
    /// What an `hmctr/sensor_head/control` request asks for.
    HeadControlKind {
        /// Pan/tilt, link health, the latest range and spot, the geometry in use (body).
        Status = 1,
        /// Point the head: `values[0]` pan, `values[1]` tilt, rad. Answered once there.
        Point = 2,
        /// Aim the laser at the world point `values` (m), with the calibrated geometry.
        Aim = 3,
        /// One fresh range reading and its spot.
        Range = 4,
        /// A fresh range, recorded as the next spot for the manual modeler.
        Mark = 5,
        /// Forget the recorded spots.
        ClearMarks = 6,
        /// Model a `part_kind` of `nominal_size_in` and `schedule` from the recorded spots
        /// (pipe: its two ends; tee: run end, run end, branch end; elbow: end, bend, end) and
        /// add it to the master part list.
        Model = 7,
        /// The master part list, in the reply's body.
        Parts = 8,
        /// Save the master part list to the model file `path`.
        Save = 9,
        /// Load the model file `path`: it replaces the list only if all of it is good.
        Load = 10,
        /// Run the calibration procedure (seed 4.3) against the grid panel and the room;
        /// the result is stored and used from then on.
        Calibrate = 11,
        /// Part `reply_part` of the long reply `reply_id`.
        ReplyPart = 12,
        /// Insert the parts `part_mask` (bit k: part k) of scan `scan_id`'s temporary part
        /// list (`hmctr/autoscan/parts`) into the master part list: all of them, or none if
        /// one collides with a part already there or another of them.
        Accept = 13,
    }
);

wire_enum!(
    /// The parts the manual modeler places (seed 4.2.2).
    ModelPartKind { Pipe = 1, Tee = 2, Elbow90 = 3, Elbow45 = 4 }
);

/// Longest model file path a sensor-head request carries, bytes.
pub const HEAD_PATH_MAX: usize = 256;

/// A request on `hmctr/sensor_head/control`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.SensorHeadRequest.v3")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct SensorHeadRequest {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Point: pan, tilt (rad), unused. Aim: the world point, m.
    pub values: [f64; 3],
    /// Model: nominal pipe size, inches (1, 2, 2.5, 3, 4).
    pub nominal_size_in: f64,
    /// ReplyPart: the reply whose part is wanted (its `body.transfer_id`).
    pub reply_id: u64,
    /// Accept: the scan whose temporary part list is meant.
    pub scan_id: u64,
    /// Save, Load: the model file (as the sensor-head service sees the file system).
    pub path: Text<HEAD_PATH_MAX>,
    /// ReplyPart: which part of reply `reply_id` (0-based).
    pub reply_part: u32,
    /// Accept: bit k set for part k of the temporary list.
    pub part_mask: u32,
    /// [`HeadControlKind`] as u8.
    pub kind: u8,
    /// Model: [`ModelPartKind`] as u8.
    pub part_kind: u8,
    /// Model: pipe schedule, 40 or 80.
    pub schedule: u8,
    /// [`RequestSource`] as u8.
    pub source: u8,
    pub _pad: [u8; 4],
}

/// The sensor head's answer to one [`SensorHeadRequest`]. A body longer than one part (the
/// part list, a calibration report) comes as part 0 of `body.parts`: ask for the others with
/// HeadControlKind::ReplyPart, as for [`ExecutiveReply`].
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.SensorHeadReply.v2")]
#[repr(C)]
#[derive(FromBytes, IntoBytes, Immutable)]
pub struct SensorHeadReply {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Pan and tilt after the request, rad.
    pub pan: f64,
    pub tilt: f64,
    /// LRF range, m (meaningful when `range_valid`).
    pub range: f64,
    /// The LRF spot in the world frame, m (meaningful when `range_valid`).
    pub spot: [f64; 3],
    /// Longer output (status, the part list), one part of it.
    pub body: TextPart,
    /// One line for the operator: what happened or why not. A longer one ends in "…" and is
    /// whole at the top of the body.
    pub message: Text<160>,
    /// Parts in the master part list after the request.
    pub parts: u32,
    /// 1 accepted, 0 refused.
    pub accepted: u8,
    /// 1 when `range` and `spot` hold a reading.
    pub range_valid: u8,
    /// Spots recorded for the modeler after the request.
    pub marks: u8,
    /// 1 while the pan/tilt unit answers.
    pub ptu_healthy: u8,
    /// 1 while the range finder answers.
    pub lrf_healthy: u8,
    /// 1 when a calibration is in use (0: the nominal geometry).
    pub calibrated: u8,
    pub _pad: [u8; 6],
}

#[cfg(test)]
mod part_tests {
    use super::*;

    #[test]
    fn a_long_text_splits_at_char_boundaries_and_reassembles() {
        // Multi-byte characters straddle every part boundary.
        let text: String = (0..3 * TEXT_PART_MAX / 2)
            .map(|i| if i % 7 == 0 { 'é' } else { 'a' })
            .collect();
        let parts = TextPart::split(&text, 42);
        assert!(parts.len() > 1);
        assert!(parts
            .iter()
            .all(|p| p.transfer_id == 42 && p.count() == parts.len() as u32));
        let mut a = TextAssembly::start(&parts[0]).unwrap();
        for p in &parts[1..] {
            assert!(!a.is_whole());
            a.push(p).unwrap();
        }
        assert!(a.is_whole());
        assert_eq!(a.into_text(), text);
        // Short and empty texts are one part without a transfer id.
        for s in ["", "hello"] {
            let p = TextPart::split(s, 9);
            assert_eq!(
                (p.len(), p[0].transfer_id, p[0].checked().unwrap()),
                (1, 0, s)
            );
            assert!(TextAssembly::start(&p[0]).unwrap().is_whole());
        }
        // A request built with Default is an empty text in one part.
        assert!(TextAssembly::start(&TextPart::default())
            .unwrap()
            .is_whole());
    }

    #[test]
    fn gaps_repeats_strangers_and_cut_parts_are_refused() {
        let text = "x".repeat(3 * TEXT_PART_MAX + 5);
        let parts = TextPart::split(&text, 7);
        assert_eq!(parts.len(), 4);
        // A gap: part 3 after part 1.
        let mut a = TextAssembly::start(&parts[0]).unwrap();
        let e = a.push(&parts[2]).unwrap_err();
        assert_eq!(
            e,
            PartError::OutOfOrder {
                transfer_id: 7,
                part: 2,
                expected: 1,
                parts: 4
            }
        );
        assert!(
            e.to_string()
                .contains("part 3 of 4 arrived where part 2 was expected"),
            "{e}"
        );
        // A repeat.
        let mut a = TextAssembly::start(&parts[0]).unwrap();
        a.push(&parts[1]).unwrap();
        assert!(matches!(
            a.push(&parts[1]),
            Err(PartError::OutOfOrder { .. })
        ));
        // A later part without its first.
        let e = TextAssembly::start(&parts[1]).unwrap_err();
        assert!(
            e.to_string().contains("no such transfer is in progress"),
            "{e}"
        );
        // Another transfer's part.
        let other = TextPart {
            transfer_id: 8,
            ..parts[1]
        };
        assert!(matches!(a.push(&other), Err(PartError::Unknown { .. })));
        // A part whose text is shorter than it says (a sender that cut it).
        let mut cut = parts[2];
        cut.len += 1;
        let e = a.push(&cut).unwrap_err();
        assert!(matches!(e, PartError::Cut { .. }), "{e}");
        // Several parts without a transfer id; a part index past the count.
        let bad = TextPart {
            transfer_id: 0,
            ..parts[0]
        };
        assert!(matches!(
            TextAssembly::start(&bad),
            Err(PartError::BadHeader { .. })
        ));
        let bad = TextPart {
            part: 4,
            ..parts[3]
        };
        assert!(matches!(a.push(&bad), Err(PartError::BadHeader { .. })));
    }

    #[test]
    fn a_long_message_is_cut_with_a_mark_and_kept_whole_in_the_body() {
        let long = "é".repeat(100);
        let (m, body) = fit_message::<160>(&long, "report");
        assert!(m.as_str().ends_with(" …") && m.as_str().len() <= 160);
        assert_eq!(body, format!("{long}\nreport"));
        let (m, body) = fit_message::<160>("short", "report");
        assert_eq!((m.as_str(), body.as_str()), ("short", "report"));
    }
}

#[cfg(test)]
mod flag_tests {
    use super::{MasterButtons, RequestFlags, ServoFaults};
    use bitflags::Flags;

    /// Every named flag is one bit of its own, and its bitflags name leads back to it.
    fn distinct_bits_and_names_round_trip<F: Flags>()
    where
        F::Bits: Into<u32>,
    {
        let mut all = 0u32;
        for flag in F::FLAGS.iter().filter(|f| f.is_named()) {
            let bits: u32 = flag.value().bits().into();
            assert_eq!(bits.count_ones(), 1, "{}", flag.name());
            assert_eq!(all & bits, 0, "{} shares a bit", flag.name());
            all |= bits;
            let name = flag.name();
            let back: u32 = F::from_name(name).expect(name).bits().into();
            assert_eq!(back, bits, "{name}");
        }
    }

    #[test]
    fn every_flag_type_has_distinct_bits_and_names_that_round_trip() {
        distinct_bits_and_names_round_trip::<ServoFaults>();
        distinct_bits_and_names_round_trip::<MasterButtons>();
        distinct_bits_and_names_round_trip::<RequestFlags>();
    }

    #[test]
    fn every_fault_has_one_operator_name_in_bit_order() {
        assert_eq!(ServoFaults::NAMES.len(), ServoFaults::all().iter().count());
        let mut all = ServoFaults::empty();
        for (bit, name) in ServoFaults::NAMES {
            assert_eq!(bit.bits().count_ones(), 1, "{name}");
            assert!(!all.intersects(bit), "{name} shares a bit");
            assert!(bit.bits() > all.bits(), "{name} out of bit order");
            all |= bit;
            // The operator name is the flag's own name, lower case with dashes.
            let flag = bit.iter_names().next().unwrap().0;
            assert_eq!(flag.to_lowercase().replace('_', "-"), name);
            assert_eq!(ServoFaults::from_operator_name(name), Some(bit));
            assert_eq!(bit.names().collect::<Vec<_>>(), [name]);
        }
        assert_eq!(all, ServoFaults::all());
        assert_eq!(
            all.bits(),
            (1 << ServoFaults::NAMES.len()) - 1,
            "a gap in the bits"
        );
        let set = ServoFaults::ESTOP | ServoFaults::NOT_ARMED | ServoFaults::LINK_STALE;
        assert_eq!(
            ServoFaults::from_bits_retain(set.bits())
                .names()
                .collect::<Vec<_>>(),
            ["link-stale", "estop", "not-armed"]
        );
        assert_eq!(ServoFaults::empty().names().count(), 0);
        // A bit from a newer servo is kept, and has no name here.
        let newer = ServoFaults::from_bits_retain((1 << 31) | ServoFaults::ESTOP.bits());
        assert_eq!(newer.bits(), (1 << 31) | (1 << 2));
        assert_eq!(newer.names().collect::<Vec<_>>(), ["estop"]);
        assert_eq!(ServoFaults::from_operator_name("no-such-fault"), None);
    }

    #[test]
    fn every_master_key_is_its_own_bit() {
        let mut all = MasterButtons::empty();
        for k in 0..MasterButtons::COUNT {
            let key = MasterButtons::key(k);
            assert_eq!(key.bits(), 1 << k);
            assert!(!all.intersects(key));
            all |= key;
        }
        assert_eq!(all, MasterButtons::all());
        assert_eq!(MasterButtons::key(11), MasterButtons::ESTOP);
        assert_eq!(
            MasterButtons::key(MasterButtons::COUNT),
            MasterButtons::empty()
        );
        assert!(MasterButtons::from_bits_retain(0x0801).contains(MasterButtons::ESTOP));
    }
}
