//! Operator scripts: what a simulated operator does with the mini-master,
//! over time.
//!
//! # Format
//!
//! Plain text, one command per line. `#` starts a comment (to the end of the
//! line, outside quotes); blank lines are ignored. Every command starts with
//! its time `T`, in seconds from the start of the script (`0`, `1.5`, …);
//! times must not decrease from one line to the next. Angles are in
//! degrees, joints listed base to wrist (azimuth, shoulder, elbow, wrist
//! pitch, wrist yaw, wrist roll), and must lie inside the joint ranges of
//! the sim's config.
//!
//! | command                               | effect                                                   |
//! |---------------------------------------|----------------------------------------------------------|
//! | `T joints J1 J2 J3 J4 J5 J6`          | put the handle at these joint angles at once              |
//! | `T move DURATION J1 J2 J3 J4 J5 J6`   | move linearly in joint space to these angles over DURATION s (a later `joints`/`move` takes over) |
//! | `T key K [HOLD_S]`                    | press function key K (0..11) for HOLD_S s (default 0.2)   |
//! | `T key K [HOLD_S] until "TEXT" [TIMEOUT_S]` | press K, then wait as `wait-screen` does until TEXT has stayed on the screen for 2 s; while it is not there, press again every 3 s, as a person whose press was lost would (each repeat counted in `status`'s `key_repeats`) |
//! | `T freeze on\|off`                    | press / release the handle's freeze button                |
//! | `T squeeze open\|close\|none`         | gripper bands pushed open / squeezed closed / let go      |
//! | `T wait-screen "TEXT" [TIMEOUT_S]`    | pause the script clock until some LCD line contains TEXT (default timeout 10 s; on timeout log an error and go on) |
//! | `T end`                               | stop playing; the master keeps answering polls in its final state |
//! | `T loop`                              | play again from the first line, its times counted from now (an operator who does the job each time it comes round) |
//!
//! The script clock runs with the wall clock except while a `wait-screen`
//! waits: then it stands still, so a `move` in progress pauses and later
//! times shift by the wait. A key press already in progress still releases
//! on time. After the last line (or `end`) the master stays as it is.
//!
//! Example:
//!
//! ```text
//! # hold still, then nudge the azimuth
//! 0.0  joints 0 45 -90 45 0 0
//! 1.0  wait-screen "TELEOP" 5
//! 1.0  key 2            # 0.2 s press
//! 2.0  move 1.5 10 45 -90 45 0 0
//! 4.0  freeze on
//! 4.5  joints 0 45 -90 45 0 0
//! 5.0  freeze off
//! 6.0  end
//! ```
//!
//! A script with an error is refused before the sim starts; the message
//! names the file, the line and what was expected.

use std::path::Path;
use std::time::Duration;

use hmctr_master_link::{FUNCTION_KEYS, JOINTS};
use tracing::{error, info};

use super::model::{MasterModel, Squeeze, DEFAULT_KEY_HOLD_S, MAX_KEY_HOLD_S};

/// Default `wait-screen` timeout, s.
pub const DEFAULT_WAIT_TIMEOUT_S: f64 = 10.0;
/// How long a `key … until` waits for the screen before pressing again: a person who sees no
/// answer to a key presses it again after a moment.
pub const REPRESS_AFTER: Duration = Duration::from_secs(3);
/// How long the answer of a `key … until` must stay on the screen: a screen that comes back
/// (an episode resumed after its Next was lost in a restart) is pressed again.
pub const ANSWER_SETTLES: Duration = Duration::from_secs(2);
/// Longest time, `move` duration or `wait-screen` timeout accepted, s.
const MAX_SECONDS: f64 = 24.0 * 3600.0;

/// One thing the operator does.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    Joints([f64; JOINTS]),
    Move {
        duration_s: f64,
        to: [f64; JOINTS],
    },
    Key {
        key: u8,
        hold_s: f64,
    },
    /// A key pressed, and pressed again while the screen does not answer it.
    KeyUntil {
        key: u8,
        hold_s: f64,
        text: String,
        timeout_s: f64,
    },
    Freeze(bool),
    Squeeze(Squeeze),
    WaitScreen {
        text: String,
        timeout_s: f64,
    },
    End,
    Loop,
}

/// An action at a script time, with the line it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub at_s: f64,
    /// 1-based line number in the file.
    pub line: usize,
    pub action: Action,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Script {
    /// File name, for messages.
    pub name: String,
    pub steps: Vec<Step>,
}

/// A refused script: `file:line: problem` (`file: problem` when it could not be read).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}{}: {problem}", if *line == 0 { String::new() } else { format!(":{line}") })]
pub struct ScriptError {
    pub file: String,
    /// 0 when the file could not be read at all.
    pub line: usize,
    pub problem: ScriptProblem,
}

/// What is wrong with a script line (or the file). Most say what was expected (the line's
/// usage) and what was found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScriptProblem {
    /// The file could not be read; the OS error's text.
    #[error("cannot read: {0}")]
    Read(String),
    /// `what` (the time `T`, a DURATION, TIMEOUT_S) is not a number of seconds in range.
    #[error("expected {what} in seconds (a number 0..={MAX_SECONDS}), got `{word}`")]
    Seconds { what: &'static str, word: String },
    #[error("expected {usage}, got {found} angles")]
    AngleCount { usage: &'static str, found: usize },
    /// Joint `joint` (1-based) is not a number.
    #[error("expected {usage}: J{joint} `{word}` is not a number")]
    AngleNotANumber {
        usage: &'static str,
        joint: usize,
        word: String,
    },
    /// Joint `joint` (1-based) outside the master's range, degrees.
    #[error("expected J{joint} within the master's range {min}..={max} degrees, got {value}")]
    AngleRange {
        joint: usize,
        min: f64,
        max: f64,
        value: f64,
    },
    #[error("expected {MOVE_USAGE}, got nothing after `move`")]
    MoveEmpty,
    #[error("expected a DURATION > 0 in {MOVE_USAGE}, got {0}")]
    MoveDuration(String),
    #[error("expected {KEY_USAGE}, got {0} arguments")]
    KeyArguments(usize),
    #[error("expected {KEY_USAGE}: key `{0}` is not 0..11")]
    Key(String),
    #[error("expected {KEY_USAGE}: HOLD_S `{0}` is not a number in (0, {MAX_KEY_HOLD_S}]")]
    KeyHold(String),
    #[error("expected {FREEZE_USAGE}, got `{0}`")]
    Freeze(String),
    #[error("expected {SQUEEZE_USAGE}, got `{0}`")]
    Squeeze(String),
    #[error("expected {WAIT_USAGE}: TEXT in double quotes, got `{0}`")]
    WaitUnquoted(String),
    #[error("expected {WAIT_USAGE}: closing `\"` missing")]
    WaitUnclosed,
    #[error("expected {WAIT_USAGE}: TEXT must be non-empty printable ASCII")]
    WaitText,
    #[error(
        "expected {WAIT_USAGE}: TEXT longer than an LCD line (40 characters) can never appear"
    )]
    WaitTooLong,
    #[error("expected {WAIT_USAGE} with TIMEOUT_S > 0, got {0}")]
    WaitTimeout(String),
    #[error("expected {WAIT_USAGE}, got `{0}`")]
    WaitArguments(String),
    #[error("expected `T end` without arguments")]
    EndArguments,
    #[error("expected `T loop` without arguments")]
    LoopArguments,
    #[error("expected a command after the time")]
    NoCommand,
    #[error(
        "expected a command (joints, move, key, freeze, squeeze, wait-screen, end, loop), got `{0}`"
    )]
    UnknownCommand(String),
    /// The time `at` is before the previous step's (`previous` s, on line `previous_line`).
    #[error(
        "expected a time of at least {previous} s (times must not decrease; line \
         {previous_line} is at {previous} s), got {at}"
    )]
    TimeDecreases {
        previous: f64,
        previous_line: usize,
        at: f64,
    },
}

const JOINTS_USAGE: &str = "`T joints J1 J2 J3 J4 J5 J6` (six angles in degrees)";
const MOVE_USAGE: &str =
    "`T move DURATION J1 J2 J3 J4 J5 J6` (seconds, then six angles in degrees)";
const KEY_USAGE: &str =
    "`T key K [HOLD_S] [until \"TEXT\" [TIMEOUT_S]]` (K = 0..11, HOLD_S seconds)";
const FREEZE_USAGE: &str = "`T freeze on|off`";
const SQUEEZE_USAGE: &str = "`T squeeze open|close|none`";
const WAIT_USAGE: &str = "`T wait-screen \"TEXT\" [TIMEOUT_S]`";

impl Script {
    /// Read and parse a script file against the master's joint ranges.
    pub fn load(path: &Path, ranges_deg: &[(f64, f64); JOINTS]) -> Result<Self, ScriptError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScriptError {
            file: name.clone(),
            line: 0,
            problem: ScriptProblem::Read(e.to_string()),
        })?;
        Self::parse(&name, &text, ranges_deg)
    }

    /// Parse script text; `name` is used in messages.
    pub fn parse(
        name: &str,
        text: &str,
        ranges_deg: &[(f64, f64); JOINTS],
    ) -> Result<Self, ScriptError> {
        let mut steps: Vec<Step> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let err = |problem: ScriptProblem| ScriptError {
                file: name.into(),
                line,
                problem,
            };
            let Some((at_s, action)) = parse_line(raw, ranges_deg).map_err(err)? else {
                continue;
            };
            if let Some(prev) = steps.last() {
                if at_s < prev.at_s {
                    return Err(err(ScriptProblem::TimeDecreases {
                        previous: prev.at_s,
                        previous_line: prev.line,
                        at: at_s,
                    }));
                }
            }
            steps.push(Step { at_s, line, action });
        }
        Ok(Self {
            name: name.into(),
            steps,
        })
    }
}

/// Strip a `#` comment that is not inside double quotes.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '#' if !quoted => return &line[..i],
            _ => {}
        }
    }
    line
}

fn seconds(word: &str, what: &'static str) -> Result<f64, ScriptProblem> {
    match word.parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=MAX_SECONDS).contains(&v) => Ok(v),
        _ => Err(ScriptProblem::Seconds {
            what,
            word: word.into(),
        }),
    }
}

fn angles(
    words: &[&str],
    usage: &'static str,
    ranges_deg: &[(f64, f64); JOINTS],
) -> Result<[f64; JOINTS], ScriptProblem> {
    if words.len() != JOINTS {
        return Err(ScriptProblem::AngleCount {
            usage,
            found: words.len(),
        });
    }
    let mut out = [0.0; JOINTS];
    for (j, w) in words.iter().enumerate() {
        let v: f64 = w
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| ScriptProblem::AngleNotANumber {
                usage,
                joint: j + 1,
                word: (*w).into(),
            })?;
        let (lo, hi) = ranges_deg[j];
        if !(lo..=hi).contains(&v) {
            return Err(ScriptProblem::AngleRange {
                joint: j + 1,
                min: lo,
                max: hi,
                value: v,
            });
        }
        out[j] = v;
    }
    Ok(out)
}

/// One line → `None` (blank/comment) or (time, action).
fn parse_line(
    raw: &str,
    ranges_deg: &[(f64, f64); JOINTS],
) -> Result<Option<(f64, Action)>, ScriptProblem> {
    let line = strip_comment(raw).trim();
    if line.is_empty() {
        return Ok(None);
    }
    let (time_word, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
    let at_s = seconds(time_word, "a time `T` first")?;
    let rest = rest.trim_start();
    let (verb, args_text) = rest.split_once(char::is_whitespace).unwrap_or((rest, ""));
    let args: Vec<&str> = args_text.split_whitespace().collect();
    let action = match verb {
        "joints" => Action::Joints(angles(&args, JOINTS_USAGE, ranges_deg)?),
        "move" => {
            let Some((d, js)) = args.split_first() else {
                return Err(ScriptProblem::MoveEmpty);
            };
            let duration_s = seconds(d, "the move's DURATION")?;
            if duration_s <= 0.0 {
                return Err(ScriptProblem::MoveDuration((*d).into()));
            }
            Action::Move {
                duration_s,
                to: angles(js, MOVE_USAGE, ranges_deg)?,
            }
        }
        "key" => match args_text.split_once(" until ") {
            None => {
                let (key, hold_s) = parse_key(&args)?;
                Action::Key { key, hold_s }
            }
            Some((key_args, wait)) => {
                let (key, hold_s) = parse_key(&key_args.split_whitespace().collect::<Vec<_>>())?;
                let (text, timeout_s) = screen_text(wait)?;
                Action::KeyUntil {
                    key,
                    hold_s,
                    text,
                    timeout_s,
                }
            }
        },
        "freeze" => match args[..] {
            ["on"] => Action::Freeze(true),
            ["off"] => Action::Freeze(false),
            _ => return Err(ScriptProblem::Freeze(args_text.trim().into())),
        },
        "squeeze" => match args[..] {
            [w] if Squeeze::parse(w).is_some() => {
                Action::Squeeze(Squeeze::parse(w).unwrap_or_default())
            }
            _ => return Err(ScriptProblem::Squeeze(args_text.trim().into())),
        },
        "wait-screen" => {
            let (text, timeout_s) = screen_text(args_text)?;
            Action::WaitScreen { text, timeout_s }
        }
        "end" => {
            if !args.is_empty() {
                return Err(ScriptProblem::EndArguments);
            }
            Action::End
        }
        "loop" => {
            if !args.is_empty() {
                return Err(ScriptProblem::LoopArguments);
            }
            Action::Loop
        }
        "" => return Err(ScriptProblem::NoCommand),
        other => return Err(ScriptProblem::UnknownCommand(other.into())),
    };
    Ok(Some((at_s, action)))
}

/// `K [HOLD_S]` of a `key` line.
fn parse_key(args: &[&str]) -> Result<(u8, f64), ScriptProblem> {
    let (k, hold) = match args[..] {
        [k] => (k, None),
        [k, h] => (k, Some(h)),
        _ => return Err(ScriptProblem::KeyArguments(args.len())),
    };
    let key = k
        .parse::<u8>()
        .ok()
        .filter(|&k| k < FUNCTION_KEYS)
        .ok_or_else(|| ScriptProblem::Key(k.into()))?;
    let hold_s = match hold {
        None => DEFAULT_KEY_HOLD_S,
        Some(h) => match h.parse::<f64>() {
            Ok(v) if v > 0.0 && v <= MAX_KEY_HOLD_S => v,
            _ => return Err(ScriptProblem::KeyHold(h.into())),
        },
    };
    Ok((key, hold_s))
}

/// `"TEXT" [TIMEOUT_S]` of a `wait-screen` (or `key … until`) line.
fn screen_text(args_text: &str) -> Result<(String, f64), ScriptProblem> {
    let a = args_text.trim();
    let body = a
        .strip_prefix('"')
        .ok_or_else(|| ScriptProblem::WaitUnquoted(a.into()))?;
    let (text, after) = body.split_once('"').ok_or(ScriptProblem::WaitUnclosed)?;
    if text.is_empty() || !text.bytes().all(|b| (0x20..=0x7E).contains(&b)) {
        return Err(ScriptProblem::WaitText);
    }
    if text.len() > hmctr_master_link::LCD_COLUMNS {
        return Err(ScriptProblem::WaitTooLong);
    }
    let timeout_s = match after.split_whitespace().collect::<Vec<_>>()[..] {
        [] => DEFAULT_WAIT_TIMEOUT_S,
        [t] => {
            let v = seconds(t, "TIMEOUT_S")?;
            if v <= 0.0 {
                return Err(ScriptProblem::WaitTimeout(t.into()));
            }
            v
        }
        _ => return Err(ScriptProblem::WaitArguments(a.into())),
    };
    Ok((text.into(), timeout_s))
}

// ---------------------------------------------------------------------------
// Playing
// ---------------------------------------------------------------------------

/// Where the player is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlayState {
    Playing,
    /// Paused on the `wait-screen` of this line.
    Waiting {
        line: usize,
    },
    /// Past the last line or at `end`.
    Finished,
}

impl PlayState {
    pub fn name(self) -> &'static str {
        match self {
            Self::Playing => "playing",
            Self::Waiting { .. } => "waiting",
            Self::Finished => "finished",
        }
    }
}

#[derive(Clone, Debug)]
struct Motion {
    from: [f64; JOINTS],
    to: [f64; JOINTS],
    start_s: f64,
    duration_s: f64,
}

impl Motion {
    /// Joint angles at script time `t_s`, and whether the move is over.
    fn at(&self, t_s: f64) -> ([f64; JOINTS], bool) {
        let f = ((t_s - self.start_s) / self.duration_s).clamp(0.0, 1.0);
        let q = std::array::from_fn(|i| self.from[i] + (self.to[i] - self.from[i]) * f);
        (q, f >= 1.0)
    }
}

#[derive(Clone, Debug)]
struct Wait {
    text: String,
    line: usize,
    /// Wall time (since start) the wait began, and its deadline.
    since: Duration,
    deadline: Duration,
    /// A `key … until`: the key, its hold, and when to press it again.
    repress: Option<(u8, f64, Duration)>,
    /// Since when the text has been on the screen without a break.
    shown_since: Option<Duration>,
}

/// Plays a [`Script`] onto a [`MasterModel`]. Call [`step`](Self::step)
/// often (every few ms) with the time since start.
#[derive(Clone, Debug)]
pub struct Player {
    script: Script,
    next: usize,
    /// Total time the script clock stood still.
    paused: Duration,
    motion: Option<Motion>,
    wait: Option<Wait>,
    ended: bool,
    /// `wait-screen`s (and `key … until`s) that timed out.
    pub wait_timeouts: u64,
    /// Keys of `key … until` pressed again because the screen did not answer.
    pub key_repeats: u64,
}

impl Player {
    pub fn new(script: Script) -> Self {
        Self {
            script,
            next: 0,
            paused: Duration::ZERO,
            motion: None,
            wait: None,
            ended: false,
            wait_timeouts: 0,
            key_repeats: 0,
        }
    }

    pub fn state(&self) -> PlayState {
        if let Some(w) = &self.wait {
            PlayState::Waiting { line: w.line }
        } else if self.ended || (self.next >= self.script.steps.len() && self.motion.is_none()) {
            PlayState::Finished
        } else {
            PlayState::Playing
        }
    }

    /// Line of the last step executed (0 before the first).
    pub fn line(&self) -> usize {
        self.next
            .checked_sub(1)
            .and_then(|i| self.script.steps.get(i))
            .map_or(0, |s| s.line)
    }

    /// Advance to wall time `now`; returns true if the model changed.
    pub fn step(&mut self, now: Duration, model: &mut MasterModel) -> bool {
        let mut changed = false;
        loop {
            if let Some(w) = &mut self.wait {
                let shown = model.lcd().contains(&w.text);
                w.shown_since = if shown {
                    w.shown_since.or(Some(now))
                } else {
                    None
                };
                let resolved = match (&w.repress, w.shown_since) {
                    (None, _) => shown,
                    (Some(_), since) => since.is_some_and(|t| now >= t + ANSWER_SETTLES),
                };
                if !resolved && now < w.deadline {
                    if let Some((key, hold_s, again)) = &mut w.repress {
                        if shown {
                            // Answered: the next press, if the answer goes, 3 s after this.
                            *again = (*again).max(now + REPRESS_AFTER);
                        } else if now >= *again {
                            self.key_repeats += 1;
                            info!(
                                line = w.line,
                                key = *key,
                                "no answer on the screen: key again"
                            );
                            model.press_key(*key, Duration::from_secs_f64(*hold_s), *again);
                            *again += REPRESS_AFTER;
                            changed = true;
                        }
                    }
                    return changed;
                }
                if resolved {
                    info!(line = w.line, text = %w.text, "wait-screen: text appeared");
                } else {
                    self.wait_timeouts += 1;
                    error!(
                        "{}:{}: wait-screen \"{}\" timed out; going on",
                        self.script.name, w.line, w.text
                    );
                }
                // A timed-out wait lasted exactly its timeout, however late
                // this round runs.
                let until = if resolved { now } else { w.deadline.min(now) };
                self.paused += until.saturating_sub(w.since);
                self.wait = None;
            }
            if self.ended {
                return changed;
            }
            let t_s = now.saturating_sub(self.paused).as_secs_f64();
            match self.script.steps.get(self.next) {
                Some(step) if step.at_s <= t_s => {
                    let step = step.clone();
                    self.next += 1;
                    self.advance_motion(step.at_s, model);
                    self.execute(&step, model);
                    changed = true;
                }
                _ => {
                    changed |= self.advance_motion(t_s, model);
                    return changed;
                }
            }
        }
    }

    fn advance_motion(&mut self, t_s: f64, model: &mut MasterModel) -> bool {
        let Some(m) = &self.motion else {
            return false;
        };
        let (q, done) = m.at(t_s);
        if done {
            self.motion = None;
        }
        let before = model.joints_deg();
        model.set_joints_deg(q);
        before != model.joints_deg()
    }

    fn execute(&mut self, step: &Step, model: &mut MasterModel) {
        // Wall time the step is due at: exact, however late the loop is.
        let due = Duration::from_secs_f64(step.at_s) + self.paused;
        info!(line = step.line, at_s = step.at_s, action = ?step.action, "script");
        match &step.action {
            Action::Joints(q) => {
                self.motion = None;
                model.set_joints_deg(*q);
            }
            Action::Move { duration_s, to } => {
                self.motion = Some(Motion {
                    from: model.joints_deg(),
                    to: *to,
                    start_s: step.at_s,
                    duration_s: *duration_s,
                });
            }
            Action::Key { key, hold_s } => {
                model.press_key(*key, Duration::from_secs_f64(*hold_s), due)
            }
            Action::Freeze(on) => model.set_freeze(*on),
            Action::Squeeze(s) => model.set_squeeze(*s),
            Action::WaitScreen { text, timeout_s } => {
                if !model.lcd().contains(text) {
                    self.wait = Some(Wait {
                        text: text.clone(),
                        line: step.line,
                        since: due,
                        deadline: due + Duration::from_secs_f64(*timeout_s),
                        repress: None,
                        shown_since: None,
                    });
                }
            }
            Action::KeyUntil {
                key,
                hold_s,
                text,
                timeout_s,
            } => {
                model.press_key(*key, Duration::from_secs_f64(*hold_s), due);
                // As `wait-screen`: text already on the screen ends the wait at once.
                self.wait = Some(Wait {
                    text: text.clone(),
                    line: step.line,
                    since: due,
                    deadline: due + Duration::from_secs_f64(*timeout_s),
                    repress: Some((*key, *hold_s, due + REPRESS_AFTER)),
                    shown_since: None,
                });
            }
            Action::End => {
                self.ended = true;
                self.motion = None;
            }
            Action::Loop => {
                // The first line's time 0 is now.
                self.next = 0;
                self.paused = due;
                self.motion = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::minimaster::config::MiniMasterConfig;
    use hmctr_master_link::ScreenLine;

    fn cfg() -> MiniMasterConfig {
        let mut c = MiniMasterConfig::parse(include_str!("../../../../config/sim-minimaster.toml"))
            .unwrap();
        c.encoder_noise_counts = 0;
        c
    }

    fn parse(text: &str) -> Result<Script, ScriptError> {
        Script::parse("test.txt", text, &cfg().ranges_deg())
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn parses_every_command() {
        let s = parse(
            "# header\n\n0 joints 0 45 -90 45 0 0\n0.5 move 2 10 45 -90 45 0 0 # go\n\
             1 key 3\n1 key 11 0.5\n2 freeze on\n2 freeze off\n3 squeeze close\n\
             4 wait-screen \"MODE # TELEOP\" 3\n4 wait-screen \"X\"\n\
             4 key 6 0.3 until \"AUTO\" 60\n5 end\n",
        )
        .unwrap();
        let actions: Vec<_> = s.steps.iter().map(|s| s.action.clone()).collect();
        assert_eq!(
            actions,
            vec![
                Action::Joints([0.0, 45.0, -90.0, 45.0, 0.0, 0.0]),
                Action::Move {
                    duration_s: 2.0,
                    to: [10.0, 45.0, -90.0, 45.0, 0.0, 0.0]
                },
                Action::Key {
                    key: 3,
                    hold_s: 0.2
                },
                Action::Key {
                    key: 11,
                    hold_s: 0.5
                },
                Action::Freeze(true),
                Action::Freeze(false),
                Action::Squeeze(Squeeze::Close),
                Action::WaitScreen {
                    text: "MODE # TELEOP".into(),
                    timeout_s: 3.0
                },
                Action::WaitScreen {
                    text: "X".into(),
                    timeout_s: 10.0
                },
                Action::KeyUntil {
                    key: 6,
                    hold_s: 0.3,
                    text: "AUTO".into(),
                    timeout_s: 60.0
                },
                Action::End,
            ]
        );
        assert_eq!(s.steps[0].line, 3);
    }

    #[test]
    fn errors_name_file_line_and_expectation() {
        let cases = [
            (
                "0 joints 0 45 -90 45 0\n",
                "test.txt:1: expected `T joints J1 J2 J3 J4 J5 J6`",
            ),
            (
                "\n0 move 0 0 45 -90 45 0 0\n",
                "test.txt:2: expected a DURATION > 0",
            ),
            (
                "0 key 12\n",
                "test.txt:1: expected `T key K [HOLD_S] [until \"TEXT\" [TIMEOUT_S]]` (K = 0..11, HOLD_S seconds): key `12`",
            ),
            ("0 key 1 -2\n", "HOLD_S `-2`"),
            ("0 freeze maybe\n", "expected `T freeze on|off`"),
            ("0 squeeze tight\n", "expected `T squeeze open|close|none`"),
            ("0 wait-screen READY\n", "TEXT in double quotes"),
            ("0 wait-screen \"READY\n", "closing `\"` missing"),
            ("0 dance\n", "got `dance`"),
            ("x joints\n", "expected a time `T` first"),
            (
                "1 key 1\n0.5 key 2\n",
                "test.txt:2: expected a time of at least 1 s",
            ),
            (
                "0 joints 0 45 -90 45 0 0\n0 joints 0 145 -90 45 0 0\n",
                "test.txt:2: expected J2 within",
            ),
            ("0 end now\n", "expected `T end`"),
            ("0 key 6 until AUTO\n", "TEXT in double quotes"),
            ("0 key 13 until \"AUTO\"\n", "key `13`"),
        ];
        for (text, want) in cases {
            let err = parse(text).unwrap_err().to_string();
            assert!(err.contains(want), "{text:?}: {err}");
        }
    }

    #[test]
    fn shipped_scripts_parse() {
        let ranges = cfg().ranges_deg();
        for (name, text) in [
            (
                "demo.txt",
                include_str!("../../../../config/operator/demo.txt"),
            ),
            (
                "planar-cut.txt",
                include_str!("../../../../config/operator/planar-cut.txt"),
            ),
            (
                "b14.txt",
                include_str!("../../../../config/operator/b14.txt"),
            ),
        ] {
            let s = Script::parse(name, text, &ranges).unwrap();
            assert!(s.steps.len() > 3, "{name}");
        }
    }

    #[test]
    fn plays_moves_keys_and_end() {
        let c = cfg();
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(
            parse("0 joints 0 45 -90 45 0 0\n1 move 2 20 45 -90 45 0 0\n1.5 key 4 0.5\n2 end\n")
                .unwrap(),
        );
        p.step(ms(0), &mut m);
        assert_eq!(p.state(), PlayState::Playing);
        p.step(ms(1500), &mut m);
        assert!((m.joints_deg()[0] - 5.0).abs() < 1e-9);
        assert_eq!(m.keys(ms(1500)), 1 << 4);
        assert_eq!(m.keys(ms(2000)), 0);
        // A late step still ends the motion where the script time says.
        p.step(ms(2600), &mut m);
        assert!((m.joints_deg()[0] - 10.0).abs() < 1e-9);
        assert_eq!(p.state(), PlayState::Finished);
        p.step(ms(5000), &mut m);
        assert!((m.joints_deg()[0] - 10.0).abs() < 1e-9);
    }

    #[test]
    fn wait_screen_pauses_the_clock() {
        let c = cfg();
        let mut m = MasterModel::new(&c);
        let mut p =
            Player::new(parse("1 wait-screen \"TELEOP\" 60\n2 key 1 0.2\n3 key 2 0.2\n").unwrap());
        p.step(ms(1000), &mut m);
        assert_eq!(p.state(), PlayState::Waiting { line: 1 });
        p.step(ms(5000), &mut m);
        assert_eq!(m.keys(ms(5000)), 0, "key 1 must wait");
        m.apply_screen(&ScreenLine::new(4, "MODE TELEOP").unwrap());
        p.step(ms(5000), &mut m);
        // Paused 4 s: key 1 is due at 6 s wall, key 2 at 7 s.
        assert_eq!(p.state(), PlayState::Playing);
        p.step(ms(5990), &mut m);
        assert_eq!(m.keys(ms(5990)), 0);
        p.step(ms(6010), &mut m);
        assert_eq!(m.keys(ms(6010)), 1 << 1);
        p.step(ms(7050), &mut m);
        assert_eq!(m.keys(ms(7050)), 1 << 2);
    }

    #[test]
    fn a_key_the_screen_does_not_answer_is_pressed_again_every_3_s_and_counted() {
        let c = cfg();
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(parse("1 key 6 until \"AUTO\" 20\n2 key 1\n").unwrap());
        p.step(ms(1000), &mut m);
        assert_eq!(m.keys(ms(1000)), 1 << 6);
        assert_eq!(p.state(), PlayState::Waiting { line: 1 });
        p.step(ms(3990), &mut m);
        assert_eq!((p.key_repeats, m.keys(ms(3990))), (0, 0));
        p.step(ms(4000), &mut m);
        assert_eq!((p.key_repeats, m.keys(ms(4000))), (1, 1 << 6));
        p.step(ms(7100), &mut m);
        assert_eq!(p.key_repeats, 2, "again 3 s later");
        // The answer: no more presses; once it has stayed 2 s the script goes on (paused
        // 8.2 s: key 1, due at 2 s, at 10.2 s).
        m.apply_screen(&ScreenLine::new(0, "CURRENT STATE: AUTO").unwrap());
        p.step(ms(7200), &mut m);
        assert_eq!(p.state(), PlayState::Waiting { line: 1 });
        p.step(ms(9200), &mut m);
        assert_eq!(p.state(), PlayState::Playing);
        p.step(ms(10_250), &mut m);
        assert_eq!((p.key_repeats, m.keys(ms(10_250))), (2, 1 << 1));
        assert_eq!(p.wait_timeouts, 0);
        // An answer that goes again within 2 s (the episode resumed after a restart): pressed
        // again 3 s after it went.
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(parse("0 key 6 until \"AUTO\" 60\n").unwrap());
        p.step(ms(0), &mut m);
        m.apply_screen(&ScreenLine::new(0, "CURRENT STATE: AUTO").unwrap());
        p.step(ms(500), &mut m);
        m.apply_screen(&ScreenLine::new(0, "X: TELEOP EPISODE").unwrap());
        p.step(ms(1000), &mut m);
        p.step(ms(3400), &mut m);
        assert_eq!(
            p.key_repeats, 0,
            "3 s after the answer was last seen (0.5 s)"
        );
        p.step(ms(3500), &mut m);
        assert_eq!((p.key_repeats, m.keys(ms(3500))), (1, 1 << 6));
        m.apply_screen(&ScreenLine::new(0, "CURRENT STATE: AUTO").unwrap());
        p.step(ms(4200), &mut m);
        p.step(ms(6200), &mut m);
        assert_eq!(p.state(), PlayState::Finished);
        // Never answered: pressed until the timeout, then counted and gone on.
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(parse("0 key 6 until \"NEVER\" 10\n").unwrap());
        for t in (0..=10_000).step_by(100) {
            p.step(ms(t), &mut m);
        }
        assert_eq!((p.key_repeats, p.wait_timeouts), (3, 1));
        assert_eq!(p.state(), PlayState::Finished);
    }

    #[test]
    fn a_looping_script_plays_again_from_its_first_line() {
        let c = cfg();
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(parse("0.5 key 3\n2 loop\n").unwrap());
        p.step(ms(500), &mut m);
        assert_eq!(m.keys(ms(500)), 1 << 3);
        p.step(ms(2000), &mut m);
        assert_eq!(m.keys(ms(2100)), 0);
        p.step(ms(2500), &mut m);
        assert_eq!(m.keys(ms(2500)), 1 << 3, "again 0.5 s after the loop");
        p.step(ms(4000), &mut m);
        p.step(ms(4500), &mut m);
        assert_eq!(m.keys(ms(4500)), 1 << 3, "and again");
        assert_eq!(p.state(), PlayState::Playing);
    }

    #[test]
    fn wait_screen_times_out_and_goes_on() {
        let c = cfg();
        let mut m = MasterModel::new(&c);
        let mut p = Player::new(parse("0 wait-screen \"NEVER\" 0.5\n0 key 7\n").unwrap());
        p.step(ms(100), &mut m);
        assert!(matches!(p.state(), PlayState::Waiting { .. }));
        p.step(ms(600), &mut m);
        assert_eq!(p.wait_timeouts, 1);
        assert_eq!(m.keys(ms(600)), 1 << 7);
        // The wait lasted exactly 0.5 s: the key was pressed at 0.5 s.
        assert_eq!(m.keys(ms(710)), 0);
        // Already on screen: no wait at all.
        let mut m = MasterModel::new(&c);
        m.apply_screen(&ScreenLine::new(0, "NOW").unwrap());
        let mut p = Player::new(parse("0 wait-screen \"NOW\"\n0 key 5\n").unwrap());
        p.step(ms(1), &mut m);
        assert_eq!(m.keys(ms(1)), 1 << 5);
    }
}
