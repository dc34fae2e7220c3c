//! The plan as data: steps and actions, in SI units.

use hmctr_kinematics::Rpy;
use nalgebra::{Isometry3, Translation3};

use crate::assist::AssistDef;

/// A parsed task plan: the steps in file order, plus what the parser noticed but accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Steps in file order; step numbers strictly increase.
    pub steps: Vec<Step>,
    /// Accepted oddities (missing step numbers, legacy typos), in line order.
    pub warnings: Vec<PlanWarning>,
}

/// One numbered line of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The step number written at the start of the line (≥ 1).
    pub number: u32,
    /// What the step does.
    pub action: Action,
    /// 1-based line in the source file (for messages); the writer ignores it.
    pub line: usize,
}

/// What a step does.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Autonomous move to a tool pose (`move`).
    Move(Move),
    /// A planned episode of pure teleoperation (`teleop_manual`).
    TeleopManual,
    /// A planned episode of teleoperation with assist functions (`teleop_assist`),
    /// optionally with the assist definition ("velocity map") the episode uses.
    TeleopAssist(Option<AssistDef>),
}

impl Action {
    /// The plan-file keyword of the action (the corrected spelling for `teleop_assist`).
    pub fn keyword(&self) -> &'static str {
        match self {
            Action::Move(_) => "move",
            Action::TeleopManual => "teleop_manual",
            Action::TeleopAssist(_) => "teleop_assist",
        }
    }
}

/// A `move` step, SI units inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    /// Tool point in the world frame, m (file: `x y z` in mm).
    pub position_m: [f64; 3],
    /// Tool orientation `[roll, pitch, yaw]`, rad, with `R = Rz(roll)·Ry(pitch)·Rx(yaw)`
    /// (file: degrees).
    pub rpy_rad: [f64; 3],
    /// Gripper opening, 0 = closed … 1 = open (file: `Gripper` in percent).
    pub gripper: f64,
    /// Time for the move, s (file: `TimeDuration` or `TimeDur`).
    pub duration_s: f64,
    /// How the line was spelt, so that writing reproduces the source file.
    pub style: MoveStyle,
}

impl Move {
    /// A move with the Fig. 3 spelling (tabs, `TimeDuration`).
    pub fn new(position_m: [f64; 3], rpy_rad: [f64; 3], gripper: f64, duration_s: f64) -> Self {
        Self {
            position_m,
            rpy_rad,
            gripper,
            duration_s,
            style: MoveStyle::default(),
        }
    }

    /// The target tool pose in the world frame (what
    /// `hmctr_kinematics::pose_from_plan_mm_deg` gives for the file's numbers).
    pub fn pose(&self) -> Isometry3<f64> {
        let [x, y, z] = self.position_m;
        let [roll, pitch, yaw] = self.rpy_rad;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            Rpy::new(roll, pitch, yaw).to_quaternion(),
        )
    }
}

/// The spelling of one `move` line. Carries no meaning; it only lets the writer
/// reproduce the seed's two dialects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MoveStyle {
    /// What separates the fields of the line.
    pub separator: Separator,
    /// Which keyword names the duration.
    pub duration_key: DurationKey,
}

/// Field separator of a line. Inside a field (`x 1420.8`) it is always one space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Separator {
    /// Fig. 3: `1<TAB>move<TAB>x 1420.8<TAB>y 395.5…`.
    #[default]
    Tab,
    /// Fig. B-14: `1 move x -265.0 y 1400.0…`.
    Space,
}

impl Separator {
    /// The separator text.
    pub fn as_str(self) -> &'static str {
        match self {
            Separator::Tab => "\t",
            Separator::Space => " ",
        }
    }
}

/// Keyword of a move's duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DurationKey {
    /// `TimeDuration` (Fig. 3).
    #[default]
    TimeDuration,
    /// `TimeDur` (Fig. B-14).
    TimeDur,
}

impl DurationKey {
    /// The keyword text.
    pub fn as_str(self) -> &'static str {
        match self {
            DurationKey::TimeDuration => "TimeDuration",
            DurationKey::TimeDur => "TimeDur",
        }
    }
}

/// Something the parser accepted but the operator should know about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanWarning {
    /// 1-based source line.
    pub line: usize,
    /// What was noticed, in operator words.
    pub message: String,
    /// Which rule produced it (lets the checker avoid reporting a gap twice).
    pub kind: WarningKind,
}

/// Kind of a [`PlanWarning`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarningKind {
    /// One or more step numbers are missing before this line's step.
    StepGap,
    /// A known misspelling of the seed (`teleoop_assist`) was read as the real keyword.
    LegacyTypo,
    /// An assist definition gives keys none of its functions reads.
    UnusedAssistKey,
}
