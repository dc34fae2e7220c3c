//! The plan-file parser. Grammar and units: see the crate documentation.

use crate::assist::{AssistDef, AssistFunctions};
use crate::error::{did_you_mean, PlanError};
use crate::model::{
    Action, DurationKey, Move, MoveStyle, Plan, PlanWarning, Separator, Step, WarningKind,
};
use crate::units::{Unit, DEG, MM, MM_PLAIN, PERCENT, PLAIN};

/// How to parse.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseOptions {
    /// Named in error messages (`plan.txt:18:4: …`).
    pub file_name: String,
    /// Accept the seed's known misspellings (`teleoop_assist` in Fig. B-14) as the real
    /// keyword, with a [`PlanWarning`]. Off: they are errors with a did-you-mean hint.
    pub legacy_typos: bool,
}

impl ParseOptions {
    /// Strict parsing of a file called `file_name`.
    pub fn new(file_name: impl Into<String>) -> Self {
        Self {
            file_name: file_name.into(),
            legacy_typos: false,
        }
    }

    /// The same, accepting the seed's legacy typos.
    pub fn with_legacy_typos(mut self) -> Self {
        self.legacy_typos = true;
        self
    }
}

impl Default for ParseOptions {
    fn default() -> Self {
        Self::new("<plan>")
    }
}

/// The actions, in the order error messages list them.
pub const ACTIONS: [&str; 3] = ["move", "teleop_manual", "teleop_assist"];

/// Misspellings found in the seed's own plan files, and what they mean.
pub const LEGACY_TYPOS: [(&str, &str); 1] = [("teleoop_assist", "teleop_assist")];

/// Keys of a `move`, in the order the writer prints them (duration last, either
/// spelling).
pub const MOVE_KEYS: [&str; 9] = [
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "Gripper",
    "TimeDuration",
    "TimeDur",
];

/// Keys of a `teleop_assist` definition and how many numbers each takes (`function`
/// takes one word).
pub const ASSIST_KEYS: [(&str, usize); 9] = [
    ("function", 1),
    ("gp", 3),
    ("p1", 3),
    ("p2", 3),
    ("safe", 1),
    ("linear_scale", 1),
    ("angular_scale", 1),
    ("wrench", 6),
    ("force_axes", 1),
];

/// Keys that take one word, not numbers.
const WORD_KEYS: [&str; 2] = ["function", "force_axes"];

/// A whitespace-separated word and its 1-based column (in characters).
#[derive(Debug, Clone, Copy)]
struct Token<'a> {
    text: &'a str,
    column: usize,
}

fn tokenize(line: &str) -> Vec<Token<'_>> {
    let mut tokens = Vec::new();
    let mut start: Option<(usize, usize)> = None; // (byte, column)
    for (index, (byte, ch)) in line.char_indices().enumerate() {
        if ch.is_whitespace() {
            if let Some((b, column)) = start.take() {
                tokens.push(Token {
                    text: &line[b..byte],
                    column,
                });
            }
        } else if start.is_none() {
            start = Some((byte, index + 1));
        }
    }
    if let Some((b, column)) = start {
        tokens.push(Token {
            text: &line[b..],
            column,
        });
    }
    tokens
}

/// Where errors on the current line point.
struct LineCtx<'a> {
    file: &'a str,
    line: usize,
}

impl LineCtx<'_> {
    fn error(&self, column: usize, message: String, hint: Option<String>) -> PlanError {
        PlanError {
            file: self.file.to_string(),
            line: self.line,
            column,
            message,
            hint,
        }
    }

    /// The SI value of the number after `key`.
    fn number(
        &self,
        key: &str,
        key_token: &Token,
        value: Option<&Token>,
        unit: Unit,
    ) -> Result<f64, PlanError> {
        let Some(value) = value else {
            return Err(self.error(key_token.column, format!("{key} has no value"), None));
        };
        match value.text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok((unit.from_file)(v)),
            Ok(_) => Err(self.error(
                value.column,
                format!("{key}: \"{}\" is not a finite number", value.text),
                None,
            )),
            Err(_) => Err(self.error(
                value.column,
                format!("{key}: \"{}\" is not a number", value.text),
                None,
            )),
        }
    }
}

fn hint_for(word: &str, candidates: &[&'static str]) -> Option<String> {
    did_you_mean(word, candidates).map(|c| format!("did you mean \"{c}\"?"))
}

/// Parses a plan file. Stops at the first error.
pub fn parse(text: &str, options: &ParseOptions) -> Result<Plan, PlanError> {
    let mut steps: Vec<Step> = Vec::new();
    let mut warnings = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let ctx = LineCtx {
            file: &options.file_name,
            line: index + 1,
        };
        // `#` starts a comment, anywhere on the line.
        let content = raw.split('#').next().unwrap_or("");
        let tokens = tokenize(content);
        let Some(first) = tokens.first() else {
            continue;
        };
        let separator = if content.contains('\t') {
            Separator::Tab
        } else {
            Separator::Space
        };

        // Step number: ≥ 1, strictly increasing; gaps are accepted with a warning.
        let Ok(number) = first.text.parse::<u32>() else {
            return Err(ctx.error(
                first.column,
                format!("expected a step number, got \"{}\"", first.text),
                None,
            ));
        };
        if number == 0 {
            return Err(ctx.error(first.column, "step numbers start at 1".into(), None));
        }
        let previous = steps.last().map(|s| s.number);
        if let Some(p) = previous {
            if number <= p {
                return Err(ctx.error(
                    first.column,
                    format!("step {number} after step {p}: step numbers must increase"),
                    None,
                ));
            }
        }
        let expected = previous.map_or(1, |p| p + 1);
        if number > expected {
            let message = if number - expected == 1 {
                format!("step {expected} missing before step {number}")
            } else {
                format!(
                    "steps {expected}–{} missing before step {number}",
                    number - 1
                )
            };
            warnings.push(PlanWarning {
                line: ctx.line,
                message,
                kind: WarningKind::StepGap,
            });
        }

        let Some(action_token) = tokens.get(1) else {
            return Err(ctx.error(
                first.column,
                format!(
                    "step {number} has no action, expected move, teleop_manual or teleop_assist"
                ),
                None,
            ));
        };
        let mut keyword = action_token.text;
        if let Some((typo, meant)) = LEGACY_TYPOS.iter().find(|(t, _)| *t == keyword) {
            if options.legacy_typos {
                warnings.push(PlanWarning {
                    line: ctx.line,
                    message: format!("\"{typo}\" read as \"{meant}\" (legacy typo)"),
                    kind: WarningKind::LegacyTypo,
                });
                keyword = meant;
            }
        }
        let rest = &tokens[2..];
        let action = match keyword {
            "move" => Action::Move(parse_move(&ctx, action_token, rest, separator)?),
            "teleop_manual" => {
                if let Some(extra) = rest.first() {
                    return Err(ctx.error(
                        extra.column,
                        format!("unexpected \"{}\": teleop_manual takes no keys", extra.text),
                        None,
                    ));
                }
                Action::TeleopManual
            }
            "teleop_assist" => {
                let def = parse_assist(&ctx, action_token, rest)?;
                if let Some(message) = def.as_ref().and_then(AssistDef::unused_keys_message) {
                    warnings.push(PlanWarning {
                        line: ctx.line,
                        message,
                        kind: WarningKind::UnusedAssistKey,
                    });
                }
                Action::TeleopAssist(def)
            }
            other => {
                // The seed's own typo gets the same hint; `legacy_typos` accepts it.
                let hint = hint_for(other, &ACTIONS);
                return Err(ctx.error(
                    action_token.column,
                    format!(
                        "unknown action \"{other}\", expected move, teleop_manual or teleop_assist"
                    ),
                    hint,
                ));
            }
        };
        steps.push(Step {
            number,
            action,
            line: ctx.line,
        });
    }
    if steps.is_empty() {
        return Err(PlanError {
            file: options.file_name.clone(),
            line: 1,
            column: 1,
            message: "the plan has no steps".into(),
            hint: None,
        });
    }
    Ok(Plan { steps, warnings })
}

/// `x … y … z … roll … pitch … yaw … Gripper … TimeDuration …`, keys in any order, each
/// exactly once.
fn parse_move(
    ctx: &LineCtx,
    action: &Token,
    tokens: &[Token],
    separator: Separator,
) -> Result<Move, PlanError> {
    // Slot per value: x y z roll pitch yaw gripper duration; (SI value, key column).
    let mut slots: [Option<(f64, usize)>; 8] = [None; 8];
    let mut duration_key = DurationKey::TimeDuration;
    let mut i = 0;
    while i < tokens.len() {
        let key = &tokens[i];
        let (slot, unit) = match key.text {
            "x" => (0, MM),
            "y" => (1, MM),
            "z" => (2, MM),
            "roll" => (3, DEG),
            "pitch" => (4, DEG),
            "yaw" => (5, DEG),
            "Gripper" => (6, PERCENT),
            "TimeDuration" | "TimeDur" => (7, PLAIN),
            other => return Err(unexpected_key(ctx, key, other, "move", &MOVE_KEYS)),
        };
        if let Some((_, first_column)) = slots[slot] {
            let what = if slot == 7 { "duration" } else { key.text };
            return Err(ctx.error(
                key.column,
                format!("duplicate {what} in move"),
                Some(format!("first given at column {first_column}")),
            ));
        }
        let value_token = tokens.get(i + 1);
        let value = ctx.number(key.text, key, value_token, unit)?;
        let value_column = value_token.map_or(key.column, |t| t.column);
        match slot {
            6 if !(0.0..=1.0).contains(&value) => {
                return Err(ctx.error(
                    value_column,
                    format!(
                        "Gripper {} is outside 0–100 (percent open)",
                        value_token.unwrap().text
                    ),
                    None,
                ))
            }
            7 if value <= 0.0 => {
                return Err(ctx.error(
                    value_column,
                    format!(
                        "{} must be > 0 s, got {}",
                        key.text,
                        value_token.unwrap().text
                    ),
                    None,
                ))
            }
            _ => {}
        }
        if slot == 7 {
            duration_key = if key.text == "TimeDur" {
                DurationKey::TimeDur
            } else {
                DurationKey::TimeDuration
            };
        }
        slots[slot] = Some((value, key.column));
        i += 2;
    }
    let mut values = [0.0; 8];
    for (slot, value) in slots.iter().enumerate() {
        match value {
            Some((v, _)) => values[slot] = *v,
            None => {
                return Err(ctx.error(
                    action.column,
                    format!("move is missing {}", MOVE_KEYS[slot]),
                    Some("a move needs x y z roll pitch yaw Gripper TimeDuration".into()),
                ))
            }
        }
    }
    Ok(Move {
        position_m: [values[0], values[1], values[2]],
        rpy_rad: [values[3], values[4], values[5]],
        gripper: values[6],
        duration_s: values[7],
        style: MoveStyle {
            separator,
            duration_key,
        },
    })
}

/// An unknown key, or a stray value where a key should be (trailing garbage).
fn unexpected_key(
    ctx: &LineCtx,
    token: &Token,
    text: &str,
    action: &str,
    keys: &[&'static str],
) -> PlanError {
    if text.parse::<f64>().is_ok() {
        return ctx.error(
            token.column,
            format!("unexpected \"{text}\" where a {action} key was expected"),
            Some("too many numbers for the key before it?".into()),
        );
    }
    let list = match keys.split_last() {
        Some((last, init)) if !init.is_empty() => format!("{} or {last}", init.join(", ")),
        _ => keys.join(", "),
    };
    ctx.error(
        token.column,
        format!("unknown key \"{text}\" for {action}, expected {list}"),
        hint_for(text, keys),
    )
}

/// Optional `function … gp … p1 … p2 … safe … linear_scale … angular_scale … wrench …`.
fn parse_assist(
    ctx: &LineCtx,
    action: &Token,
    tokens: &[Token],
) -> Result<Option<AssistDef>, PlanError> {
    if tokens.is_empty() {
        return Ok(None);
    }
    let key_names: Vec<&'static str> = ASSIST_KEYS.iter().map(|(k, _)| *k).collect();
    let mut def = AssistDef::default();
    let mut columns: Vec<(&'static str, usize)> = Vec::new();
    let mut i = 0;
    while i < tokens.len() {
        let key_token = &tokens[i];
        let Some(&(key, arity)) = ASSIST_KEYS.iter().find(|(k, _)| *k == key_token.text) else {
            return Err(unexpected_key(
                ctx,
                key_token,
                key_token.text,
                "teleop_assist",
                &key_names,
            ));
        };
        if let Some((_, first_column)) = columns.iter().find(|(k, _)| *k == key) {
            return Err(ctx.error(
                key_token.column,
                format!("duplicate {key} in teleop_assist"),
                Some(format!("first given at column {first_column}")),
            ));
        }
        columns.push((key, key_token.column));
        if WORD_KEYS.contains(&key) {
            let Some(value) = tokens.get(i + 1) else {
                return Err(ctx.error(key_token.column, format!("{key} has no value"), None));
            };
            if key == "function" {
                def.functions = parse_functions(ctx, value)?;
            } else {
                def.force_axes = Some(parse_force_axes(ctx, value)?);
            }
            i += 2;
            continue;
        }
        let unit = match key {
            "gp" | "p1" | "p2" => MM,
            "safe" => MM_PLAIN,
            _ => PLAIN,
        };
        let mut values = [0.0; 6];
        for (j, v) in values.iter_mut().take(arity).enumerate() {
            let value_token = tokens.get(i + 1 + j);
            if value_token.is_none() && j > 0 {
                return Err(ctx.error(
                    key_token.column,
                    format!("{key} needs {arity} numbers, got {j}"),
                    None,
                ));
            }
            *v = ctx
                .number(key, key_token, value_token, unit)
                .map_err(|mut e| {
                    if arity > 1 {
                        e.hint = Some(format!("{key} takes {arity} numbers"));
                    }
                    e
                })?;
        }
        let point = [values[0], values[1], values[2]];
        match key {
            "gp" => def.goal_m = Some(point),
            "p1" => def.p1_m = Some(point),
            "p2" => def.p2_m = Some(point),
            "safe" => def.safe_distance_m = Some(values[0]),
            "linear_scale" => def.linear_scale = Some(values[0]),
            "angular_scale" => def.angular_scale = Some(values[0]),
            "wrench" => def.wrench = Some(values),
            _ => unreachable!("every ASSIST_KEYS entry is handled"),
        }
        i += 1 + arity;
    }
    if let Err(e) = def.validate() {
        let column = columns
            .iter()
            .find(|(k, _)| *k == e.key)
            .map_or(action.column, |(_, c)| *c);
        return Err(ctx.error(column, format!("teleop_assist: {}", e.message), None));
    }
    Ok(Some(def))
}

/// `planar+velocity+force`: one or more function names joined with `+`.
fn parse_functions(ctx: &LineCtx, token: &Token) -> Result<AssistFunctions, PlanError> {
    let mut functions = AssistFunctions::default();
    let mut offset = 0; // characters into the token
    for name in token.text.split('+') {
        let column = token.column + offset;
        offset += name.chars().count() + 1;
        let Some(flag) = functions.flag_mut(name) else {
            let message = if name.is_empty() {
                format!("empty function name in \"{}\"", token.text)
            } else {
                format!(
                    "unknown assist function \"{name}\", expected planar, linear, velocity or force"
                )
            };
            return Err(ctx.error(column, message, hint_for(name, &AssistFunctions::NAMES)));
        };
        if *flag {
            return Err(ctx.error(column, format!("function {name} given twice"), None));
        }
        *flag = true;
    }
    Ok(functions)
}

/// `fz+mx` (or `all`): the axes force assist scales.
fn parse_force_axes(ctx: &LineCtx, token: &Token) -> Result<u8, PlanError> {
    use hmctr_domain::force_axis;
    if token.text == "all" {
        return Ok(force_axis::ALL);
    }
    let mut bits = 0;
    let mut offset = 0;
    for name in token.text.split('+') {
        let column = token.column + offset;
        offset += name.chars().count() + 1;
        let Some(bit) = force_axis::bit(name) else {
            return Err(ctx.error(
                column,
                format!(
                    "unknown force axis \"{name}\", expected {} joined by +, or all",
                    force_axis::NAMES.join(", ")
                ),
                hint_for(name, &force_axis::NAMES),
            ));
        };
        if bits & bit != 0 {
            return Err(ctx.error(column, format!("force axis {name} given twice"), None));
        }
        bits |= bit;
    }
    Ok(bits)
}

/// Parses an assist definition on its own — the keys of a `teleop_assist` step, e.g.
/// `function planar gp 1288 -32 1082 p1 1238 -32 1081 p2 1238 -32 1200` (mm) — as an operator
/// gives it for teleoperation (`hmctl assist set`). The definition is validated: the keys its
/// functions need, finite values, distinct points. Errors name `name`, line 1 and the column.
pub fn parse_assist_definition(text: &str, name: &str) -> Result<AssistDef, PlanError> {
    let ctx = LineCtx {
        file: name,
        line: 1,
    };
    let content = text.split('#').next().unwrap_or("");
    let tokens = tokenize(content);
    let action = Token {
        text: "teleop_assist",
        column: 1,
    };
    let Some(def) = parse_assist(&ctx, &action, &tokens)? else {
        return Err(ctx.error(
            1,
            "empty assist definition".into(),
            Some("start with `function planar|linear|velocity|force`".into()),
        ));
    };
    def.validate().map_err(|e| {
        let column = tokens
            .iter()
            .find(|t| t.text == e.key)
            .map_or(1, |t| t.column);
        ctx.error(column, e.to_string(), None)
    })?;
    Ok(def)
}
