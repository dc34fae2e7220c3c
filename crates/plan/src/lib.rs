//! HMCTR task plan files: the format the task planner writes and the executive runs
//! (seed report §2.3 Fig. 3, Appendix B.4 Fig. B-14), and the plan checker (the seed's
//! "Check and download plan").
//!
//! # Format
//!
//! One step per line; blank lines are ignored and `#` starts a comment anywhere.
//! Fields are separated by tabs (Fig. 3) or spaces (Fig. B-14):
//!
//! ```text
//! <step> move x <mm> y <mm> z <mm> roll <deg> pitch <deg> yaw <deg> Gripper <%> TimeDuration <s>
//! <step> teleop_manual
//! <step> teleop_assist [assist definition]
//! ```
//!
//! * Step numbers are ≥ 1 and strictly increase; a gap (Fig. B-14 has no step 8) is
//!   accepted with a [`PlanWarning`].
//! * `move` keys may come in any order, each exactly once. x y z: tool point, world
//!   frame, mm. roll pitch yaw: degrees, `R = Rz(roll)·Ry(pitch)·Rx(yaw)` (as
//!   `hmctr_kinematics::pose_from_plan_mm_deg`). `Gripper`: percent open, 0–100.
//!   `TimeDuration` (or `TimeDur`, as B-14 spells it): seconds, > 0.
//! * Values are SI inside ([`Move`], [`AssistDef`]); each move remembers its separator
//!   and duration keyword ([`MoveStyle`]) so that [`write()`] reproduces the source.
//! * `teleoop_assist` (B-14's typo) is refused with a did-you-mean hint unless
//!   [`ParseOptions::legacy_typos`] is set; then it reads as `teleop_assist` with a
//!   warning.
//!
//! ## Assist definitions (superset of the seed)
//!
//! The seed's assistance planner includes "velocity maps … in the task plan" but shows no
//! syntax. Here a `teleop_assist` step may carry key–value pairs after the action:
//!
//! | key | values | unit | used by |
//! |---|---|---|---|
//! | `function` | `planar`, `linear`, `velocity`, `force`, joined with `+` | — | required |
//! | `gp` | x y z (goal point GP / task location) | mm | planar (required), velocity (required), linear (optional) |
//! | `p1`, `p2` | x y z (PP1, PP2 or LP1, LP2) | mm | planar, linear (required) |
//! | `safe` | distance from GP where velocity scaling starts, > 0 | mm | velocity (required) |
//! | `linear_scale`, `angular_scale` | scale of the constrained axes, (0, 1] | — | planar, linear (optional; executive default 0.1) |
//! | `wrench` | Fx Fy Fz Mx My Mz reference | N, N·m | force (required) |
//! | `force_axes` | the axes force assist scales: `fx`, `fy`, `fz`, `mx`, `my`, `mz` joined with `+`, or `all` | — | force (optional; default all six, as the seed: a zero reference holds that force at zero) |
//!
//! Planar needs gp, p1, p2 pairwise ≥ 1 mm apart and not collinear; linear needs p1 and
//! p2 ≥ 1 mm apart (see [`AssistDef::validate`]). A key none of the selected functions
//! reads is kept but warned about (`safe and wrench are not used by function planar`:
//! probably a forgotten `+velocity+force`). A `teleop_assist` without keys has no definition (the
//! operator picks the functions on the mini-master).
//!
//! ```
//! use hmctr_plan::{parse, write, Action, ParseOptions};
//!
//! let text = "\
//! 17 move x 1238.3 y -31.8 z 1080.7 roll -0.4 pitch -1.9 yaw 179.7 Gripper 70 TimeDur 15
//! 18 teleop_assist function planar+velocity gp 1288.3 -32.1 1082.3 \
//! p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1180.7 safe 50 linear_scale 0.1 angular_scale 0.1
//! ";
//! let plan = parse(text, &ParseOptions::new("plan.txt")).unwrap();
//! let Action::TeleopAssist(Some(def)) = &plan.steps[1].action else { panic!() };
//! let gp = def.goal_m.unwrap(); // SI: metres
//! assert!((gp[0] - 1.2883).abs() < 1e-12 && (gp[2] - 1.0823).abs() < 1e-12);
//! assert!((def.safe_distance_m.unwrap() - 0.05).abs() < 1e-12);
//! use hmctr_domain::assist_fn::{PLANAR, VELOCITY};
//! assert_eq!(def.functions_bits(), PLANAR | VELOCITY);
//! // Teleop lines take the separator of the move before them, so this is byte-exact.
//! assert_eq!(write(&plan), text);
//! ```
//!
//! # Errors
//!
//! [`parse`] stops at the first problem and points at the offending token with a 1-based
//! line and column:
//!
//! ```text
//! plan.txt:18:4: unknown action "teleoop_assist", expected move, teleop_manual or teleop_assist (did you mean "teleop_assist"?)
//! plan.txt:3:62: unknown key "Griper" for move, expected x, y, z, roll, pitch, yaw, Gripper, TimeDuration or TimeDur (did you mean "Gripper"?)
//! plan.txt:1:10: x: "14a0.8" is not a number
//! plan.txt:5:70: Gripper 120 is outside 0–100 (percent open)
//! plan.txt:2:1: step 1 after step 2: step numbers must increase
//! ```
//!
//! Other errors: a missing or duplicate key, a non-finite number (`inf`, `NaN`, `1e999`),
//! a duration ≤ 0, a missing step number or action, stray words after a step
//! (`unexpected "61" where a move key was expected`), an invalid assist definition, and
//! a file without steps.
//!
//! # Writer precision
//!
//! [`write()`] prints each number with the fewest decimals that [`parse`] reads back to
//! the identical `f64` — at least one decimal for mm and degrees (`1420.8`, `-265.0`,
//! `9.0`, as the seed prints them), none forced for percent, seconds, N, N·m, scales and
//! `safe` (`Gripper 70`, `TimeDur 15`, `safe 50`) — and at most 9 decimals (values
//! needing more are rounded there). So any plan read from a file is written back with
//! the file's own digits, and `parse(write(plan))` gives `plan` back exactly. Comments,
//! blank lines and the legacy typo are not kept: `teleoop_assist` is written as
//! `teleop_assist`.
//!
//! # Checker
//!
//! [`check`] walks the plan from given joints, as the executive would, and gives an
//! Ok / Warning / Error verdict per step (reachability, IK branch, joint speed and
//! acceleration of the quintic profile, gripper); [`CheckReport`] displays as an
//! operator-readable table.

#![warn(missing_docs)]

mod assist;
mod check;
mod error;
mod model;
mod parse;
mod units;
mod write;

pub use assist::{AssistDef, AssistDefError, AssistFunctions, MIN_POINT_SEPARATION_M};
pub use check::{
    assumed_start, branch_text, check, scale_durations, CheckOptions, CheckReport, StepReport,
    Verdict, PEAK_ACC_FACTOR, PEAK_SPEED_FACTOR,
};
pub use error::{did_you_mean, edit_distance, PlanError};
pub use model::{
    Action, DurationKey, Move, MoveStyle, Plan, PlanWarning, Separator, Step, WarningKind,
};
pub use parse::{
    parse, parse_assist_definition, ParseOptions, ACTIONS, ASSIST_KEYS, LEGACY_TYPOS, MOVE_KEYS,
};
pub use write::write;
